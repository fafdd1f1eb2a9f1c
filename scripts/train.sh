#!/usr/bin/env bash
# Train with the multi-process system: one learner and N actor processes talking
# over iceoryx2 shared memory, supervised by target/release/launch.
#
#   scripts/train.sh [--actors N] [--max-restarts N] [--wait-for-learner S] [learner train flags...]
#   scripts/train.sh --resume DIR [--actors N] [--max-seconds S] [...]
#   scripts/train.sh --remote-actors R --listen tcp/0.0.0.0:PORT [--actors L] [...]
#   scripts/train.sh --top [...]   (the same run, watched live in `learner top`)
#   scripts/train.sh --env acrobot [...]   (or mountaincar; default cartpole: docs/envs.md)
#   scripts/train.sh --gym ENV_ID [--actors N] [--envs-per-actor M] [--time-limit T] [...]
#     (Python actors of any Gymnasium env with Discrete actions and a flat Box
#     observation, e.g. CartPole-v1 or LunarLander-v3, and a Python evaluator: needs the
#     venv of scripts/python_env.sh, whose zcdqn package this script rebuilds; docs/gym.md)
#   (--no-build, or ZCDQN_NO_BUILD=1 set: use the binaries in target/release as they are)
#
# Builds the release binaries, then runs `launch train` with these flags: it starts
# the learner and the actors, restarts a dead actor with backoff (0.5 s to 8 s, at most
# --max-restarts in a row, default 5), resumes a killed learner from its checkpoint
# when --wait-for-learner is given, stops everything on Ctrl-C, and cleans shared
# memory. With no stopping flag it trains until solved (at most 150000 env steps).
# Output: --out DIR (default runs/<run id>), DIR/actor-<i>.json per actor process.
# The rules in full: `target/release/launch --help` and docs/reliability.md.
# --top: training runs in the background (its output in ${TMPDIR:-/tmp}/train-<run id>.log)
# and the terminal shows `learner top` until the run ends; q closes the view and the
# run goes on (attach again with `target/release/learner top --run-id ID`), Ctrl-C
# outside the view stops it.
set -euo pipefail
cd "$(dirname "$0")/.."
build=1; [[ -z "${ZCDQN_NO_BUILD:-}" ]] || build=0
packages=(-p learner -p actor -p launcher)
args=() top=0 run_id="" prev="" gym=0
for a in "$@"; do
  [[ "$prev" == --run-id ]] && run_id=$a
  prev=$a
  case "$a" in
    --no-build) build=0 ;;
    --gym|--gym=*) gym=1; args+=("$a") ;;
    --top) top=1 ;;
    --run-id=*) run_id=${a#--run-id=}; args+=("$a") ;;
    --remote-actors|--remote-actors=*) packages+=(-p bridge --features bridge/remote); args+=("$a") ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) args+=("$a") ;;
  esac
done
(( ! build )) || cargo build --release -q "${packages[@]}"
if (( gym )) && [[ -z "${ZCDQN_PYTHON:-}" ]]; then
  # The venv's python, if scripts/python_env.sh made it (the launcher says how otherwise).
  py=$(scripts/python_env.sh --path)
  if [[ -x "$py" ]]; then
    export ZCDQN_PYTHON=$py
    # Rebuild the zcdqn package from these sources (quick when nothing changed).
    (( ! build )) || scripts/python_env.sh >/dev/null
  fi
fi
[[ -x target/release/launch ]] || { echo "train.sh: target/release/launch is missing (build without --no-build)" >&2; exit 1; }
if (( ! top )); then
  exec -a train.sh target/release/launch train "${args[@]}"
fi
if [[ -z "$run_id" ]]; then
  run_id="run-$(date +%s)-$$"
  args=(--run-id "$run_id" "${args[@]}")
fi
log="${TMPDIR:-/tmp}/train-$run_id.log"
(exec -a train.sh target/release/launch train "${args[@]}") >"$log" 2>&1 &
pid=$!
trap 'kill -INT "$pid" 2>/dev/null || true' INT TERM
target/release/learner top --run-id "$run_id" --wait 30 ||
  echo "train.sh: the view could not attach; see $log" >&2
if kill -0 "$pid" 2>/dev/null; then
  echo "train.sh: training goes on (pid $pid, output in $log); watch it again with: target/release/learner top --run-id $run_id" >&2
fi
status=0
wait "$pid" || status=$?
tail -n 2 "$log" >&2
exit "$status"
