#!/usr/bin/env bash
# Collection with Python actors (docs/gym.md, docs/pixels.md), measured side by side:
#
#   scripts/gym_bench.sh [--envs "ENV_ID ..."] [--steps N] [--rounds R] [--dir DIR] [--no-sb3]
#
# For each env (default: CartPole-v1 LunarLander-v3), in R rounds (default 3) in turn:
# a bare Gymnasium loop (scripts/gym_bench.py, random actions drawn beforehand, no
# transport): a plain `env.step` loop on one env and on 8, and gymnasium.make_vec of 8;
# then the Python actors (scripts/gym_actor.py) with the learner in --collect-only,
# 1 and 2 actors, --envs-per-actor 1 and 8, N env steps (default 40000; half for
# LunarLander and ALE games), acting with the default ε schedule (mostly greedy after
# its 10 000 steps: a forward pass of the network every step) and, 1 actor, with
# random actions as the bare loop's (--epsilon 1: ours_random). Ours is reported two ways: steady state (each actor's env
# steps over its own wall time, from joining to exit, summed over the actors) and end to
# end (the run's env steps over the whole `launch train` command's wall time, start-up
# included, as a user sees it). Unless --no-sb3, also Stable-Baselines3 DQN's own
# collection (scripts/peers/sb3_dqn.py --collect) of CartPole-v1 and LunarLander-v3.
# Writes DIR/collect.csv (default docs/benchmarks/issue28).
# Time to solve against SB3: scripts/peers/time_to_solve.sh --gym ENV_ID.
#
# Needs the venv of scripts/python_env.sh (ZCDQN_PYTHON) and, for SB3, a python
# with stable-baselines3 and torch: ZCDQN_BENCH_PYTHON (default
# ~/.cache/zc-dqn/bench-venv/bin/python; python3 -m venv DIR && DIR/bin/pip install
# stable-baselines3==2.9.2 "gymnasium[box2d]==1.4.0").
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;; esac
dir=docs/benchmarks/issue28 steps=40000 rounds=3 envs="CartPole-v1 LunarLander-v3" sb3=1
while (( $# )); do
  case "$1" in
    --dir) dir=${2:?--dir needs a directory}; shift 2 ;;
    --steps) steps=${2:?--steps needs env steps}; shift 2 ;;
    --rounds) rounds=${2:?--rounds needs a count}; shift 2 ;;
    --envs) envs=${2:?--envs needs a list of env ids}; shift 2 ;;
    --no-sb3) sb3=0; shift ;;
    *) echo "gym_bench.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
py=${ZCDQN_PYTHON:-$(scripts/python_env.sh --path)}
bench=${ZCDQN_BENCH_PYTHON:-$HOME/.cache/zc-dqn/bench-venv/bin/python}
[[ -x "$py" ]] || { echo "gym_bench.sh: no venv python at $py (scripts/python_env.sh)" >&2; exit 2; }
if (( sb3 )) && [[ ! -x "$bench" ]]; then
  echo "gym_bench.sh: no SB3 python at $bench (see --help, or --no-sb3)" >&2; exit 2
fi
mkdir -p "$dir"
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
rate() { "$py" -c "import json,sys; print(round(json.loads(sys.stdin.readline())['env_steps_per_s']))"; }
ours() { # env actors envs steps [learner flags...]: "steady,end_to_end"
  local out=$tmp/run-$RANDOM t0 t1
  t0=$(date +%s.%N)
  ZCDQN_PYTHON=$py target/release/launch train --gym "$1" --actors "$2" --envs-per-actor "$3" \
    --collect-only --env-steps "$4" "${@:5}" --quiet --out "$out" >/dev/null 2>&1
  t1=$(date +%s.%N)
  "$py" -c "
import glob, json
rs = [json.loads(open(f).readline()) for f in glob.glob('$out/actor-*.json')]
steps = json.load(open('$out/summary.json'))['env_steps']
print(f\"{round(sum(r['env_steps'] / r['wall_s'] for r in rs))},{round(steps / ($t1 - $t0))}\")"
}
csv=$dir/collect.csv
echo "round,env,what,actors,envs_per_actor,env_steps_per_s" > "$csv.tmp"
for round in $(seq "$rounds"); do
  for e in $envs; do
    n=$steps; [[ $e == LunarLander-v3 || $e == ALE/* ]] && n=$((steps / 2))
    echo "gym_bench.sh: round $round, $e, bare loops" >&2
    echo "$round,$e,plain,1,1,$("$py" scripts/gym_bench.py "$e" 1 "$n" | rate)" >> "$csv.tmp"
    echo "$round,$e,plain,1,8,$("$py" scripts/gym_bench.py "$e" 8 "$n" | rate)" >> "$csv.tmp"
    echo "$round,$e,make_vec,1,8,$("$py" scripts/gym_bench.py "$e" 8 "$n" --mode vector | rate)" >> "$csv.tmp"
    for m in 1 8; do
      for a in 1 2; do
        echo "gym_bench.sh: round $round, $e, $a actor(s) of $m env(s)" >&2
        IFS=, read -r steady whole <<<"$(ours "$e" "$a" "$m" "$n")"
        echo "$round,$e,ours,$a,$m,$steady" >> "$csv.tmp"
        echo "$round,$e,ours_end_to_end,$a,$m,$whole" >> "$csv.tmp"
      done
      # Random actions as the bare loop's (ε = 1: the actor never runs its network).
      echo "gym_bench.sh: round $round, $e, 1 actor of $m env(s), random actions" >&2
      IFS=, read -r steady whole <<<"$(ours "$e" 1 "$m" "$n" --epsilon 1)"
      echo "$round,$e,ours_random,1,$m,$steady" >> "$csv.tmp"
      echo "$round,$e,ours_random_end_to_end,1,$m,$whole" >> "$csv.tmp"
    done
    if (( sb3 )) && [[ $e == CartPole-v1 || $e == LunarLander-v3 ]]; then
      echo "$round,$e,sb3,1,1,$("$bench" scripts/peers/sb3_dqn.py --env "$e" --collect "$n" | rate)" >> "$csv.tmp"
    fi
  done
done
mv "$csv.tmp" "$csv"
echo "gym_bench.sh: wrote $csv" >&2
