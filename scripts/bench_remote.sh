#!/usr/bin/env bash
# Remote actors vs local ones: transitions/s and weight-broadcast latency across the
# zenoh bridge, against plain iceoryx2 on one host, in one run (needs root).
#
#   scripts/bench_remote.sh [--actors "2 8"] [--seconds 15] [--modes "collect train"] [--out DIR]
#                           [--frames K] [--hidden W,W,...] [-- learner train flags...]
#
# For each actor count N and each mode it runs S seconds twice:
#   ipc     learner + N actors on this host, iceoryx2 only
#   bridge  learner + `bridge --listen` in one network namespace, `bridge --connect`
#           + N actors in another (scripts/two_hosts.sh: a veth link, own /dev/shm)
# Modes (as in scripts/scale_actors.sh): collect = learner --collect-only, transitions
# into the replay buffer, no training (the transport's rate); train = the full system
# with weight broadcasts (their latency: learner publish to actor loaded, the clock
# being CLOCK_MONOTONIC, which both namespaces share).
# Writes DIR/{ipc,bridge}/<mode>-<N>/ run directories with their scaling.csv,
# scaling.md, scaling.png and broadcast.csv (`learner scaling`), then DIR/remote.csv and
# DIR/remote.md comparing the two. Default DIR: runs/remote-bench-<time>. Flags after
# `--` go to `learner train` in every run (e.g. `-- --window 4096`).
set -euo pipefail
cd "$(dirname "$0")/.."

counts="2 8"
seconds=15
out=""
modes="collect train"
net=()
extra=()
die() { echo "bench_remote.sh: $*" >&2; exit 2; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --actors) counts=${2:?--actors needs a list like \"2 8\"}; shift 2 ;;
    --seconds) seconds=${2:?--seconds needs a number}; shift 2 ;;
    --out) out=${2:?--out needs a directory}; shift 2 ;;
    --modes) modes=${2:?--modes needs a list like \"collect train\"}; shift 2 ;;
    --frames|--hidden) net+=("$1" "${2:?$1 needs a value}"); shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) die "unknown flag '$1' (see --help)" ;;
  esac
done
[[ "$seconds" =~ ^[0-9]+$ ]] && (( seconds > 0 )) || die "invalid value '$seconds' for --seconds: whole seconds > 0"
for n in $counts; do
  [[ "$n" =~ ^[0-9]+$ ]] && (( n >= 1 && n <= 60 )) || die "invalid actor count '$n' in --actors: 1 to 60"
done
for m in $modes; do [[ "$m" == collect || "$m" == train ]] || die "invalid mode '$m' in --modes: collect or train"; done
[[ -n "${modes// /}" ]] || die "--modes is empty: give modes like \"collect train\""
out=${out:-runs/remote-bench-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
out=$(cd "$out" && pwd)

[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor -p launcher -p bridge --features bridge/remote
bin=$PWD/target/release
hosts=rb$$
hosts=${hosts:0:8}
scripts/two_hosts.sh up "$hosts" >/dev/null || die "cannot create the two hosts (network namespaces need root)"
pids=()
finish() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  scripts/two_hosts.sh down "$hosts"
  "$bin/actor" --cleanup >/dev/null 2>&1 || true
}
trap 'echo "bench_remote.sh: interrupted" >&2; finish; exit 130' INT TERM
endpoint=tcp/10.77.0.1:7447

for n in $counts; do
  for mode in $modes; do
    for via in ipc bridge; do
      dir=$out/$via/$mode-$n
      rm -rf "$dir"
      mkdir -p "$dir"
      run_id=rbench-$$-$via-$mode-$n
      flags=(train --quiet --run-id "$run_id" --actors "$n" --max-seconds "$seconds" --out "$dir" "${net[@]}" "${extra[@]}")
      [[ $mode == collect ]] && flags+=(--collect-only)
      echo "bench_remote.sh: $via, $mode, $n actor(s), ${seconds}s" >&2
      pids=()
      if [[ $via == ipc ]]; then
        # The learner and n actors through the launcher (no restarts: a point where a
        # process died is not a measurement).
        "$bin/launch" train --max-restarts 0 "${flags[@]:1}" >"$dir/learner.log" 2>&1 &
        pids+=("$!")
      else
        scripts/two_hosts.sh run "$hosts" learner "$bin/learner" "${flags[@]}" >"$dir/learner.log" 2>&1 &
        pids+=("$!")
        scripts/two_hosts.sh run "$hosts" learner "$bin/bridge" --listen "$endpoint" --run-id "$run_id" \
          --report "$dir/bridge.json" >>"$dir/bridge.log" 2>&1 &
        pids+=("$!")
        scripts/two_hosts.sh run "$hosts" actors scripts/remote_actors.sh --no-build --connect "$endpoint" --actors "$n" \
          --out "$dir/remote" >>"$dir/actors.log" 2>&1 &
        pids+=("$!")
      fi
      for p in "${pids[@]}"; do wait "$p" || echo "bench_remote.sh: a process of $via/$mode-$n exited with $?" >&2; done
      [[ $via == ipc ]] || cp "$dir"/remote/actor-*.json "$dir"/
    done
  done
done
pids=()
for via in ipc bridge; do "$bin/learner" scaling --dir "$out/$via" >/dev/null; done
finish
trap - INT TERM

# remote.csv / remote.md: the two side by side. Actor env steps/s are per actor
# process lifetime (no start-up bias); transitions/s is the learner's, over its whole run.
{
  echo "mode,actors,ipc_env_steps_per_s,bridge_env_steps_per_s,bridge_over_ipc,ipc_transitions_per_s,bridge_transitions_per_s,ipc_p50_us,bridge_p50_us,ipc_p99_us,bridge_p99_us"
  awk -F, '
    FNR == 1 { f++; next }
    f == 1 { k = $1 "," $2; ie[k] = $3; it[k] = $4; order[++m] = k }
    f == 2 { k = $1 "," $2; be[k] = $3; bt[k] = $4 }
    f == 3 { ip50[$1] = $5; ip99[$1] = $6 }
    f == 4 { bp50[$1] = $5; bp99[$1] = $6 }
    END {
      for (j = 1; j <= m; j++) {
        k = order[j]; split(k, a, ",")
        l50 = a[1] == "train" ? ip50[a[2]] "," bp50[a[2]] : ","
        l99 = a[1] == "train" ? ip99[a[2]] "," bp99[a[2]] : ","
        split(l50, p, ","); split(l99, q, ",")
        printf "%s,%s,%.0f,%.0f,%.2f,%.0f,%.0f,%s,%s,%s,%s\n", a[1], a[2], ie[k], be[k], be[k] / (ie[k] > 0 ? ie[k] : 1), it[k], bt[k], p[1], p[2], q[1], q[2]
      }
    }' "$out/ipc/scaling.csv" "$out/bridge/scaling.csv" "$out/ipc/broadcast.csv" "$out/bridge/broadcast.csv"
} >"$out/remote.csv"
{
  echo "Actors on another host (zenoh bridge over a veth link) vs on the learner's host (iceoryx2 only); ${seconds} s per run, this machine's $(nproc) CPUs shared by everything."
  echo
  echo "| mode | actors | env steps/s ipc | env steps/s bridge | bridge/ipc | transitions/s ipc | transitions/s bridge | weights p50 µs ipc | p50 bridge | p99 ipc | p99 bridge |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
  tail -n +2 "$out/remote.csv" | awk -F, '{ printf "| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n", $1, $2, $3, $4, $5, $6, $7, ($8 == "" ? "–" : $8), ($9 == "" ? "–" : $9), ($10 == "" ? "–" : $10), ($11 == "" ? "–" : $11) }'
} >"$out/remote.md"
cat "$out/remote.md"
echo "bench_remote.sh: wrote $out/remote.csv, remote.md and $out/{ipc,bridge}/" >&2
