#!/usr/bin/env bash
# Two "hosts" on one Linux machine, for trying and testing remote actors: two
# network namespaces joined by a veth pair, and nothing else.
#
#   scripts/two_hosts.sh up NAME          create them (needs root)
#   scripts/two_hosts.sh run NAME learner|actors CMD [ARGS...]
#                                         run CMD on that host
#   scripts/two_hosts.sh cut NAME SECONDS take the link down for SECONDS, then up again
#   scripts/two_hosts.sh down NAME        remove them
#
# The learner's host is namespace NAME-l with address 10.77.0.1/30, the actors' host
# NAME-a with 10.77.0.2/30; each has only its loopback and its end of the link, so
# all traffic between them crosses that link. CMD on the actors' host also gets its
# own /dev/shm and /tmp/iceoryx2 (a private mount namespace), so its iceoryx2 world
# is as separate from the learner's as on another machine; everything CMD starts
# shares them, so start the whole host with one command (scripts/remote_actors.sh).
# Exits 2 on bad arguments, 4 if namespaces cannot be created here (not root, no
# netns support); `up` undoes what it did on failure.
set -euo pipefail

LEARNER_ADDR=10.77.0.1
ACTORS_ADDR=10.77.0.2

usage() { echo "two_hosts.sh: $*" >&2; echo "usage: two_hosts.sh up|down|run|cut NAME ... (see --help)" >&2; exit 2; }
case "${1:-}" in -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;; esac
[[ $# -ge 2 ]] || usage "expected a command and a name"
cmd=$1 name=$2
shift 2
[[ "$name" =~ ^[a-zA-Z0-9_-]{1,10}$ ]] || usage "invalid name '$name': 1 to 10 letters, digits, '-' or '_' (interface names are short)"
ns_l=$name-l ns_a=$name-a
# veth names are limited to 15 characters.
if_l=v$name-l if_a=v$name-a

case "$cmd" in
  up)
    [[ $# -eq 0 ]] || usage "up takes no further arguments"
    if ! ip netns add "$ns_l" 2>/dev/null; then
      echo "two_hosts.sh: cannot create network namespaces here (needs root and netns support)" >&2
      exit 4
    fi
    trap 'ip netns del "$ns_l" 2>/dev/null; ip netns del "$ns_a" 2>/dev/null; exit 4' ERR
    ip netns add "$ns_a"
    ip link add "$if_l" netns "$ns_l" type veth peer name "$if_a" netns "$ns_a"
    ip -n "$ns_l" addr add "$LEARNER_ADDR/30" dev "$if_l"
    ip -n "$ns_a" addr add "$ACTORS_ADDR/30" dev "$if_a"
    for ns in "$ns_l" "$ns_a"; do ip -n "$ns" link set lo up; done
    ip -n "$ns_l" link set "$if_l" up
    ip -n "$ns_a" link set "$if_a" up
    trap - ERR
    echo "learner host $ns_l at $LEARNER_ADDR, actors host $ns_a at $ACTORS_ADDR"
    ;;
  down)
    # Deleting a namespace removes its end of the veth pair, and with it the other end.
    ip netns del "$ns_a" 2>/dev/null || true
    ip netns del "$ns_l" 2>/dev/null || true
    ;;
  run)
    [[ $# -ge 2 ]] || usage "run needs a host (learner or actors) and a command"
    host=$1
    shift
    case "$host" in
      learner) exec ip netns exec "$ns_l" "$@" ;;
      actors)
        # shellcheck disable=SC2016
        exec ip netns exec "$ns_a" unshare --mount --propagation private sh -c '
          mount -t tmpfs -o size=2g,mode=1777 tmpfs /dev/shm &&
          mkdir -p /tmp/iceoryx2 && mount -t tmpfs -o mode=1777 tmpfs /tmp/iceoryx2 &&
          exec "$@"' sh "$@"
        ;;
      *) usage "invalid host '$host': expected learner or actors" ;;
    esac
    ;;
  cut)
    [[ $# -eq 1 && "$1" =~ ^[0-9]+([.][0-9]+)?$ ]] || usage "cut needs SECONDS"
    ip -n "$ns_a" link set "$if_a" down
    sleep "$1"
    ip -n "$ns_a" link set "$if_a" up
    ;;
  *) usage "unknown command '$cmd'" ;;
esac
