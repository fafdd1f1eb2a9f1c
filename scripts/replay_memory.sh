#!/usr/bin/env bash
# How the processes' memory grows with the replay capacity: a collect run (learner
# --collect-only + N actors, through scripts/scale_actors.sh) per capacity, long enough
# to fill the buffer, then each process's resident memory.
#
#   scripts/replay_memory.sh [--capacities "10000 100000 1000000"] [--actors 2] [--seconds 8]
#                            [--out DIR] [--frames K] [--hidden W,W,...]
#
# Writes DIR/buffer-<C>/ (scale_actors.sh's directories) and DIR/replay_memory.md and
# .csv: per capacity the transitions taken in, the learner's peak RSS, private and
# shared resident memory, the actors' largest, and the learner's private memory per
# replay slot. Default DIR: runs/replay-memory-<time>.
set -euo pipefail
cd "$(dirname "$0")/.."
die() { echo "replay_memory.sh: $*" >&2; exit 2; }
caps="10000 100000 1000000" actors=2 seconds=8 out="" net=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --capacities) caps=${2:?--capacities needs a list}; shift 2 ;;
    --actors) actors=${2:?--actors needs a number}; shift 2 ;;
    --seconds) seconds=${2:?--seconds needs a number}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    --frames|--hidden) net+=("$1" "${2:?$1 needs a value}"); shift 2 ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) die "unknown flag '$1' (see --help)" ;;
  esac
done
for c in $caps; do [[ "$c" =~ ^[1-9][0-9]*$ ]] || die "invalid capacity '$c' in --capacities: whole numbers >= 1"; done
[[ "$actors" =~ ^[1-9][0-9]*$ ]] || die "invalid value '$actors' for --actors: a whole number >= 1"
out=${out:-runs/replay-memory-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor -p launcher
for c in $caps; do
  echo "replay_memory.sh: capacity $c" >&2
  ZCDQN_NO_BUILD=1 scripts/scale_actors.sh --actors "$actors" --seconds "$seconds" --modes collect \
    --out "$out/buffer-$c" "${net[@]}" -- --buffer "$c" >/dev/null 2>"$out/buffer-$c.log" ||
    die "the run with capacity $c failed (see $out/buffer-$c.log)"
done
memory_table() {
  echo "capacity,transitions,learner_peak_rss_mb,learner_anon_mb,learner_shmem_mb,actor_peak_rss_mb,learner_anon_bytes_per_slot"
  for c in $caps; do
    local d="$out/buffer-$c/collect-$actors"
    local recv; recv=$(grep -o '"transitions_received": *[0-9]*' "$d/summary.json" | grep -o '[0-9]*$')
    local row; row=$(awk -F, 'NR == 2 { print $3 "," $4 "," $5 "," $6 }' "$out/buffer-$c/memory.csv")
    local anon; anon=$(cut -d, -f2 <<<"$row")
    local filled=$(( recv < c ? recv : c ))
    echo "$c,$recv,$row,$(awk -v a="$anon" -v n="$filled" 'BEGIN { printf "%.0f", a * 1e6 / n }')"
  done
}
memory_table >"$out/replay_memory.csv"
{
  echo "Resident memory by replay capacity ($actors actors, collect mode, ${seconds}s each; MB = 10^6 bytes)."
  echo
  echo "| capacity | transitions taken in | learner peak | learner private | learner shared | actor peak | learner private per stored slot (bytes) |"
  echo "|---|---|---|---|---|---|---|"
  tail -n +2 "$out/replay_memory.csv" | awk -F, '{ printf "| %s | %s | %s | %s | %s | %s | %s |\n", $1, $2, $3, $4, $5, $6, $7 }'
} | tee "$out/replay_memory.md"
echo "replay_memory.sh: wrote $out/replay_memory.md and .csv" >&2
