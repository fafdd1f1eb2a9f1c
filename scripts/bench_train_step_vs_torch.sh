#!/usr/bin/env bash
# Ratio of our learner update to PyTorch's, measured alternately in one run so
# machine noise hits both: ROUNDS × (cargo bench train_step, then the PyTorch script).
#
#   scripts/bench_train_step_vs_torch.sh [ROUNDS] [PYTHON]
#
# PYTHON must have torch installed (default: python3). Prints one line per case with
# the median of each side's per-round estimate and the ratio torch/ours (>1: we are faster).
set -euo pipefail
case "${1:-}" in -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;; esac
cd "$(dirname "$0")/.."
rounds=${1:-3}
py=${2:-python3}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cargo bench -p learner --bench train_step --no-run >/dev/null 2>&1
for r in $(seq "$rounds"); do
  cargo bench -p learner --bench train_step -- --warm-up-time 1 --measurement-time 3 "train step" 2>/dev/null \
    | awk '/^train step/ {name=$0} /time:/ {v=$4; u=$5; if (u=="ms") v*=1000; if (u=="ns") v/=1000; print name "\t" v}' >>"$out/rust.tsv"
  "$py" scripts/bench_torch_train_step.py --seconds 3 --threads 2 >>"$out/torch.jsonl"
done
"$py" - "$out" <<'PY'
import json, statistics, sys, collections
d = sys.argv[1]
rust = collections.defaultdict(list)
for line in open(f"{d}/rust.tsv"):
    name, us = line.rstrip("\n").split("\t")
    rust[name.strip()].append(float(us))
torch = collections.defaultdict(list)
for line in open(f"{d}/torch.jsonl"):
    j = json.loads(line)
    torch[j["case"]].append(j["median_us"])
print(f"{'case':58} {'ours µs':>9} {'torch µs':>9} {'ratio':>6}")
for name, vals in sorted(rust.items()):
    # "train step Dqn original 16-5x200-2 batch 256 threads 2" -> torch case name (2 threads only)
    if not name.endswith("threads 2") and "small" not in name:
        continue
    key = name.rsplit(" threads", 1)[0].replace("Dqn", "dqn").replace("Ddqn", "ddqn")
    if key not in torch:
        continue
    ours, theirs = statistics.median(vals), statistics.median(torch[key])
    print(f"{name:58} {ours:9.1f} {theirs:9.1f} {theirs / ours:6.2f}")
PY
