#!/usr/bin/env bash
# Time-to-solve, ours vs Stable-Baselines3 DQN (rl-zoo hyperparameters), in one run
# on the same machine: SEEDS seeds of `scripts/train.sh --actors 2 --until-solved`,
# then the same seeds of scripts/peers/sb3_dqn.py. Prints per-seed lines, the medians
# of solved_at_s and their ratio.
#
#   scripts/peers/time_to_solve.sh [SEEDS] [PYTHON]     # PYTHON with stable-baselines3 installed
set -euo pipefail
cd "$(dirname "$0")/../.."
seeds=${1:-5}
py=${2:-python3}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cargo build --release -q -p learner -p actor
for s in $(seq "$seeds"); do
  scripts/train.sh --actors 2 --until-solved --env-steps 150000 --eval-every 2500 --seed "$s" --quiet --out "$out/ours-$s" >/dev/null 2>&1
  "$py" -c "import json,sys; d=json.load(open('$out/ours-$s/summary.json')); print(json.dumps({'peer':'ours','seed':$s,'solved_at_s':d['solved_at_s'],'solved_at_env_steps':d['solved_at_env_steps']}))" | tee -a "$out/all.jsonl"
done
"$py" scripts/peers/sb3_dqn.py --seeds $(seq "$seeds") --max-steps 150000 | tee -a "$out/all.jsonl"
"$py" - "$out/all.jsonl" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def med(peer):
    v = [r["solved_at_s"] if r["solved_at_s"] is not None else float("inf") for r in rows if r["peer"] == peer]
    return statistics.median(v), sum(r["solved_at_s"] is not None for r in rows if r["peer"] == peer), len(v)
ours, sb3 = med("ours"), med("sb3-dqn-rlzoo")
print(f"ours: median solved_at_s {ours[0]:.2f} ({ours[1]}/{ours[2]} solved)")
print(f"sb3:  median solved_at_s {sb3[0]:.2f} ({sb3[1]}/{sb3[2]} solved)")
print(f"ratio sb3/ours: {sb3[0] / ours[0]:.1f}x")
PY
