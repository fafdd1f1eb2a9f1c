#!/usr/bin/env bash
# Does the learner pause when an actor dies? For seeds 1..N: scripts/train.sh with 2
# actors for 10 s, SIGKILL one actor at 4 s, and print the longest gap between
# logged episodes (metrics.csv wall_s) in the 3 s before and in the 3 s after the kill.
#
#   scripts/kill_pause.sh [--runs N] [--out DIR]     # table in DIR/pause.csv
set -euo pipefail
cd "$(dirname "$0")/.."
runs=6
out=runs/kill-pause-$(date +%Y%m%d-%H%M%S)
while [[ $# -gt 0 ]]; do
  case "$1" in
    --runs) runs=${2:?--runs needs a number}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "kill_pause.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ "$runs" =~ ^[1-9][0-9]*$ ]] || { echo "kill_pause.sh: invalid value '$runs' for --runs: a whole number >= 1" >&2; exit 2; }
[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor
mkdir -p "$out"
csv=$out/pause.csv
echo "seed,kill_at_s,max_gap_before_s,max_gap_after_s" | tee "$csv"
for ((seed = 1; seed <= runs; seed++)); do
  dir=$out/seed-$seed
  scripts/train.sh --actors 2 --max-seconds 10 --checkpoint-every 0 --eval-every 0 --quiet --seed "$seed" --out "$dir" 2>/dev/null &
  train=$!
  # Wait for the run to be up, then 4 s more.
  until [[ -s "$dir/metrics.csv" ]] && (( $(wc -l <"$dir/metrics.csv") > 1 )); do sleep 0.1; done
  sleep 4
  victim=$(pgrep -P "$train" -x actor | head -n 1)
  at=$(tail -n 1 "$dir/metrics.csv" | cut -d, -f1)
  kill -KILL "$victim"
  wait "$train" || true
  awk -F, -v k="$at" -v seed="$seed" 'NR > 1 {
      w = $1; if (p != "") { g = w - p; if (w > k - 3 && w <= k && g > b) b = g; if (w > k && w <= k + 3 && g > a) a = g } p = w
    } END { printf "%d,%.2f,%.3f,%.3f\n", seed, k, b, a }' "$dir/metrics.csv" | tee -a "$csv"
done
