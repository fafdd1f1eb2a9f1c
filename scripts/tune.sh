#!/usr/bin/env bash
# Sweeps of training settings by time-to-solve: every candidate of a group trains
# until solved (`scripts/train.sh --until-solved --eval-every 1000`, at most 150000 env
# steps), seeds alternating between candidates so that load drifts hit all alike.
#
#   scripts/tune.sh GROUP [--seeds N] [--first S] [--out DIR] [-- flags for every run...]
#
# Groups (each candidate: a name and the flags it adds to the defaults):
#   diagnose  where the multi-process gap to inline training came from: the ε
#             schedule counted per actor, policy lag (credit window), DQN vs DDQN
#   screen    a first look (5 seeds) at n-step, PER, dueling, ε, lr, replay ratio,
#             target period and rl-zoo's CartPole settings
#   knobs     around 3-step returns: target period, learning rate, n, PER, dueling,
#             batch, replay ratio (--updates-per-step 0.5 and 2)
#   knobs2    around the best of knobs (5-step returns, lr 2e-3, target every 250):
#             lr, target period, n, batch, PER, dueling
#   ablation  the defaults: one-step uniform baseline, +n-step, +PER, +dueling,
#             n-step+dueling (the defaults), all
#   actors    1, 2, 4 and 8 actors with the defaults
#   evaluator the defaults with the evaluations on the learner's thread and in an
#             evaluator process (`--evaluator process`)
# A candidate named inline* runs `learner train --inline` instead of the launcher.
#
# Candidates add flags to the defaults (each run's config.json records them all); the
# groups measured before the defaults changed give the old ones explicitly.
# Writes DIR/<candidate>/seed-<n>/ (each a run directory), then `report tune --dir DIR`:
# DIR/tune.csv (one row per run), DIR/tune.md (per candidate: solved, median / IQM
# with 95% bootstrap CI / worst of env steps and seconds to solve, probability of
# improvement over the first candidate) and DIR/tune.png. Default: --seeds 10 from
# --first 1, DIR runs/tune-GROUP-<time>. Ctrl-C stops the run in progress.
set -euo pipefail
cd "$(dirname "$0")/.."
usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; }
die() { echo "tune.sh: $*" >&2; exit 2; }
[[ $# -ge 1 ]] || { usage >&2; exit 2; }
case "$1" in -h|--help) usage; exit 0 ;; esac
group=$1; shift
seeds=10; first=1; out=""; extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --seeds) seeds=${2:?--seeds needs a number}; shift 2 ;;
    --first) first=${2:?--first needs a seed}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) usage; exit 0 ;;
    *) die "unknown flag '$1' (see --help; flags for every run go after --)" ;;
  esac
done
[[ "$seeds" =~ ^[0-9]+$ ]] && (( seeds >= 1 )) || die "invalid value '$seeds' for --seeds: a whole number >= 1"
[[ "$first" =~ ^[0-9]+$ ]] || die "invalid value '$first' for --first: a whole number >= 0"

# name|flags. The first candidate of a group is its reference.
case "$group" in
  # Measured with the defaults before this sweep chose new ones (--lr 1e-3 --target-update-steps 500 --dueling=false --n-step 1),
  # which these candidates give explicitly.
  diagnose) candidates=(
    "per-actor-eps|--n-step 1 --lr 1e-3 --target-update-steps 500 --dueling=false --epsilon-linear 1.0,0.05,20000"
    "global-eps|--n-step 1 --lr 1e-3 --target-update-steps 500 --dueling=false"
    "global-eps-low-lag|--n-step 1 --lr 1e-3 --target-update-steps 500 --dueling=false --window 64 --send-batch 4"
    "global-eps-dqn|--n-step 1 --lr 1e-3 --target-update-steps 500 --dueling=false --algo dqn"
    "inline|--n-step 1 --lr 1e-3 --target-update-steps 500 --dueling=false"
    "inline-dqn|--n-step 1 --lr 1e-3 --target-update-steps 500 --dueling=false --algo dqn") ;;
  screen) candidates=(
    "defaults|--n-step 1 --lr 1e-3 --target-update-steps 500 --dueling=false"
    "n3|--n-step 3 --lr 1e-3 --target-update-steps 500 --dueling=false"
    "n3-per|--n-step 3 --lr 1e-3 --target-update-steps 500 --dueling=false --per"
    "n3-per-dueling|--n-step 3 --lr 1e-3 --target-update-steps 500 --per"
    "n3-eps5k|--n-step 3 --lr 1e-3 --target-update-steps 500 --dueling=false --epsilon-linear 1.0,0.05,5000"
    "n3-lr2e-3|--n-step 3 --lr 2e-3 --target-update-steps 500 --dueling=false"
    "n3-ratio0.5|--n-step 3 --lr 1e-3 --target-update-steps 500 --dueling=false --updates-per-step 0.5"
    "n3-target250|--n-step 3 --lr 1e-3 --target-update-steps 250 --dueling=false"
    "rlzoo|--n-step 1 --dueling=false --hidden 256,256 --lr 2.3e-3 --buffer 100000 --updates-per-step 0.5 --target-update-steps 128 --epsilon-linear 1.0,0.04,8000 --algo dqn") ;;
  knobs) candidates=(
    "n3|--n-step 3 --lr 1e-3 --target-update-steps 500 --dueling=false"
    "n3-t250|--n-step 3 --lr 1e-3 --target-update-steps 250 --dueling=false"
    "n3-lr2e-3-t250|--n-step 3 --lr 2e-3 --target-update-steps 250 --dueling=false"
    "n3-lr3e-3-t250|--n-step 3 --lr 3e-3 --target-update-steps 250 --dueling=false"
    "n5-lr2e-3-t250|--n-step 5 --lr 2e-3 --target-update-steps 250 --dueling=false"
    "n3-lr2e-3-t250-per|--n-step 3 --lr 2e-3 --target-update-steps 250 --dueling=false --per"
    "n3-lr2e-3-t250-dueling|--n-step 3 --lr 2e-3 --target-update-steps 250"
    "n3-lr2e-3-t250-batch128|--n-step 3 --lr 2e-3 --target-update-steps 250 --dueling=false --batch 128"
    "n3-lr2e-3-t250-ratio0.5|--n-step 3 --lr 2e-3 --target-update-steps 250 --dueling=false --updates-per-step 0.5"
    "n3-lr2e-3-t250-ratio2|--n-step 3 --lr 2e-3 --target-update-steps 250 --dueling=false --updates-per-step 2") ;;
  knobs2) candidates=(
    "n5-lr2e-3-t250|--n-step 5 --lr 2e-3 --target-update-steps 250 --dueling=false"
    "n5-lr3e-3-t250|--n-step 5 --lr 3e-3 --target-update-steps 250 --dueling=false"
    "n5-lr2e-3-t125|--n-step 5 --lr 2e-3 --target-update-steps 125 --dueling=false"
    "n7-lr2e-3-t250|--n-step 7 --lr 2e-3 --target-update-steps 250 --dueling=false"
    "n5-lr2e-3-t250-batch128|--n-step 5 --lr 2e-3 --target-update-steps 250 --dueling=false --batch 128"
    "n5-lr2e-3-t250-per|--n-step 5 --lr 2e-3 --target-update-steps 250 --dueling=false --per"
    "n5-lr2e-3-t250-dueling|--n-step 5 --lr 2e-3 --target-update-steps 250") ;;
  # The chosen defaults (5-step returns, dueling head, lr 2e-3, target every 250
  # updates) with each part taken away or PER added.
  ablation) candidates=(
    "baseline|--n-step 1 --dueling=false"
    "n-step|--n-step 5 --dueling=false"
    "per|--n-step 1 --dueling=false --per"
    "dueling|--n-step 1"
    "n-step+dueling|"
    "all|--per") ;;
  actors) candidates=("1-actor|--actors 1" "2-actors|--actors 2" "4-actors|--actors 4" "8-actors|--actors 8") ;;
  evaluator) candidates=("in-learner|--evaluator learner" "process|--evaluator process") ;;
  *) die "unknown group '$group': diagnose, screen, knobs, knobs2, ablation, actors or evaluator" ;;
esac

out=${out:-runs/tune-$group-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out" 2>/dev/null && [[ -w "$out" ]] || die "cannot write to --out directory '$out'"
[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor -p launcher -p report

printf '%s\n' "${candidates[@]%%|*}" > "$out/candidates.txt"
total=$(( seeds * ${#candidates[@]} )); k=0
for s in $(seq "$first" $(( first + seeds - 1 ))); do
  for c in "${candidates[@]}"; do
    name=${c%%|*}; read -r -a flags <<< "${c#*|}"
    dir="$out/$name/seed-$s"
    k=$(( k + 1 ))
    if [[ -f "$dir/summary.json" ]]; then continue; fi # a sweep interrupted goes on
    rm -rf "$dir"; mkdir -p "$(dirname "$dir")"
    common=(--until-solved --eval-every 1000 --env-steps 150000 --seed "$s" --quiet --out "$dir")
    if [[ "$name" == inline* ]]; then
      target/release/learner train --inline "${common[@]}" "${flags[@]}" "${extra[@]}" >/dev/null 2>"$dir.log" || true
    else
      ZCDQN_NO_BUILD=1 scripts/train.sh "${common[@]}" "${flags[@]}" "${extra[@]}" >/dev/null 2>"$dir.log" || true
    fi
    solved=$(sed -n 's/.*"solved_at_env_steps": *\([0-9]*\).*/\1/p' "$dir/summary.json" 2>/dev/null | head -1)
    printf '[%d/%d] %s seed %s: %s\n' "$k" "$total" "$name" "$s" "$([[ -n "$solved" ]] && echo "solved at $solved env steps" || echo "not solved")" >&2
  done
done
target/release/report tune --dir "$out"
