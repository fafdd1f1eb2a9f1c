#!/usr/bin/env bash
# Actor-count sweep: env steps/s, transport and training throughput by actor count.
#
#   scripts/scale_actors.sh [--actors "1 2 4 8 16"] [--seconds 20] [--out DIR] [--pin]
#                           [--modes "local collect train"] [--frames K] [--hidden W,W,...]
#                           [--envs M] [-- learner train flags...]
#
# For each actor count N it runs three modes (or those --modes names), S seconds each:
#   local    N `actor --local` processes: env + policy network, transport off (the ceiling)
#   collect  learner `--collect-only` + N actors: transitions go through iceoryx2 into the
#            replay buffer, no training (measures the transport)
#   train    learner + N actors, the full system with defaults
# --frames/--hidden pick the network for all three modes (default: the 4-64-64-2 default
# network; the original study's is --frames 4 --hidden 200,200,200,200,200). --envs M: each
# actor steps M environments in lockstep (`actor --envs M`, `--envs-per-actor M`). Flags after
# `--` go to `learner train` in collect and train mode.
# --pin puts the learner on the first allowed CPU and actor i on CPU (i+1) mod #CPUs.
# Nothing is pinned otherwise.
#
# Writes DIR/<mode>-<N>/ (the run directories and actor-<i>.json reports), then
# DIR/scaling.csv, DIR/scaling.md, DIR/scaling.png, DIR/broadcast.csv and DIR/memory.csv
# (each process's resident memory), and prints the
# table. Default DIR: runs/scaling-<time>. Ctrl-C stops every process it started.
set -euo pipefail
cd "$(dirname "$0")/.."

counts="1 2 4 8 16"
seconds=20
out=""
pin=0
modes="local collect train"
net=()
envs=1
extra=()
usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; }
die() { echo "scale_actors.sh: $*" >&2; exit 2; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --actors) counts=${2:?--actors needs a list like \"1 2 4\"}; shift 2 ;;
    --seconds) seconds=${2:?--seconds needs a number}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    --pin) pin=1; shift ;;
    --modes) modes=${2:?--modes needs a list like \"collect train\"}; shift 2 ;;
    --frames|--hidden) net+=("$1" "${2:?$1 needs a value}"); shift 2 ;;
    --envs) envs=${2:?--envs needs a number}; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) usage; exit 0 ;;
    *) die "unknown flag '$1' (see --help; learner flags go after --)" ;;
  esac
done
[[ "$seconds" =~ ^[0-9]+([.][0-9]+)?$ ]] && awk "BEGIN{exit !($seconds > 0)}" ||
  die "invalid value '$seconds' for --seconds: a number of seconds > 0"
for n in $counts; do
  [[ "$n" =~ ^[0-9]+$ ]] && (( n >= 1 && n <= 60 )) || die "invalid actor count '$n' in --actors: whole numbers 1 to 60"
done
[[ "$envs" =~ ^[0-9]+$ ]] && (( envs >= 1 && envs <= 256 )) || die "invalid value '$envs' for --envs: 1 to 256 environments"
[[ -n "${counts// /}" ]] || die "--actors is empty: give counts like \"1 2 4\""
for m in $modes; do
  [[ "$m" == local || "$m" == collect || "$m" == train ]] || die "invalid mode '$m' in --modes: local, collect or train"
done
[[ -n "${modes// /}" ]] || die "--modes is empty: give modes like \"collect train\""
out=${out:-runs/scaling-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out" 2>/dev/null && [[ -w "$out" ]] || die "cannot write to --out directory '$out'"

[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor -p launcher
bin=target/release

# CPUs this script may use (taskset/cgroup limits included), for --pin.
mapfile -t cpus < <(taskset -cp $$ | sed 's/.*: //' | tr ',' '\n' |
  awk -F- '{ if (NF == 2) for (i = $1; i <= $2; i++) print i; else print $1 }')
pin_cmd() { # slot -> command prefix
  if (( pin )); then echo "taskset -c ${cpus[$(( $1 % ${#cpus[@]} ))]}"; fi
}

pids=()
stop_all() {
  # TERM, not INT: background children of a script ignore SIGINT unless they handle it.
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  sleep 1
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  # Remove what killed processes left in /dev/shm and /tmp/iceoryx2.
  "$bin/actor" --cleanup >/dev/null 2>&1 || true
}
trap 'echo "scale_actors.sh: interrupted, stopping ${#pids[@]} process(es)" >&2; stop_all; exit 130' INT TERM

# Waits for the given pids; kills them if they outlive the deadline (seconds from now).
wait_all() {
  local deadline=$(( SECONDS + $1 )); shift
  local p
  for p in "$@"; do
    while kill -0 "$p" 2>/dev/null; do
      if (( SECONDS > deadline + 5 )); then
        kill -KILL "$p" 2>/dev/null || true
      elif (( SECONDS > deadline )); then
        # TERM first: the launcher stops its learner and actors on it.
        echo "scale_actors.sh: process $p overran, stopping it" >&2
        kill -TERM "$p" 2>/dev/null || true
      fi
      sleep 0.2
    done
    wait "$p" || echo "scale_actors.sh: process $p exited with status $?" >&2
  done
}

grace=$(( ${seconds%.*} + 30 ))
for n in $counts; do
  for mode in $modes; do
    dir="$out/$mode-$n"
    rm -rf "$dir"
    mkdir -p "$dir"
    echo "scale_actors.sh: $mode, $n actor(s), ${seconds}s" >&2
    pids=()
    if [[ $mode == local ]]; then
      for ((i = 0; i < n; i++)); do
        $(pin_cmd $((i + 1))) "$bin/actor" --local --index "$i" --seconds "$seconds" --envs "$envs" "${net[@]}" \
          >"$dir/actor-$i.json" &
        pids+=("$!")
      done
    else
      # The learner and n actors, started by the launcher (no restarts: a point
      # where a process died is not a measurement).
      flags=(--quiet --run-id "scale-$$-$mode-$n-$RANDOM" --actors "$n" --max-restarts 0 --max-seconds "$seconds")
      flags+=(--out "$dir" --envs-per-actor "$envs" "${net[@]}")
      (( pin )) && flags+=(--pin)
      [[ $mode == collect ]] && flags+=(--collect-only)
      "$bin/launch" train "${flags[@]}" "${extra[@]}" >"$dir/learner.log" 2>&1 &
      pids+=("$!")
    fi
    wait_all "$grace" "${pids[@]}"
  done
done
pids=()
"$bin/learner" scaling --dir "$out"
echo "scale_actors.sh: wrote $out/scaling.csv, scaling.md, scaling.png, broadcast.csv, memory.csv" >&2
