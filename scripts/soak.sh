#!/usr/bin/env bash
# Soak test: training under faults, with the books checked at the end.
#
#   scripts/soak.sh [--minutes M] [--out DIR] [--actors N] [--actor-kill-every S]
#                   [--learner-kill-every S] [--seed N] [-- learner train flags...]
#
# Runs scripts/train.sh --actors N (default 4) --wait-for-learner 60, with no step
# limit, for M minutes (default 30). Every --actor-kill-every seconds (default 20) it
# SIGKILLs a random actor, which train.sh restarts; every --learner-kill-every
# seconds (default 300) it SIGKILLs the learner, which train.sh resumes from its last
# checkpoint while the actors wait. At the end it stops the run with SIGTERM (the
# learner drains the actors and writes its summary) and writes DIR/soak.json and
# DIR/soak.md: kills, actor restarts, learner resumes, transitions sent / received /
# dropped (and how many of the drops were of actor processes that died), episodes
# rolled back by learner kills, the learner's RSS at start and end (DIR/rss.csv has
# it every 5 s, drawn in DIR/rss.png), and whether the run solved CartPole. Exits
# non-zero if the run failed or any transition was dropped other than by a process's
# death.
set -euo pipefail
cd "$(dirname "$0")/.."

minutes=30
out=""
actors=4
actor_every=20
learner_every=300
seed=1
extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --minutes) minutes=${2:?--minutes needs a number}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    --actors) actors=${2:?--actors needs a number}; shift 2 ;;
    --actor-kill-every) actor_every=${2:?--actor-kill-every needs seconds}; shift 2 ;;
    --learner-kill-every) learner_every=${2:?--learner-kill-every needs seconds}; shift 2 ;;
    --seed) seed=${2:?--seed needs a number}; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "soak.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
for v in "minutes:$minutes" "actors:$actors" "actor-kill-every:$actor_every" "learner-kill-every:$learner_every"; do
  if ! [[ "${v#*:}" =~ ^[0-9]+(\.[0-9]+)?$ ]] || [[ "${v#*:}" =~ ^0+(\.0+)?$ ]]; then
    echo "soak.sh: invalid value '${v#*:}' for --${v%%:*}: a number > 0" >&2
    exit 2
  fi
done
out=${out:-runs/soak-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
log="$out/train.log"

[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor -p launcher -p report
now_ms() { local t=${EPOCHREALTIME/./}; echo $(( t / 1000 )); }
to_ms() { awk -v s="$1" 'BEGIN { printf "%d", s * 1000 }'; }
duration_ms=$(( $(to_ms "$minutes") * 60 ))
actor_ms=$(to_ms "$actor_every")
learner_ms=$(to_ms "$learner_every")

scripts/train.sh --actors "$actors" --out "$out" --wait-for-learner 60 --max-restarts 100 \
  --env-steps 1000000000000 --seed "$seed" --quiet "${extra[@]}" >"$log" 2>&1 &
train_pid=$!
stop() { kill -TERM "$train_pid" 2>/dev/null || true; }
trap 'stop; wait "$train_pid" || true; exit 130' INT TERM

child() { pgrep -P "$train_pid" -x "$1" || true; }
rss_kb() { awk '/^VmRSS:/ { print $2 }' "/proc/$1/status" 2>/dev/null || true; }
echo "t_s,learner_pid,rss_kb" >"$out/rss.csv"

t0=$(now_ms)
next_actor=$(( t0 + actor_ms ))
next_learner=$(( t0 + learner_ms ))
next_rss=$(( t0 + 5000 ))
next_report=$(( t0 + 60000 ))
actor_kills=0
learner_kills=0
echo "soak.sh: $minutes min, $actors actors, killing an actor every ${actor_every}s and the learner every ${learner_every}s; log in $log" >&2
while kill -0 "$train_pid" 2>/dev/null; do
  now=$(now_ms)
  (( now - t0 < duration_ms )) || break
  if (( now >= next_rss )); then
    lp=$(child learner)
    [[ -z "$lp" ]] || echo "$(( (now - t0) / 1000 )),$lp,$(rss_kb "$lp")" >>"$out/rss.csv"
    next_rss=$(( now + 5000 ))
  fi
  if (( now >= next_actor )); then
    mapfile -t pids < <(child actor)
    if (( ${#pids[@]} > 0 )); then
      victim=${pids[RANDOM % ${#pids[@]}]}
      kill -KILL "$victim" 2>/dev/null && actor_kills=$(( actor_kills + 1 ))
    fi
    next_actor=$(( now + actor_ms ))
  fi
  # No learner kill in the last 15 s: the resumed learner must be up to write the summary.
  if (( now >= next_learner && now + 15000 < t0 + duration_ms )); then
    lp=$(child learner)
    [[ -z "$lp" ]] || { kill -KILL "$lp" 2>/dev/null && learner_kills=$(( learner_kills + 1 )); }
    next_learner=$(( now + learner_ms ))
  fi
  if (( now >= next_report )); then
    echo "soak.sh: $(( (now - t0) / 1000 )) of $(( duration_ms / 1000 )) s, $actor_kills actor kill(s), $learner_kills learner kill(s)" >&2
    next_report=$(( now + 60000 ))
  fi
  sleep 0.5
done
# Last RSS sample of the learner, then a clean stop.
lp=$(child learner)
[[ -z "$lp" ]] || echo "$(( ($(now_ms) - t0) / 1000 )),$lp,$(rss_kb "$lp")" >>"$out/rss.csv"
stop
train_status=0
wait "$train_pid" || train_status=$?

# The books: soak.json and soak.md, from the run's files (no JSON parsing here).
[[ -f "$out/summary.json" ]] || { echo "soak.sh: no summary.json (train.sh exit $train_status); see $log" >&2; exit 1; }
restarts=$(grep -c "train.sh: actor .* restarting it" "$log" || true)
# Restarts after an exit other than SIGKILL's 137 are not the soak's kills: an actor
# that ended on its own. They are listed, and counted apart.
grep "train.sh: actor .* restarting it" "$log" | grep -v "exited with status 137;" >"$out/other_exits.txt" || true
other=$(grep -c . "$out/other_exits.txt" || true)
books=0
target/release/report soak --run "$out" --minutes "$minutes" --actors "$actors" \
  --actor-kill-every "$actor_every" --learner-kill-every "$learner_every" --actor-kills "$actor_kills" \
  --learner-kills "$learner_kills" --actor-restarts "$restarts" --actor-other-exits "$other" --train-exit "$train_status" || books=$?
target/release/learner plot --run "$out" >/dev/null || echo "soak.sh: could not draw the figures" >&2
(( train_status == 0 || train_status == 130 )) || { echo "soak.sh: train.sh failed (exit $train_status); see $log" >&2; exit 1; }
(( books == 0 )) || { echo "soak.sh: the books do not add up (see above)" >&2; exit 1; }
