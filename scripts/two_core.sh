#!/usr/bin/env bash
# The actor-count sweep confined to 2 CPUs: what a 2-core slice of this machine gets.
#
#   scripts/two_core.sh [scale_actors.sh flags...]
#
# Runs scripts/scale_actors.sh (same flags; default --out runs/two-core-<time>) under
#   - taskset on the first two CPUs this shell may use, and
#   - where the machine allows it (root, a writable cgroup cpu controller), a cgroup CPU
#     quota of 2 cores (cgroup v2 cpu.max, or v1 cpu.cfs_quota_us).
# It says which limits were used, and records them in DIR/limits.txt. On a 2-core machine
# this equals the plain sweep. The cgroup is removed at the end, also on Ctrl-C.
set -euo pipefail
cd "$(dirname "$0")/.."

args=("$@")
out=""
for ((i = 0; i < ${#args[@]}; i++)); do
  case "${args[$i]}" in
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    --out) out=${args[$((i + 1))]:-} ;;
  esac
done
if [[ -z "$out" ]]; then
  out=runs/two-core-$(date +%Y%m%d-%H%M%S)
  args+=(--out "$out")
fi

mapfile -t cpus < <(taskset -cp $$ | sed 's/.*: //' | tr ',' '\n' |
  awk -F- '{ if (NF == 2) for (i = $1; i <= $2; i++) print i; else print $1 }')
if (( ${#cpus[@]} < 2 )); then
  echo "two_core.sh: this shell may use only ${#cpus[@]} CPU(s) (${cpus[*]}); need 2" >&2
  exit 2
fi
pair="${cpus[0]},${cpus[1]}"

# A cgroup with a 2-core quota, if we may make one.
cg=""
cg_kind="none"
name="zcdqn-two-core-$$"
if [[ -w /sys/fs/cgroup/cgroup.subtree_control ]] && grep -qw cpu /sys/fs/cgroup/cgroup.controllers 2>/dev/null &&
  mkdir "/sys/fs/cgroup/$name" 2>/dev/null; then
  if echo "200000 100000" >"/sys/fs/cgroup/$name/cpu.max" 2>/dev/null; then
    cg="/sys/fs/cgroup/$name"; cg_kind="cgroup v2 cpu.max = 200000 100000"
  else
    rmdir "/sys/fs/cgroup/$name"
  fi
fi
if [[ -z "$cg" && -d /sys/fs/cgroup/cpu ]] && mkdir "/sys/fs/cgroup/cpu/$name" 2>/dev/null; then
  if echo 100000 >"/sys/fs/cgroup/cpu/$name/cpu.cfs_period_us" 2>/dev/null &&
    echo 200000 >"/sys/fs/cgroup/cpu/$name/cpu.cfs_quota_us" 2>/dev/null; then
    cg="/sys/fs/cgroup/cpu/$name"; cg_kind="cgroup v1 cpu.cfs_quota_us = 200000 per 100000 us"
  else
    rmdir "/sys/fs/cgroup/cpu/$name"
  fi
fi
remove_cgroup() {
  [[ -n "$cg" ]] || return 0
  # Anything still inside goes back to the parent, then the group can go.
  local parent; parent=$(dirname "$cg")
  if [[ -f "$cg/cgroup.procs" ]]; then
    while read -r p; do echo "$p" >"$parent/cgroup.procs" 2>/dev/null || true; done <"$cg/cgroup.procs"
  fi
  rmdir "$cg" 2>/dev/null || echo "two_core.sh: could not remove $cg" >&2
  cg=""
}
trap remove_cgroup EXIT

limits="taskset -c $pair; ${cg_kind}"
if [[ -z "$cg" ]]; then
  limits+=" (no writable cgroup cpu controller here: CPU pinning only)"
fi
echo "two_core.sh: limits: $limits" >&2
mkdir -p "$out"
echo "$limits" >"$out/limits.txt"

# Build outside the limits (compiling is not what is measured).
[[ -n "${ZCDQN_NO_BUILD:-}" ]] || cargo build --release -q -p learner -p actor

# The sweep runs in a child shell that first joins the cgroup, then narrows its CPUs.
status=0
bash -c '
  if [[ -n "$1" ]]; then echo $$ >"$1/cgroup.procs"; fi
  shift
  exec taskset -c "$@"
' two_core "$cg" "$pair" scripts/scale_actors.sh "${args[@]}" || status=$?
exit "$status"
