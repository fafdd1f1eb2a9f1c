#!/usr/bin/env bash
# Time-to-solve against peers, in one run on the same machine, seeds alternating
# between peers (seed 1 of every peer, then seed 2, ...) so load drifts hit all alike:
#   ours           scripts/train.sh --until-solved (defaults)
#   sb3            Stable-Baselines3 DQN, rl-zoo CartPole-v1 hyperparameters (scripts/peers/sb3_dqn.py)
#   original       the original study's DQN in PyTorch, 200 episodes (scripts/peers/original_torch.py)
#   ours-original  ours with --preset original (the same algorithm as `original`), 200 episodes
# Prints per-seed JSON lines, then per peer the medians of seconds and env steps to
# solve, and the ratios of sb3 and original over ours; for the same algorithm the
# seconds per update of PyTorch over ours.
#
#   scripts/peers/time_to_solve.sh [--env ENV] [--eval-every N] [SEEDS] [PYTHON]   # PYTHON with torch, gymnasium, stable-baselines3
#   PEERS="ours sb3" scripts/peers/time_to_solve.sh --eval-every 1000 10 .venv/bin/python   # a subset
#   scripts/peers/time_to_solve.sh --env acrobot 5 .venv/bin/python   # ours vs SB3 on Acrobot-v1
#   scripts/peers/time_to_solve.sh --gym LunarLander-v3 --max-steps 500000 5 .venv/bin/python
#
# --gym ENV_ID: ours is `scripts/train.sh --gym ENV_ID` (Python actors of the
# Gymnasium env itself, the venv of scripts/python_env.sh), SB3 the same env with
# rl-zoo's hyperparameters (CartPole-v1, LunarLander-v3). --max-steps N: the budget
# (default 150000). --max-seconds S: every peer also stops after S seconds of
# training (ours: the learner's --max-seconds). OURS_FLAGS: more flags for ours (e.g. tuned settings). With
# CURVES=FILE, every run's evaluations go there, one JSON line a run.
#
# --env cartpole (default), acrobot or mountaincar: ours runs `scripts/train.sh --env ENV`
# with its defaults, SB3 rl-zoo's hyperparameters for that env; the original study's
# peers (original, ours-original) exist for CartPole only and are left out otherwise.
# Every peer uses the same criterion: a greedy evaluation of 20 episodes every N env
# steps (default 1000), solved at the first whose mean reaches the env's threshold in
# Gymnasium's registry (CartPole 475, Acrobot -100, MountainCar -110); at most 150000
# env steps. Every peer is credited its training time only: ours evaluates beside
# training, and the Python peers time their evaluations and take them out.
set -euo pipefail
case "${1:-}" in -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;; esac
cd "$(dirname "$0")/../.."
every=1000
env=cartpole
gym=""
max_steps=150000
max_seconds=""
pos=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --env) env=${2:?--env needs cartpole, acrobot or mountaincar}; shift 2 ;;
    --env=*) env=${1#*=}; shift ;;
    --eval-every) every=${2:?--eval-every needs a number of env steps}; shift 2 ;;
    --eval-every=*) every=${1#*=}; shift ;;
    --gym) gym=${2:?--gym needs a Gymnasium env id}; env=$gym; shift 2 ;;
    --max-steps) max_steps=${2:?--max-steps needs env steps}; shift 2 ;;
    --max-seconds) max_seconds=${2:?--max-seconds needs seconds}; shift 2 ;;
    -*) echo "time_to_solve.sh: unknown flag '$1' (see --help)" >&2; exit 2 ;;
    *) pos+=("$1"); shift ;;
  esac
done
[[ "$every" =~ ^[0-9]+$ ]] && (( every >= 1 )) || { echo "time_to_solve.sh: invalid value '$every' for --eval-every: env steps >= 1" >&2; exit 2; }
(( ${#pos[@]} <= 2 )) || { echo "time_to_solve.sh: at most SEEDS and PYTHON after the flags, got: ${pos[*]}" >&2; exit 2; }
seeds=${pos[0]:-5}
py=${pos[1]:-python3}
[[ "$seeds" =~ ^[0-9]+$ ]] && (( seeds >= 1 )) || { echo "time_to_solve.sh: invalid SEEDS '$seeds': a whole number >= 1" >&2; exit 2; }
case "$env" in cartpole|acrobot|mountaincar|CartPole-v1|LunarLander-v3) ;;
  *) echo "time_to_solve.sh: invalid value '$env' for --env: cartpole, acrobot or mountaincar (or --gym CartPole-v1 or LunarLander-v3)" >&2; exit 2 ;;
esac
[[ "$max_steps" =~ ^[0-9]+$ ]] && (( max_steps >= 1 )) || { echo "time_to_solve.sh: invalid value '$max_steps' for --max-steps: env steps >= 1" >&2; exit 2; }
if [[ -n "$gym" ]]; then how=(--gym "$gym"); else how=(--env "$env"); fi
read -r -a ours_flags <<< "${OURS_FLAGS:-}"
sb3_flags=()
if [[ -n "$max_seconds" ]]; then ours_flags+=(--max-seconds "$max_seconds"); sb3_flags+=(--max-seconds "$max_seconds"); fi
if [[ "$env" == cartpole && -z "$gym" ]]; then peers=${PEERS:-ours sb3 original ours-original}; else peers=${PEERS:-ours sb3}; fi
for peer in $peers; do
  case "$peer" in ours|sb3|original|ours-original) ;;
    *) echo "time_to_solve.sh: unknown peer '$peer' in PEERS (ours, sb3, original, ours-original)" >&2; exit 2 ;;
  esac
  if [[ ( "$env" != cartpole || -n "$gym" ) && "$peer" == *original ]]; then
    echo "time_to_solve.sh: peer '$peer' (the original study) runs CartPole only, not --env $env" >&2; exit 2
  fi
done
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor -p launcher
ours_line() { # peer seed dir
  "$py" - "$1" "$2" "$3" <<'PY'
import csv, json, sys
peer, seed, d = sys.argv[1], int(sys.argv[2]), sys.argv[3]
s = json.load(open(f"{d}/summary.json"))
curve = [(int(r["env_steps"]), float(r["wall_s"]), float(r["mean_return"])) for r in csv.DictReader(open(f"{d}/evals.csv"))]
print(json.dumps({"peer": peer, "seed": seed, "episodes": s["episodes"], "env_steps": s["env_steps"], "updates": s["updates"],
                  "wall_s": round(s["wall_s"], 2), "s_per_update": s["wall_s"] / max(s["updates"], 1),
                  "solved_at_s": s["solved_at_s"], "solved_at_env_steps": s["solved_at_env_steps"],
                  "eval_mean_return": s["eval_mean_return"], "curve": curve}))
PY
}
for s in $(seq "$seeds"); do
  for peer in $peers; do
    case "$peer" in
      ours)
        ZCDQN_NO_BUILD=1 scripts/train.sh "${how[@]}" --until-solved --env-steps "$max_steps" --eval-every "$every" \
          --seed "$s" --quiet --out "$out/ours-$s" "${ours_flags[@]}" >/dev/null 2>&1
        ours_line ours "$s" "$out/ours-$s" | tee -a "$out/all.jsonl" ;;
      ours-original)
        ZCDQN_NO_BUILD=1 scripts/train.sh --preset original --learner-threads 2 --episodes 200 --env-steps 150000 \
          --eval-every "$every" --seed "$s" --quiet --out "$out/ours-original-$s" >/dev/null 2>&1
        ours_line ours-original "$s" "$out/ours-original-$s" | tee -a "$out/all.jsonl" ;;
      sb3) "$py" scripts/peers/sb3_dqn.py --env "$env" --seeds "$s" --max-steps "$max_steps" --eval-every "$every" "${sb3_flags[@]}" \
        | tee -a "$out/all.jsonl" ;;
      original) "$py" scripts/peers/original_torch.py --seeds "$s" --episodes 200 --max-steps 150000 \
        --eval-every "$every" | tee -a "$out/all.jsonl" ;;
    esac
  done
done
[[ -z "${CURVES:-}" ]] || cp "$out/all.jsonl" "$CURVES"
"$py" - "$out/all.jsonl" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
names = {"ours": "ours (defaults)", "sb3-dqn-rlzoo": "SB3 DQN (rl-zoo)", "original-torch": "original, PyTorch",
         "ours-original": "ours, --preset original"}
med, med_steps = {}, {}
inf = float("inf")
for peer, label in names.items():
    rs = [r for r in rows if r["peer"] == peer]
    if not rs:
        continue
    solved = [r for r in rs if r["solved_at_s"] is not None]
    med[peer] = statistics.median(r["solved_at_s"] if r["solved_at_s"] is not None else inf for r in rs)
    med_steps[peer] = statistics.median(r["solved_at_env_steps"] or inf for r in rs)
    worst = max(r["solved_at_s"] if r["solved_at_s"] is not None else inf for r in rs)
    extra = ""
    if "s_per_update" in rs[0]:
        extra = f"; median s/update {statistics.median(r['s_per_update'] for r in rs) * 1e3:.2f} ms"
    print(f"{label}: {len(solved)}/{len(rs)} solved, median seconds to solve {med[peer]:.2f} (worst {worst:.2f}), "
          f"median env steps to solve {med_steps[peer]:.0f}{extra}")
if "ours" in med:
    for peer in ("sb3-dqn-rlzoo", "original-torch"):
        if peer in med:
            r = med[peer] / med["ours"]
            q = med_steps[peer] / med_steps["ours"]
            print(f"{names[peer]} / ours: seconds to solve " + (f"{r:.1f}x" if r != inf else
                  "inf (the peer's median seed never solved)") + (f", env steps to solve {q:.2f}x" if q != inf else ""))
a = [r["s_per_update"] for r in rows if r["peer"] == "original-torch"]
b = [r["s_per_update"] for r in rows if r["peer"] == "ours-original"]
if a and b:
    print(f"same algorithm, seconds per update (acting included): PyTorch / ours = "
          f"{statistics.median(a) / statistics.median(b):.2f}x")
PY
