#!/usr/bin/env bash
# Instructions the learner executes in collect mode (callgrind: a count, not a time,
# so it does not depend on the machine's load): it takes N CartPole transitions from 2
# actors into the replay, for this checkout and, with --base DIR, for another built one.
#
#   scripts/learner_instructions.sh [--base DIR] [--env-steps N] [--out DIR]
#
# Needs valgrind. Prints one line per side: the learner's total instruction count and
# the transitions it took in; the callgrind files stay in OUT (default runs/instructions-<time>).
set -euo pipefail
cd "$(dirname "$0")/.."
usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; }
die() { echo "learner_instructions.sh: $*" >&2; exit 2; }
base="" steps=200000 out=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --base) base=${2:?--base needs a directory}; shift 2 ;;
    --env-steps) steps=${2:?--env-steps needs a number}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) die "unknown argument '$1' (see --help)" ;;
  esac
done
command -v valgrind >/dev/null || die "valgrind is not installed (apt-get install valgrind)"
[[ "$steps" =~ ^[1-9][0-9]*$ ]] || die "invalid value '$steps' for --env-steps: a whole number >= 1"
[[ -z "$base" || -x "$base/target/release/learner" ]] || die "--base must be a built checkout (target/release/learner), got '$base'"
out=${out:-runs/instructions-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor
sides=(new); [[ -n "$base" ]] && sides=(base new)
for side in "${sides[@]}"; do
  root=$PWD; [[ $side == base ]] && root=$(cd "$base" && pwd)
  id="instr-$side-$$"
  valgrind --tool=callgrind --callgrind-out-file="$out/$side.callgrind" "$root/target/release/learner" train \
    --run-id "$id" --actors 2 --collect-only --env-steps "$steps" --quiet --out "$out/$side-run" >"$out/$side.log" 2>&1 &
  learner=$!
  for i in 0 1; do
    "$root/target/release/actor" --run-id "$id" --index "$i" --connect-timeout 60 --learner-timeout 30 >/dev/null 2>>"$out/$side.log" &
  done
  wait "$learner" || die "the $side learner failed (see $out/$side.log)"
  wait
  total=$(callgrind_annotate "$out/$side.callgrind" 2>/dev/null | awk '/PROGRAM TOTALS/ && !done { gsub(",", "", $1); print $1; done = 1 }')
  taken=$(grep -o '"transitions_received": *[0-9]*' "$out/$side-run/summary.json" | grep -o '[0-9]*$')
  echo "$side: $total instructions for $taken transitions"
done
