#!/usr/bin/env bash
# Train with the multi-process system: one learner and N actor processes talking
# over iceoryx2 shared memory.
#
#   scripts/train.sh [--actors N] [--max-restarts N] [learner train flags...]
#   scripts/train.sh --resume DIR [--actors N] [--max-seconds S] [...]
#   scripts/train.sh --remote-actors R --listen tcp/0.0.0.0:PORT [--actors L] [...]
#   (any of them with --no-build, or ZCDQN_NO_BUILD=1 set: use the binaries in
#   target/release as they are; every script's build step honours ZCDQN_NO_BUILD)
#
# Builds release binaries if needed, starts `learner train` (all flags but --actors,
# --max-restarts and --wait-for-learner are passed to it) and N `actor --run-id ID
# --index i` processes, shows the learner's live progress, and stops every child on
# Ctrl-C or when training ends. With no stopping flag it trains until solved (first
# greedy evaluation with mean >= 475 over 20 episodes, at most 150000 env steps).
# Output: --out DIR (default runs/<run id>), plus DIR/actor-<i>.json (one JSON line
# per actor process of index i).
#
# Supervision: an actor that dies (killed, crashed) while the learner runs is
# started again with the same index after a backoff of 0.5, 1, 2, 4, 8 s; it rejoins
# with the learner's current weights and goes on with its index's ε schedule. After
# --max-restarts N restarts of one index in a row (default 5; a process that ran for
# 60 s resets its count and backoff) the run is stopped instead.
# --resume DIR continues the run in DIR from its last checkpoint (learner train
# --resume) and starts actors for it; --max-seconds then counts from the resume.
# --wait-for-learner S is passed to the actors, and then a learner that dies (killed,
# crashed) is resumed from its last checkpoint the same way (same backoff and limit)
# while the actors wait for it. Exits non-zero if the learner failed or an actor
# could not be kept running.
# Remote actors: --remote-actors R --listen ENDPOINT runs L local actors (--actors,
# default 0 then) and expects R more on other hosts: the learner serves L + R, and
# `bridge --listen ENDPOINT` (built with the `remote` feature) hands actor hosts the
# indices from L up. On each actor host run
#   scripts/remote_actors.sh --connect tcp/THIS_HOST:PORT --actors N
# (the counts of all hosts adding up to R). The bridge's report is DIR/bridge.json.
set -euo pipefail
cd "$(dirname "$0")/.."

actors=""
run_id=""
out=""
resume=""
max_restarts=5
stop_given=0
remote=""
listen=""
build=1; [[ -z "${ZCDQN_NO_BUILD:-}" ]] || build=0  # ZCDQN_NO_BUILD=1: as --no-build
args=()
actor_args=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --actors) actors=${2:?--actors needs a number}; shift 2 ;;
    --actors=*) actors=${1#*=}; shift ;;
    --max-restarts) max_restarts=${2:?--max-restarts needs a number}; shift 2 ;;
    --max-restarts=*) max_restarts=${1#*=}; shift ;;
    --wait-for-learner) actor_args+=(--wait-for-learner "${2:?--wait-for-learner needs seconds}"); shift 2 ;;
    --wait-for-learner=*) actor_args+=(--wait-for-learner "${1#*=}"); shift ;;
    --no-build) build=0; shift ;;
    --remote-actors) remote=${2:?--remote-actors needs a number}; shift 2 ;;
    --remote-actors=*) remote=${1#*=}; shift ;;
    --listen) listen=${2:?--listen needs tcp/ADDRESS:PORT}; shift 2 ;;
    --listen=*) listen=${1#*=}; shift ;;
    --resume) resume=${2:?--resume needs a run directory}; shift 2 ;;
    --resume=*) resume=${1#*=}; shift ;;
    --run-id) run_id=${2:?--run-id needs a value}; shift 2 ;;
    --run-id=*) run_id=${1#*=}; shift ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    --out=*) out=${1#*=}; shift ;;
    --episodes|--env-steps|--max-seconds)
      stop_given=1; args+=("$1" "${2:?$1 needs a value}"); shift 2 ;;
    --until-solved|--episodes=*|--env-steps=*|--max-seconds=*)
      stop_given=1; args+=("$1"); shift ;;
    -h|--help)
      awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) args+=("$1"); shift ;;
  esac
done
usage_error() { echo "train.sh: $*" >&2; exit 2; }
if [[ -n "$remote" ]]; then
  [[ "$remote" =~ ^[0-9]+$ ]] && (( remote >= 1 )) ||
    usage_error "invalid value '$remote' for --remote-actors: a whole number >= 1"
  [[ -n "$listen" ]] || usage_error "--remote-actors needs --listen tcp/ADDRESS:PORT (where actor hosts connect)"
  [[ -z "$resume" ]] || usage_error "--remote-actors cannot be combined with --resume yet"
  actors=${actors:-0}
  [[ "$actors" =~ ^[0-9]+$ ]] || usage_error "invalid value '$actors' for --actors: a whole number >= 0"
elif [[ -n "$listen" ]]; then
  usage_error "--listen needs --remote-actors R (how many actors run on other hosts)"
elif [[ -n "$actors" ]] && { ! [[ "$actors" =~ ^[0-9]+$ ]] || (( actors < 1 )); }; then
  usage_error "invalid value '$actors' for --actors: a whole number >= 1"
fi
if ! [[ "$max_restarts" =~ ^[0-9]+$ ]]; then
  usage_error "invalid value '$max_restarts' for --max-restarts: a whole number >= 0"
fi

learner_args=()
if [[ -n "$resume" ]]; then
  [[ -z "$run_id" && -z "$out" ]] || usage_error "--run-id and --out cannot be given with --resume (the run directory fixes them)"
  [[ -f "$resume/checkpoint.bin" ]] ||
    usage_error "invalid value '$resume' for --resume: no checkpoint.bin in it (expected the directory of a run that wrote one)"
  run_id=$(sed -n 's/^ *"run_id": *"\([^"]*\)".*/\1/p' "$resume/config.json" 2>/dev/null | head -n 1)
  [[ -n "$run_id" ]] || usage_error "invalid value '$resume' for --resume: its config.json names no run id"
  if [[ -z "$actors" ]]; then
    actors=$(sed -n 's/^ *"actors": *\([0-9][0-9]*\).*/\1/p' "$resume/config.json" | head -n 1)
  else
    learner_args+=(--actors "$actors")
  fi
  out=$resume
  learner_args+=(--resume "$resume")
else
  (( stop_given )) || args+=(--until-solved --env-steps 150000)
  run_id=${run_id:-run-$(date +%Y%m%d-%H%M%S)-$$}
  out=${out:-runs/$run_id}
  learner_args+=(--run-id "$run_id" --out "$out")
fi
actors=${actors:-2}
[[ -n "$resume" ]] || learner_args+=(--actors "$(( actors + ${remote:-0} ))")

bin=target/release
if (( build )) && [[ -n "$remote" ]]; then
  cargo build --release -q -p learner -p actor -p bridge --features bridge/remote
elif (( build )); then
  cargo build --release -q -p learner -p actor
fi
for b in learner actor ${remote:+bridge}; do
  [[ -x "$bin/$b" ]] || { echo "train.sh: $bin/$b is missing (build without --no-build)" >&2; exit 1; }
done

learner_pid=""
declare -a apid=() restarts=() due=() started=()
stable_ms=60000
now_ms() { local t=${EPOCHREALTIME/./}; echo $(( t / 1000 )); }
bridge_pid=""
alive_pids() {
  local p
  for p in "$learner_pid" "$bridge_pid" "${apid[@]}"; do [[ -n "$p" ]] && kill -0 "$p" 2>/dev/null && echo "$p"; done
  return 0
}
stop_all() {
  local p
  for p in $(alive_pids); do kill -TERM "$p" 2>/dev/null || true; done
}
# Files of processes that died without cleaning up (SIGKILL, OOM) go with the run.
cleanup_shm() { "$bin/actor" --cleanup >/dev/null 2>&1 || true; }
on_signal() {
  echo "train.sh: stopping $(alive_pids | wc -l) process(es)" >&2
  stop_all
  wait || true
  cleanup_shm
  exit 130
}
trap on_signal INT TERM

mkdir -p "$out"
start_actor() {
  local i=$1
  "$bin/actor" --run-id "$run_id" --index "$i" "${actor_args[@]}" >>"$out/actor-$i.json" &
  apid[i]=$!
  started[i]=$(now_ms)
}

"$bin/learner" train "${learner_args[@]}" "${args[@]}" &
learner_pid=$!
if [[ -n "$remote" ]]; then
  "$bin/bridge" --listen "$listen" --run-id "$run_id" --first-index "$actors" --report "$out/bridge.json" &
  bridge_pid=$!
  echo "train.sh: waiting for $remote remote actor(s); on each actor host run:" \
    "scripts/remote_actors.sh --connect tcp/THIS_HOST:${listen##*:} --actors N" >&2
fi
for ((i = 0; i < actors; i++)); do
  [[ -n "$resume" ]] || : >"$out/actor-$i.json"
  restarts[i]=0
  due[i]=0
  start_actor "$i"
done
quiet=()
for a in "${args[@]}"; do [[ "$a" != --quiet ]] || quiet=(--quiet); done

backoff_ms() { local ms=$(( 500 << $1 )); (( ms <= 8000 )) || ms=8000; echo "$ms"; }
in_s() { echo "$(( $1 / 1000 )).$(( $1 % 1000 / 100 ))s"; }

# Supervise until the learner ends.
status=0
learner_status=0
total_restarts=0
learner_restarts=0
learner_in_row=0
learner_started=$(now_ms)
learner_due=0
fatal=""
while [[ -z "$fatal" ]]; do
  if [[ -n "$learner_pid" ]] && ! kill -0 "$learner_pid" 2>/dev/null; then
    s=0
    wait "$learner_pid" || s=$?
    learner_pid=""
    (( $(now_ms) - learner_started < stable_ms )) || learner_in_row=0
    # Killed (SIGKILL, OOM) or crashed, with actors waiting for it: resume it.
    if (( s > 128 && ${#actor_args[@]} > 0 && learner_in_row < max_restarts )) && [[ -f "$out/checkpoint.bin" ]]; then
      ms=$(backoff_ms "$learner_in_row")
      echo "train.sh: the learner died (exit $s); resuming it from $out/checkpoint.bin in $(in_s "$ms")" \
        "(restart $(( learner_in_row + 1 )) in a row of at most $max_restarts); the actors wait for it" >&2
      learner_due=$(( $(now_ms) + ms ))
    else
      learner_status=$s
      break
    fi
  elif [[ -z "$learner_pid" ]] && (( $(now_ms) >= learner_due )); then
    learner_restarts=$(( learner_restarts + 1 ))
    learner_in_row=$(( learner_in_row + 1 ))
    "$bin/learner" train --resume "$out" "${quiet[@]}" &
    learner_pid=$!
    learner_started=$(now_ms)
  fi
  if [[ -n "$bridge_pid" ]] && ! kill -0 "$bridge_pid" 2>/dev/null; then
    s=0
    wait "$bridge_pid" || s=$?
    bridge_pid=""
    if (( s != 0 )); then
      fatal="the bridge for remote actors failed (exit $s); see its message above"
      status=$s
    fi
  fi
  for ((i = 0; i < actors; i++)); do
    p=${apid[i]}
    if [[ -n "$p" ]] && ! kill -0 "$p" 2>/dev/null; then
      s=0
      wait "$p" || s=$?
      apid[i]=""
      (( $(now_ms) - started[i] < stable_ms )) || restarts[i]=0
      if (( s == 0 )); then
        continue
      elif (( s == 2 || s == 3 )); then
        fatal="actor $i refused to run (exit $s); see its message above"
        status=$s
      elif (( restarts[i] >= max_restarts )); then
        fatal="actor $i died again (exit $s) after ${restarts[i]} restart(s) in a row, the --max-restarts limit"
        status=1
      else
        ms=$(backoff_ms "${restarts[i]}")
        echo "train.sh: actor $i exited with status $s; restarting it in $(in_s "$ms")" \
          "(restart $(( restarts[i] + 1 )) in a row of at most $max_restarts)" >&2
        due[i]=$(( $(now_ms) + ms ))
      fi
    elif [[ -z "$p" ]] && (( due[i] > 0 && $(now_ms) >= due[i] )); then
      due[i]=0
      restarts[i]=$(( restarts[i] + 1 ))
      total_restarts=$(( total_restarts + 1 ))
      start_actor "$i"
    fi
  done
  sleep 0.2
done
if [[ -n "$fatal" ]]; then
  echo "train.sh: $fatal; stopping the run" >&2
  if [[ -n "$learner_pid" ]]; then
    kill -TERM "$learner_pid" 2>/dev/null || true
    wait "$learner_pid" || learner_status=$?
  fi
fi
s=$learner_status
if (( s != 0 )); then
  echo "train.sh: learner failed (exit $s)" >&2
  (( status == 0 )) && status=$s
fi
# The learner told its actors to stop and waited for their final batches; give
# stragglers (one still connecting, say) a moment, then stop them.
for _ in $(seq 50); do
  [[ -n "$(alive_pids)" ]] || break
  sleep 0.1
done
stop_all
for ((i = 0; i < actors; i++)); do
  [[ -n "${apid[i]}" ]] && { wait "${apid[i]}" || true; }
done
[[ -z "$bridge_pid" ]] || wait "$bridge_pid" || true
(( total_restarts == 0 )) || echo "train.sh: restarted actors $total_restarts time(s)" >&2
(( learner_restarts == 0 )) || echo "train.sh: resumed the learner $learner_restarts time(s)" >&2
cleanup_shm
exit "$status"
