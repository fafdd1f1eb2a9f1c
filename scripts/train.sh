#!/usr/bin/env bash
# Train with the multi-process system: one learner and N actor processes talking
# over iceoryx2 shared memory, supervised by target/release/launch.
#
#   scripts/train.sh [--actors N] [--max-restarts N] [--wait-for-learner S] [learner train flags...]
#   scripts/train.sh --resume DIR [--actors N] [--max-seconds S] [...]
#   scripts/train.sh --remote-actors R --listen tcp/0.0.0.0:PORT [--actors L] [...]
#   (--no-build, or ZCDQN_NO_BUILD=1 set: use the binaries in target/release as they are)
#
# Builds the release binaries, then runs `launch train` with these flags: it starts
# the learner and the actors, restarts a dead actor with backoff (0.5 s to 8 s, at most
# --max-restarts in a row, default 5), resumes a killed learner from its checkpoint
# when --wait-for-learner is given, stops everything on Ctrl-C, and cleans shared
# memory. With no stopping flag it trains until solved (at most 150000 env steps).
# Output: --out DIR (default runs/<run id>), DIR/actor-<i>.json per actor process.
# The rules in full: `target/release/launch --help` and docs/reliability.md.
set -euo pipefail
cd "$(dirname "$0")/.."
build=1; [[ -z "${ZCDQN_NO_BUILD:-}" ]] || build=0
packages=(-p learner -p actor -p launcher)
args=()
for a in "$@"; do
  case "$a" in
    --no-build) build=0 ;;
    --remote-actors|--remote-actors=*) packages+=(-p bridge --features bridge/remote); args+=("$a") ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) args+=("$a") ;;
  esac
done
(( ! build )) || cargo build --release -q "${packages[@]}"
[[ -x target/release/launch ]] || { echo "train.sh: target/release/launch is missing (build without --no-build)" >&2; exit 1; }
exec -a train.sh target/release/launch train "${args[@]}"
