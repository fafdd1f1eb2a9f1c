#!/usr/bin/env bash
# Train with the multi-process system: one learner and N actor processes talking
# over iceoryx2 shared memory.
#
#   scripts/train.sh [--actors N] [learner train flags...]
#
# Builds release binaries if needed, starts `learner train` (all flags but --actors
# are passed to it) and N `actor --run-id ID --index i` processes, shows the learner's
# live progress, and stops every child on Ctrl-C or when training ends. Exits
# non-zero if any process failed. With no stopping flag it trains until solved
# (first greedy evaluation with mean >= 475 over 20 episodes, at most 150000 env steps).
# Output: --out DIR (default runs/<run id>), plus DIR/actor-<i>.json per actor.
set -euo pipefail
cd "$(dirname "$0")/.."

actors=2
run_id=""
out=""
stop_given=0
args=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --actors) actors=${2:?--actors needs a number}; shift 2 ;;
    --actors=*) actors=${1#*=}; shift ;;
    --run-id) run_id=${2:?--run-id needs a value}; shift 2 ;;
    --run-id=*) run_id=${1#*=}; shift ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    --out=*) out=${1#*=}; shift ;;
    --episodes|--env-steps|--max-seconds|--until-solved|--episodes=*|--env-steps=*|--max-seconds=*)
      stop_given=1; args+=("$1"); shift ;;
    -h|--help)
      sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) args+=("$1"); shift ;;
  esac
done
if ! [[ "$actors" =~ ^[0-9]+$ ]] || (( actors < 1 )); then
  echo "train.sh: invalid value '$actors' for --actors: a whole number >= 1" >&2
  exit 2
fi
(( stop_given )) || args+=(--until-solved --env-steps 150000)
run_id=${run_id:-run-$(date +%Y%m%d-%H%M%S)-$$}
out=${out:-runs/$run_id}

cargo build --release -q -p learner -p actor
bin=target/release

pids=()
stop_all() {
  for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; done
}
# Files of processes that died without cleaning up (SIGKILL, OOM) go with the run.
cleanup_shm() { "$bin/actor" --cleanup >/dev/null 2>&1 || true; }
on_signal() {
  echo "train.sh: stopping ${#pids[@]} process(es)" >&2
  stop_all
  wait || true
  cleanup_shm
  exit 130
}
trap on_signal INT TERM

"$bin/learner" train --run-id "$run_id" --actors "$actors" --out "$out" "${args[@]}" &
learner_pid=$!
pids+=("$learner_pid")
mkdir -p "$out"
for ((i = 0; i < actors; i++)); do
  "$bin/actor" --run-id "$run_id" --index "$i" >"$out/actor-$i.json" &
  pids+=("$!")
done

status=0
wait "$learner_pid" || status=$?
if (( status != 0 )); then
  echo "train.sh: learner failed (exit $status)" >&2
  stop_all
fi
for p in "${pids[@]:1}"; do
  s=0
  wait "$p" || s=$?
  if (( s != 0 )); then
    echo "train.sh: an actor failed (exit $s)" >&2
    (( status == 0 )) && status=$s
  fi
done
cleanup_shm
exit "$status"
