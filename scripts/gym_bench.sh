#!/usr/bin/env bash
# Collection with Python actors (docs/gym.md), measured side by side on this machine:
#
#   scripts/gym_bench.sh [--steps N] [--rounds R] [--dir DIR]
#
# env steps/s of the Python actors (scripts/gym_actor.py) with the learner in
# --collect-only, on CartPole-v1 and LunarLander-v3 (N/2 steps), 1 and 2 actors,
# --envs-per-actor 1 and 8; next to a bare Gymnasium loop of the same vector env
# (random actions, no transport: scripts/gym_bench.py) and Stable-Baselines3 DQN's own
# collection (scripts/peers/sb3_dqn.py --collect). R rounds (default 3), in turn.
# Ours is each actor's env steps over its own wall time (from joining to exit),
# summed over the actors. Writes DIR/collect.csv (default docs/benchmarks/issue28).
# Time to solve against SB3: scripts/peers/time_to_solve.sh --gym ENV_ID.
#
# Needs the venv of scripts/python_env.sh (ZCDQN_PYTHON) and, for SB3, a python
# with stable-baselines3 and torch: ZCDQN_BENCH_PYTHON (default
# ~/.cache/zc-dqn/bench-venv/bin/python; python3 -m venv DIR && DIR/bin/pip install
# stable-baselines3==2.9.2 "gymnasium[box2d]==1.4.0").
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;; esac
dir=docs/benchmarks/issue28 steps=40000 rounds=3
while (( $# )); do
  case "$1" in
    --dir) dir=${2:?--dir needs a directory}; shift 2 ;;
    --steps) steps=${2:?--steps needs env steps}; shift 2 ;;
    --rounds) rounds=${2:?--rounds needs a count}; shift 2 ;;
    *) echo "gym_bench.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
py=${ZCDQN_PYTHON:-$(scripts/python_env.sh --path)}
bench=${ZCDQN_BENCH_PYTHON:-$HOME/.cache/zc-dqn/bench-venv/bin/python}
[[ -x "$py" ]] || { echo "gym_bench.sh: no venv python at $py (scripts/python_env.sh)" >&2; exit 2; }
[[ -x "$bench" ]] || { echo "gym_bench.sh: no SB3 python at $bench (see --help)" >&2; exit 2; }
mkdir -p "$dir"
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
rate() { "$py" -c "import json,sys; print(round(json.loads(sys.stdin.readline())['env_steps_per_s']))"; }
ours() { # env actors envs steps
  local out=$tmp/run-$RANDOM
  ZCDQN_PYTHON=$py target/release/launch train --gym "$1" --actors "$2" --envs-per-actor "$3" \
    --collect-only --env-steps "$4" --quiet --out "$out" >/dev/null 2>&1
  "$py" -c "
import glob, json
rs = [json.loads(open(f).readline()) for f in glob.glob('$out/actor-*.json')]
print(round(sum(r['env_steps'] / r['wall_s'] for r in rs)))"
}
csv=$dir/collect.csv
echo "round,env,what,actors,envs_per_actor,env_steps_per_s" > "$csv.tmp"
for round in $(seq "$rounds"); do
  for e in CartPole-v1 LunarLander-v3; do
    n=$steps; [[ $e == LunarLander-v3 ]] && n=$((steps / 2))
    for m in 1 8; do
      echo "gym_bench.sh: round $round, $e, $m env(s) per actor" >&2
      echo "$round,$e,bare,1,$m,$("$py" scripts/gym_bench.py "$e" "$m" "$n" | rate)" >> "$csv.tmp"
      for a in 1 2; do
        echo "$round,$e,ours,$a,$m,$(ours "$e" "$a" "$m" "$n")" >> "$csv.tmp"
      done
    done
    echo "$round,$e,sb3,1,1,$("$bench" scripts/peers/sb3_dqn.py --env "$e" --collect "$n" | rate)" >> "$csv.tmp"
  done
done
mv "$csv.tmp" "$csv"
echo "gym_bench.sh: wrote $csv" >&2
