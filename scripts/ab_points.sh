#!/usr/bin/env bash
# A/B of sweep points: the same scale_actors.sh points for an older build and this
# one, alternating in one run so the machine's noise hits both, then the ratios.
#
#   scripts/ab_points.sh --base DIR [--rounds R] [--seconds S] [--out OUT] POINT...
#
# DIR is a built checkout of the older code (`git worktree add DIR REV` and
# `cargo build --release --workspace` there). Each POINT is "NAME|BASE FLAGS|NEW FLAGS":
# scale_actors.sh flags for each side (one mode and one actor count each), e.g.
#   "orig-train-2|--modes train --actors 2 --frames 4 --hidden 200,200,200,200,200|--modes train
#    --actors 2 --frames 4 --hidden 200,200,200,200,200 -- --learner-threads auto"
# Round r runs every point base-then-new (odd r) or new-then-base (even r), S seconds
# each (default 10), into OUT/<name>/<side>-<r>/ (default OUT: runs/ab-<time>). Prints
# and writes OUT/ab.md: per point and side the median env steps/s, updates/s and
# weight-broadcast p50/p99 over the rounds, and new/base.
set -euo pipefail
cd "$(dirname "$0")/.."
usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; }
die() { echo "ab_points.sh: $*" >&2; exit 2; }
base="" rounds=2 seconds=10 out="" points=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --base) base=${2:?--base needs a directory}; shift 2 ;;
    --rounds) rounds=${2:?--rounds needs a number}; shift 2 ;;
    --seconds) seconds=${2:?--seconds needs a number}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    -*) die "unknown flag '$1' (see --help)" ;;
    *) points+=("$1"); shift ;;
  esac
done
[[ -n "$base" && -x "$base/scripts/scale_actors.sh" && -x "$base/target/release/launch" ]] ||
  die "--base must be a built checkout (scripts/scale_actors.sh and target/release/launch), got '$base'"
[[ "$rounds" =~ ^[1-9][0-9]*$ ]] || die "invalid value '$rounds' for --rounds: a whole number >= 1"
(( ${#points[@]} > 0 )) || die "no POINT given (see --help)"
for p in "${points[@]}"; do
  [[ $(awk -F'|' '{ print NF }' <<<"$p") == 3 ]] || die "invalid POINT '$p': NAME|BASE FLAGS|NEW FLAGS"
done
out=${out:-runs/ab-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
out=$(cd "$out" && pwd)
[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor -p launcher
here=$PWD

run_side() { # side round name flags...
  local side=$1 r=$2 name=$3; shift 3
  local root=$here
  [[ $side == base ]] && root=$(cd "$base" && pwd)
  echo "ab_points.sh: round $r, $name, $side" >&2
  (cd "$root" && ZCDQN_NO_BUILD=1 scripts/scale_actors.sh --seconds "$seconds" --out "$out/$name/$side-$r" "$@" \
    >/dev/null 2>"$out/$name/$side-$r.log") || echo "ab_points.sh: $name $side round $r failed (see its log)" >&2
}

for ((r = 1; r <= rounds; r++)); do
  for p in "${points[@]}"; do
    IFS='|' read -r name bflags nflags <<<"$p"
    mkdir -p "$out/$name"
    read -ra b <<<"$bflags"
    read -ra n <<<"$nflags"
    if (( r % 2 )); then run_side base "$r" "$name" "${b[@]}"; run_side new "$r" "$name" "${n[@]}"
    else run_side new "$r" "$name" "${n[@]}"; run_side base "$r" "$name" "${b[@]}"; fi
  done
done

# Medians over the rounds, per point and side.
median() { sort -g | awk '{ v[NR] = $1 } END { if (NR == 0) print "nan"; else if (NR % 2) print v[(NR + 1) / 2]; else print (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }
field() { # dir column -> value of the single data row of scaling.csv
  awk -F, -v c="$2" 'NR == 2 { print $c }' "$1/scaling.csv" 2>/dev/null
}
bfield() { # dir column -> value of broadcast.csv's data row
  awk -F, -v c="$2" 'NR == 2 { print $c }' "$1/broadcast.csv" 2>/dev/null
}
{
  echo "| point | side | env steps/s | updates/s | broadcast p50 µs | broadcast p99 µs |"
  echo "|---|---|---|---|---|---|"
  for p in "${points[@]}"; do
    name=${p%%|*}
    declare -A m=()
    for side in base new; do
      dirs=("$out/$name/$side"-*/)
      m[$side,s]=$(for d in "${dirs[@]}"; do field "$d" 3; done | median)
      m[$side,u]=$(for d in "${dirs[@]}"; do field "$d" 5; done | median)
      m[$side,p50]=$(for d in "${dirs[@]}"; do bfield "$d" 5; done | median)
      m[$side,p99]=$(for d in "${dirs[@]}"; do bfield "$d" 6; done | median)
      echo "| $name | $side | ${m[$side,s]} | ${m[$side,u]} | ${m[$side,p50]} | ${m[$side,p99]} |"
    done
    ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (b + 0 > 0 && a != "nan") printf "%.2f", a / b; else print "–" }'; }
    echo "| $name | new/base | $(ratio "${m[new,s]}" "${m[base,s]}") | $(ratio "${m[new,u]}" "${m[base,u]}") | $(ratio "${m[new,p50]}" "${m[base,p50]}") | $(ratio "${m[new,p99]}" "${m[base,p99]}") |"
    unset m
  done
} | tee "$out/ab.md"
echo "ab_points.sh: wrote $out/ab.md ($rounds round(s), ${seconds}s a point)" >&2
