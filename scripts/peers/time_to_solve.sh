#!/usr/bin/env bash
# Time-to-solve against peers, in one run on the same machine, same seeds:
#   ours           scripts/train.sh --actors 2 --until-solved (defaults)
#   sb3            Stable-Baselines3 DQN, rl-zoo CartPole-v1 hyperparameters (scripts/peers/sb3_dqn.py)
#   original       the original study's DQN in PyTorch, 200 episodes (scripts/peers/original_torch.py)
#   ours-original  ours with --preset original (the same algorithm as `original`), 200 episodes
# Prints per-seed JSON lines, then medians and ratios: solved_at_s of sb3 and original over
# ours, and for the same algorithm the seconds per update of PyTorch over ours.
#
#   scripts/peers/time_to_solve.sh [SEEDS] [PYTHON]   # PYTHON with torch, gymnasium, stable-baselines3
#   PEERS="ours original ours-original" scripts/peers/time_to_solve.sh 5 .venv/bin/python   # a subset
#
# Every peer uses the same criterion: a greedy evaluation of 20 episodes every 2500 env
# steps, solved at the first with mean >= 475; at most 150000 env steps.
set -euo pipefail
case "${1:-}" in -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;; esac
cd "$(dirname "$0")/../.."
seeds=${1:-5}
py=${2:-python3}
peers=${PEERS:-ours sb3 original ours-original}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor
ours_line() { # peer seed dir
  "$py" -c "import json; d=json.load(open('$3/summary.json')); print(json.dumps({'peer':'$1','seed':$2,'episodes':d['episodes'],'env_steps':d['env_steps'],'updates':d['updates'],'wall_s':round(d['wall_s'],2),'s_per_update':d['wall_s']/max(d['updates'],1),'solved_at_s':d['solved_at_s'],'solved_at_env_steps':d['solved_at_env_steps'],'eval_mean_return':d['eval_mean_return']}))"
}
for peer in $peers; do
  case "$peer" in
    ours)
      for s in $(seq "$seeds"); do
        scripts/train.sh --actors 2 --until-solved --env-steps 150000 --eval-every 2500 --seed "$s" --quiet \
          --out "$out/ours-$s" >/dev/null 2>&1
        ours_line ours "$s" "$out/ours-$s" | tee -a "$out/all.jsonl"
      done ;;
    ours-original)
      for s in $(seq "$seeds"); do
        scripts/train.sh --actors 2 --preset original --learner-threads 2 --episodes 200 --env-steps 150000 \
          --eval-every 2500 --seed "$s" --quiet --out "$out/ours-original-$s" >/dev/null 2>&1
        ours_line ours-original "$s" "$out/ours-original-$s" | tee -a "$out/all.jsonl"
      done ;;
    sb3) "$py" scripts/peers/sb3_dqn.py --seeds $(seq "$seeds") --max-steps 150000 | tee -a "$out/all.jsonl" ;;
    original) "$py" scripts/peers/original_torch.py --seeds $(seq "$seeds") --episodes 200 --max-steps 150000 |
      tee -a "$out/all.jsonl" ;;
    *) echo "time_to_solve.sh: unknown peer '$peer' in PEERS (ours, sb3, original, ours-original)" >&2; exit 2 ;;
  esac
done
"$py" - "$out/all.jsonl" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
names = {"ours": "ours (defaults)", "sb3-dqn-rlzoo": "SB3 DQN (rl-zoo)", "original-torch": "original, PyTorch",
         "ours-original": "ours, --preset original"}
med = {}
for peer, label in names.items():
    rs = [r for r in rows if r["peer"] == peer]
    if not rs:
        continue
    solved = [r["solved_at_s"] for r in rs if r["solved_at_s"] is not None]
    v = [r["solved_at_s"] if r["solved_at_s"] is not None else float("inf") for r in rs]
    med[peer] = statistics.median(v)
    extra = ""
    if "s_per_update" in rs[0]:
        extra = f"; median s/update {statistics.median(r['s_per_update'] for r in rs) * 1e3:.2f} ms"
    walls = statistics.median(r.get("wall_s", float("nan")) for r in rs)
    print(f"{label}: {len(solved)}/{len(rs)} solved, median solved_at_s {med[peer]:.2f}, median wall {walls:.1f} s{extra}")
if "ours" in med:
    for peer in ("sb3-dqn-rlzoo", "original-torch"):
        if peer in med:
            r = med[peer] / med["ours"]
            print(f"time-to-solve ratio {names[peer]} / ours: " + (f"{r:.1f}x" if r != float("inf") else
                  "inf (the peer's median seed never solved)"))
a = [r["s_per_update"] for r in rows if r["peer"] == "original-torch"]
b = [r["s_per_update"] for r in rows if r["peer"] == "ours-original"]
if a and b:
    print(f"same algorithm, seconds per update (acting included): PyTorch / ours = "
          f"{statistics.median(a) / statistics.median(b):.2f}x")
PY
