#!/usr/bin/env bash
# Env steps/s by observation size: the grid world of examples/gridworld at 5 x 5 (25
# observation floats) and 8 x 16 (128), served by the stock learner from its spec
# (`learner train --env-spec`), with 2 of its actors, in collect mode (transport and
# replay, no training) and in train mode; CartPole (4 floats) in collect mode beside
# them. Alternates the points for R rounds, S seconds each, and prints the medians.
#
#   scripts/obs_size_rate.sh [--rounds R] [--seconds S] [--actors N] [--out DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; }
die() { echo "obs_size_rate.sh: $*" >&2; exit 2; }
rounds=3 seconds=8 actors=2 out=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --rounds) rounds=${2:?--rounds needs a number}; shift 2 ;;
    --seconds) seconds=${2:?--seconds needs a number}; shift 2 ;;
    --actors) actors=${2:?--actors needs a number}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) die "unknown argument '$1' (see --help)" ;;
  esac
done
[[ "$rounds" =~ ^[1-9][0-9]*$ ]] || die "invalid value '$rounds' for --rounds: a whole number >= 1"
[[ "$actors" =~ ^[1-9][0-9]*$ ]] || die "invalid value '$actors' for --actors: a whole number >= 1"
out=${out:-runs/obs-size-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor -p gridworld
bin=target/release
spec() { # WxH -> spec file of that grid
  local w=${1%x*} h=${1#*x}
  local f="$out/spec-$1.json"
  awk -v w="$w" -v h="$h" 'BEGIN { t = 4 * (w + h); printf "{\"name\": \"GridWorld-%dx%d-v0\", \"obs_dim\": %d, \"num_actions\": 4, \"time_limit\": %d, \"solved_return\": 0.9, \"return_range\": [%g, 1.0]}\n", w, h, w * h, t, -0.01 * t }' > "$f"
  echo "$f"
}
point() { # name grid(WxH or cartpole) mode round
  local name=$1 grid=$2 mode=$3 r=$4 dir="$out/$1-$4" id="obs-$$-$1-$4"
  local flags=(train --run-id "$id" --actors "$actors" --max-seconds "$seconds" --quiet --out "$dir")
  [[ $mode == collect ]] && flags+=(--collect-only)
  local actor=("$bin/actor")
  if [[ $grid != cartpole ]]; then flags+=(--env-spec "$(spec "$grid")"); actor=("$bin/gridworld-actor"); fi
  echo "obs_size_rate.sh: round $r, $name" >&2
  "$bin/learner" "${flags[@]}" >/dev/null 2>"$dir.log" &
  local lpid=$!
  local pids=()
  for ((i = 0; i < actors; i++)); do
    GRIDWORLD=$grid "${actor[@]}" --run-id "$id" --index "$i" >/dev/null 2>>"$dir.log" &
    pids+=($!)
  done
  wait "$lpid" || echo "obs_size_rate.sh: $name round $r: the learner failed (see $dir.log)" >&2
  wait "${pids[@]}" 2>/dev/null || true
}
points=("cartpole-4-collect|cartpole|collect" "grid-25-collect|5x5|collect" "grid-128-collect|8x16|collect"
        "grid-25-train|5x5|train" "grid-128-train|8x16|train")
for ((r = 1; r <= rounds; r++)); do
  for p in "${points[@]}"; do IFS='|' read -r name grid mode <<<"$p"; point "$name" "$grid" "$mode" "$r"; done
done
median() { sort -g | awk '{ v[NR] = $1 } END { if (NR == 0) print "nan"; else if (NR % 2) print v[(NR + 1) / 2]; else print (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }
num() { grep -o "\"$1\": *[0-9.e+-]*" "$2" | head -1 | sed 's/.*: *//'; }
{
  echo "| point | observation floats | bytes a transition on the wire | env steps/s (median) | updates/s (median) | rounds |"
  echo "|---|---|---|---|---|---|"
  for p in "${points[@]}"; do
    IFS='|' read -r name grid mode <<<"$p"
    d=$(cut -d- -f2 <<<"$name")
    steps=$(for f in "$out/$name"-*/summary.json; do [[ -f $f ]] && num env_steps_per_s "$f"; done | median)
    updates=$(for f in "$out/$name"-*/summary.json; do [[ -f $f ]] && num updates_per_s "$f"; done | median)
    n=$(ls "$out/$name"-*/summary.json 2>/dev/null | wc -l)
    printf '| %s | %d | %d | %.0f | %.0f | %d |\n' "$name" "$d" $((40 + 8 * d)) "$steps" "$updates" "$n"
  done
} | tee "$out/obs_size.md"
