#!/usr/bin/env bash
# Run actors on this host for a learner on another one, over the zenoh bridge.
#
#   scripts/remote_actors.sh --connect tcp/LEARNER_HOST:PORT --actors N
#       [--first-index K] [--run-id ID] [--out DIR] [--link-timeout S] [--no-build] [actor flags...]
#
# On the learner's host, start the run with
#   scripts/train.sh --remote-actors N --listen tcp/0.0.0.0:PORT [--actors L] ...
# which prints the command to run here. This script builds the binaries if needed
# (`bridge` with the `remote` feature) and runs `launch actors`: it starts `bridge --connect`, which joins the
# run and gets this host's block of actor indices (from K if given, else a free one)
# and the run id, then starts N `actor --run-id ID --index i` processes; further
# flags go to every actor. It ends when the learner ends the run (or on Ctrl-C), and
# exits non-zero if the bridge or an actor failed. --no-build uses the binaries in
# target/release as they are.
# Output in --out DIR (default runs/remote-<host>-<time>): bridge.json (this host's
# bridge report), actor-<i>.json (each actor's report).
# The bridge writes ready.json once the learner host admitted this host.
# The bridge ends when the learner ends the run (after the actors' final batches).
set -euo pipefail
cd "$(dirname "$0")/.."
build=1; [[ -z "${ZCDQN_NO_BUILD:-}" ]] || build=0  # ZCDQN_NO_BUILD=1: as --no-build
args=()
for a in "$@"; do
  case "$a" in
    --no-build) build=0 ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) args+=("$a") ;;
  esac
done
(( ! build )) || cargo build --release -q -p actor -p launcher -p bridge --features bridge/remote
for b in bridge actor launch; do
  [[ -x target/release/$b ]] || { echo "remote_actors.sh: target/release/$b is missing (build without --no-build)" >&2; exit 1; }
done
exec -a remote_actors.sh target/release/launch actors "${args[@]}"
