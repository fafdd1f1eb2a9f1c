#!/usr/bin/env bash
# Run actors on this host for a learner on another one, over the zenoh bridge.
#
#   scripts/remote_actors.sh --connect tcp/LEARNER_HOST:PORT --actors N
#       [--first-index K] [--run-id ID] [--out DIR] [--link-timeout S] [--no-build] [actor flags...]
#
# On the learner's host, start the run with
#   scripts/train.sh --remote-actors N --listen tcp/0.0.0.0:PORT [--actors L] ...
# which prints the command to run here. This script builds the binaries if needed
# (`bridge` with the `remote` feature), starts `bridge --connect`, which joins the
# run and gets this host's block of actor indices (from K if given, else a free one)
# and the run id, then starts N `actor --run-id ID --index i` processes; further
# flags go to every actor. It ends when the learner ends the run (or on Ctrl-C), and
# exits non-zero if the bridge or an actor failed. --no-build uses the binaries in
# target/release as they are.
# Output in --out DIR (default runs/remote-<host>-<time>): bridge.json (this host's
# bridge report), actor-<i>.json (each actor's report).
set -euo pipefail
cd "$(dirname "$0")/.."

connect="" actors="" first="" run_id="" out="" link_timeout="" build=1
[[ -z "${ZCDQN_NO_BUILD:-}" ]] || build=0  # ZCDQN_NO_BUILD=1: as --no-build
actor_args=()
usage_error() { echo "remote_actors.sh: $*" >&2; exit 2; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --connect) connect=${2:?--connect needs tcp/HOST:PORT}; shift 2 ;;
    --actors) actors=${2:?--actors needs a number}; shift 2 ;;
    --first-index) first=${2:?--first-index needs a number}; shift 2 ;;
    --run-id) run_id=${2:?--run-id needs a value}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    --link-timeout) link_timeout=${2:?--link-timeout needs seconds}; shift 2 ;;
    --no-build) build=0; shift ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) actor_args+=("$1"); shift ;;
  esac
done
[[ -n "$connect" ]] || usage_error "--connect tcp/HOST:PORT is required (the learner host's bridge)"
[[ "$actors" =~ ^[0-9]+$ ]] && (( actors >= 1 )) ||
  usage_error "invalid value '${actors}' for --actors: a whole number >= 1 is required"
[[ -z "$first" || "$first" =~ ^[0-9]+$ ]] || usage_error "invalid value '$first' for --first-index: a whole number"
host=$(cat /proc/sys/kernel/hostname 2>/dev/null || echo host)
out=${out:-runs/remote-$host-$(date +%Y%m%d-%H%M%S)-$$}
mkdir -p "$out"

bin=target/release
if (( build )); then
  cargo build --release -q -p actor -p bridge --features bridge/remote
fi
[[ -x "$bin/bridge" && -x "$bin/actor" ]] ||
  { echo "remote_actors.sh: $bin/bridge or $bin/actor is missing (build without --no-build)" >&2; exit 1; }

bridge_args=(--connect "$connect" --actors "$actors" --ready "$out/ready.json" --report "$out/bridge.json")
[[ -z "$first" ]] || bridge_args+=(--first-index "$first")
[[ -z "$run_id" ]] || bridge_args+=(--run-id "$run_id")
[[ -z "$link_timeout" ]] || bridge_args+=(--link-timeout "$link_timeout")
rm -f "$out/ready.json"
"$bin/bridge" "${bridge_args[@]}" &
bridge_pid=$!
declare -a apid=()
stop_all() {
  local p
  for p in "$bridge_pid" "${apid[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
}
trap 'echo "remote_actors.sh: stopping" >&2; stop_all; wait || true; exit 130' INT TERM

# The bridge writes ready.json once the learner host admitted this host.
until [[ -s "$out/ready.json" ]]; do
  if ! kill -0 "$bridge_pid" 2>/dev/null; then
    s=0
    wait "$bridge_pid" || s=$?
    echo "remote_actors.sh: the bridge exited (status $s) before joining the run; see its message above" >&2
    exit $(( s == 0 ? 1 : s ))
  fi
  sleep 0.1
done
run_id=$(sed -n 's/^ *"run_id": *"\([^"]*\)".*/\1/p' "$out/ready.json")
first=$(sed -n 's/^ *"first_index": *\([0-9]*\).*/\1/p' "$out/ready.json")
for ((k = 0; k < actors; k++)); do
  i=$(( first + k ))
  "$bin/actor" --run-id "$run_id" --index "$i" "${actor_args[@]}" >"$out/actor-$i.json" &
  apid[k]=$!
done

# The bridge ends when the learner ends the run (after the actors' final batches).
status=0
wait "$bridge_pid" || status=$?
(( status == 0 )) || echo "remote_actors.sh: the bridge failed (exit $status)" >&2
for _ in $(seq 50); do
  alive=0
  for p in "${apid[@]}"; do kill -0 "$p" 2>/dev/null && alive=1; done
  (( alive )) || break
  sleep 0.1
done
for k in "${!apid[@]}"; do
  kill -TERM "${apid[k]}" 2>/dev/null || true
  s=0
  wait "${apid[k]}" || s=$?
  if (( s != 0 && s != 143 )); then
    echo "remote_actors.sh: actor $(( first + k )) exited with status $s" >&2
    (( status != 0 )) || status=$s
  fi
done
exit "$status"
