#!/usr/bin/env bash
# The original study's experiments, with seeds and statistics.
#
#   scripts/experiments.sh --out DIR [--seeds N] [--only NAME[,NAME]] [--episodes N] [--jobs J]
#                          [--env-steps E] [--actors A] [--long-episodes L]
#
# Every run uses the original study's settings (`--preset original`: 4 frames, 5×200,
# RMSprop 0.01, sum-of-squares, clamp 1, batch 256, γ 0.99, buffer 5000, ε 0.09, target
# every 10 episodes, DQN, truncation as terminal) except what its condition changes:
#   epsilon    eps-0.05 eps-0.09 eps-0.2 eps-0.3 decay (0.9 → 0.05, 1000 steps)
#   buffer     buf-300 buf-1300 buf-2300 buf-3300 buf-10000
#   frames     k-1 k-2 k-3 k-4 k-5 k-20
#   algo       dqn ddqn ddqn-original (next action from a copy refreshed every 20 episodes)
#   target     target no-target
#   replay     replay no-replay (each transition trained on once, one update per 256)
#              no-replay-matched (no replay, one update per env step on the newest 256)
#   faithful   faithful (truncation terminal) fixed (truncation bootstraps)
#   aa         a b: the reference setting twice, b with seeds 1001.. (the noise floor)
#   inline     dqn ddqn, in one process (`learner train --inline`), to compare with `algo`
#   long       dqn ddqn ddqn-original no-target decay, L episodes each (default 1000),
#              no env-step budget; only with --only long (its rows go to long.csv)
# Each run trains N episodes (default 200) and at least E env steps (default 5000), so
# both an episode budget and an env-step budget can be compared; all but `inline` run
# through the actor–learner system with A actor processes (default 2). With several
# actors an ε decay counts all actors' env steps together, and "target every 10
# episodes" counts all actors' finished episodes together (the learner's count).
#
# N seeds per condition (default 10). J runs go in parallel (default: one per core),
# the cores shared among their learners. A run whose summary.json exists is skipped, so
# an interrupted study resumes. Writes DIR/<experiment>/<condition>/seed-<n>/ (run
# directories), then DIR/study.csv (DIR/long.csv for long), DIR/curves.csv, DIR/study.md
# and DIR/<experiment>.png (learner study).
set -euo pipefail
cd "$(dirname "$0")/.."

out=""
seeds=10
only=""
episodes=200
env_steps=5000
# One run per core, each learner on one thread: on 2 cores 2 runs at a time (1 thread
# each) did 4 runs in 40 s, one at a time (2 threads) in 67 s.
jobs=$(nproc)
actors=2
long_episodes=1000
die() { echo "experiments.sh: $*" >&2; exit 2; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    --seeds) seeds=${2:?--seeds needs a number}; shift 2 ;;
    --only) only=${2:?--only needs experiment names}; shift 2 ;;
    --episodes) episodes=${2:?--episodes needs a number}; shift 2 ;;
    --env-steps) env_steps=${2:?--env-steps needs a number}; shift 2 ;;
    --jobs) jobs=${2:?--jobs needs a number}; shift 2 ;;
    --actors) actors=${2:?--actors needs a number}; shift 2 ;;
    --long-episodes) long_episodes=${2:?--long-episodes needs a number}; shift 2 ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) die "unknown flag '$1' (see --help)" ;;
  esac
done
[[ -n "$out" ]] || die "--out DIR is required"
for v in seeds episodes jobs actors long_episodes; do
  [[ "${!v}" =~ ^[0-9]+$ ]] && (( ${!v} >= 1 )) || die "invalid value '${!v}' for --$v: a whole number >= 1"
done
[[ "$env_steps" =~ ^[0-9]+$ ]] || die "invalid value '$env_steps' for --env-steps: a whole number >= 0"

# condition:flags, flags joined by '+'; an empty flag list is the original study's
# setting, which seven experiments share: it is run once per seed (as epsilon/eps-0.09)
# and linked. A leading `--seed-offset=N` (for the script, not the learner) runs seed s
# as seed N + s; runs are shared by mode, flags and that seed.
declare -A conditions=(
  [epsilon]="eps-0.05:--epsilon=0.05 eps-0.09: eps-0.2:--epsilon=0.2 eps-0.3:--epsilon=0.3 decay:--epsilon-decay=0.9,0.05,1000"
  [buffer]="buf-300:--buffer=300 buf-1300:--buffer=1300 buf-2300:--buffer=2300 buf-3300:--buffer=3300 buf-10000:--buffer=10000"
  [frames]="k-1:--frames=1 k-2:--frames=2 k-3:--frames=3 k-4: k-5:--frames=5 k-20:--frames=20"
  [algo]="dqn: ddqn:--algo=ddqn ddqn-original:--algo=ddqn-original"
  [target]="target: no-target:--no-target"
  [replay]="replay: no-replay:--no-replay no-replay-matched:--no-replay+--no-replay-matched"
  [faithful]="faithful: fixed:--truncation-as-terminal=false"
  [aa]="a: b:--seed-offset=1000"
  [inline]="dqn: ddqn:--algo=ddqn"
  [long]="dqn: ddqn:--algo=ddqn ddqn-original:--algo=ddqn-original no-target:--no-target decay:--epsilon-decay=0.9,0.05,1000"
)
order="epsilon buffer frames algo target replay faithful aa inline"
selected=$order
if [[ -n "$only" ]]; then
  selected=${only//,/ }
  for e in $selected; do
    [[ -n "${conditions[$e]:-}" ]] || die "unknown experiment '$e' in --only: one of ${order// /, }, long"
  done
fi
mkdir -p "$out" 2>/dev/null && [[ -w "$out" ]] || die "cannot write to --out directory '$out'"

[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor
threads=$(( $(nproc) / jobs ))
(( threads >= 1 )) || threads=1

# One line per run to do: experiment condition seed flags...; and the links of
# conditions that are the same run as one already planned.
plan="$out/.plan"
links="$out/.links"
: >"$plan"
: >"$links"
declare -A first=()
total=0
for e in $selected; do
  # The mode sets how a run is made beyond its flags (process layout, budgets).
  mode=multi
  [[ $e == inline || $e == long ]] && mode=$e
  for c in ${conditions[$e]}; do
    name=${c%%:*}
    flags=${c#*:}
    flags=${flags//+/ }
    offset=0
    if [[ $flags == --seed-offset=* ]]; then
      offset=${flags%% *}
      offset=${offset#--seed-offset=}
      flags=${flags#--seed-offset=$offset}
      flags=${flags# }
    fi
    for ((s = 1; s <= seeds; s++)); do
      total=$((total + 1))
      seed=$((offset + s))
      key="$mode|$flags|$seed"
      if [[ -n "${first[$key]:-}" ]]; then
        echo "${first[$key]} $e/$name/seed-$s" >>"$links"
        continue
      fi
      first[$key]="$e/$name/seed-$s"
      [[ -f "$out/$e/$name/seed-$s/summary.json" ]] && continue
      echo "$mode $e $name $s $seed $flags" >>"$plan"
    done
  done
done
todo=$(wc -l <"$plan")
echo "experiments.sh: $total runs ($(wc -l <"$links") shared with another experiment), $todo to run, $jobs at a time" >&2

run_one() { # mode experiment condition seed-index run-seed [flags]
  local mode=$1 e=$2 c=$3 s=$4 seed=$5; shift 5
  local dir="$out/$e/$c/seed-$s"
  local n=$episodes min_steps=$env_steps eval_every=2500
  # Long runs: their own episode count, no env-step budget, fewer evaluations.
  [[ $mode == long ]] && n=$long_episodes min_steps=0 eval_every=10000
  rm -rf "$dir.partial"
  mkdir -p "$(dirname "$dir")"
  local common=(--preset original --learner-threads "$threads" --seed "$seed" --episodes "$n"
    --min-env-steps "$min_steps" --eval-every "$eval_every" --quiet --out "$dir.partial" "$@")
  local status=0
  if [[ $mode == inline ]]; then
    target/release/learner train --inline "${common[@]}" >"$dir.log" 2>&1 || status=$?
  else
    scripts/train.sh --actors "$actors" "${common[@]}" >"$dir.log" 2>&1 || status=$?
  fi
  if (( status == 0 )) && [[ -f "$dir.partial/summary.json" ]]; then
    rm -rf "$dir"
    mv "$dir.partial" "$dir"
    mv "$dir.log" "$dir/train.log"
    echo "experiments.sh: done $e/$c/seed-$s" >&2
  else
    echo "experiments.sh: FAILED $e/$c/seed-$s (exit $status), see $dir.log" >&2
    return 1
  fi
}
export -f run_one
export out episodes env_steps long_episodes threads actors

killtree() { # pid: TERM to it and all its descendants, children first
  local c
  for c in $(pgrep -P "$1"); do killtree "$c"; done
  kill -TERM "$1" 2>/dev/null || true
}
on_signal() {
  echo "experiments.sh: interrupted; rerun the same command to resume" >&2
  for p in $(jobs -rp); do killtree "$p"; done
  wait
  exit 130
}
trap on_signal INT TERM
failed=0
n=0
while read -r line; do
  # shellcheck disable=SC2086
  run_one $line &
  n=$((n + 1))
  while (( $(jobs -rp | wc -l) >= jobs )); do
    wait -n || failed=$((failed + 1))
  done
  echo "experiments.sh: started $n / $todo" >&2
done <"$plan"
while (( $(jobs -rp | wc -l) > 0 )); do
  wait -n || failed=$((failed + 1))
done
rm -f "$plan"
# Shared runs: a relative link to the one run.
while read -r src dst; do
  if [[ -f "$out/$src/summary.json" && ! -e "$out/$dst" ]]; then
    mkdir -p "$(dirname "$out/$dst")"
    ln -s "../../$src" "$out/$dst"
  fi
done <"$links"
rm -f "$links"
target/release/learner study --dir "$out"
if (( failed > 0 )); then
  echo "experiments.sh: $failed run(s) failed; rerun to retry them" >&2
  exit 1
fi
