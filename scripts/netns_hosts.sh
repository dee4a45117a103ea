#!/usr/bin/env bash
# Two test "hosts" on this machine for the command/control split (issue 11): the Linux network
# namespaces mgaxos_cmd (command computer) and mgaxos_ctl (control computer), joined by one
# veth pair and nothing else.
#
#   sudo bash scripts/netns_hosts.sh up       create them (after removing any leftovers)
#   sudo bash scripts/netns_hosts.sh down     remove them (ends the processes still inside)
#   sudo bash scripts/netns_hosts.sh status   show them; exit 0 if up and as built, 1 if not
#   sudo bash scripts/netns_hosts.sh cut      take the link down (a network partition)
#   sudo bash scripts/netns_hosts.sh heal     bring the link up again
#   bash scripts/netns_hosts.sh env cmd|ctl   print the host's namespace, interface, address
#                                             and peers as shell assignments (no root needed)
#
#   host         namespace   interface  address
#   command      mgaxos_cmd  mgx-cmd    10.213.57.1/30
#   control      mgaxos_ctl  mgx-ctl    10.213.57.2/30
#
# What is built, and why nothing leaves the two namespaces:
# * both veth ends are created directly inside their namespaces (never in the root namespace);
#   there is no bridge, no default route, no forwarding; each namespace holds only its loopback
#   and its veth end, whose only route is the /30 link route; IPv6 is off on both;
# * 10.213.57.0/30 exists only inside the two namespaces: nothing on the real network can be
#   reached from them (ENETUNREACH), and the real interfaces are never touched;
# * DDS in them is pinned to the veth with unicast peers (see docs/two_machines.md).
#
# Idempotent: `up` first removes what a failed or interrupted run left behind, and removes
# everything again if any step of it fails (trap); `down` of nothing is a no-op. Needs root
# (ip netns); refuses to run without it. One user at a time: the two-host test
# (src/mgaxos_campaigns/test/test_two_hosts.py) serialises its runs with flock on
# /run/lock/mgaxos_netns_hosts.lock; take the same lock around manual use while a test may run:
#   sudo flock /run/lock/mgaxos_netns_hosts.lock bash scripts/netns_hosts.sh up
set -Eeuo pipefail

CMD_NS=mgaxos_cmd
CTL_NS=mgaxos_ctl
CMD_IF=mgx-cmd
CTL_IF=mgx-ctl
CMD_ADDR=10.213.57.1
CTL_ADDR=10.213.57.2
PREFIX=30
SUBNET=10.213.57.0/30

usage() {
    echo "usage: $0 up|down|status|cut|heal|env cmd|ctl" >&2
    exit 2
}

need_root() {
    if [ "$(id -u)" -ne 0 ]; then
        echo "$0 $1: needs root (it creates network namespaces with ip netns); run it with" \
             "sudo, or as root in a disposable VM/container" >&2
        exit 1
    fi
    if ! command -v ip >/dev/null 2>&1; then
        echo "$0 $1: the ip command (iproute2) is not installed" >&2
        exit 1
    fi
}

ns_exists() {
    ip netns list 2>/dev/null | awk '{print $1}' | grep -qx "$1"
}

# End the processes still inside a namespace (only our test's nodes can be there), by pid.
end_processes() {
    local ns=$1 pids pid i
    pids=$(ip netns pids "$ns" 2>/dev/null || true)
    [ -n "$pids" ] || return 0
    echo "netns_hosts: ending processes left in $ns: $(echo "$pids" | tr '\n' ' ')" >&2
    for pid in $pids; do kill -TERM "$pid" 2>/dev/null || true; done
    for i in $(seq 1 30); do
        pids=$(ip netns pids "$ns" 2>/dev/null || true)
        [ -n "$pids" ] || return 0
        sleep 0.1
    done
    for pid in $pids; do kill -KILL "$pid" 2>/dev/null || true; done
}

down() {
    local ns
    for ns in "$CMD_NS" "$CTL_NS"; do
        if ns_exists "$ns"; then
            end_processes "$ns"
            ip netns del "$ns"   # its veth end goes with it, and with it the other end
        fi
    done
}

up_failed() {
    trap - ERR INT TERM
    echo "netns_hosts: up failed (exit $1): removing what was built" >&2
    down || true
    exit "$(( $1 == 0 ? 1 : $1 ))"
}

up() {
    down
    trap 'up_failed $?' ERR INT TERM
    ip netns add "$CMD_NS"
    ip netns add "$CTL_NS"
    # both ends created inside their namespaces: they never exist in the root namespace
    ip link add "$CMD_IF" netns "$CMD_NS" type veth peer name "$CTL_IF" netns "$CTL_NS"
    local ns ifname addr
    for ns in "$CMD_NS" "$CTL_NS"; do
        if [ "$ns" = "$CMD_NS" ]; then ifname=$CMD_IF addr=$CMD_ADDR; else ifname=$CTL_IF addr=$CTL_ADDR; fi
        ip netns exec "$ns" sysctl -q -w net.ipv6.conf.all.disable_ipv6=1 \
            net.ipv6.conf.default.disable_ipv6=1 net.ipv4.ip_forward=0 >/dev/null
        ip -n "$ns" link set lo up
        ip -n "$ns" addr add "$addr/$PREFIX" dev "$ifname"
        ip -n "$ns" link set "$ifname" up
    done
    check
    trap - ERR INT TERM
    echo "netns_hosts: up: $CMD_NS ($CMD_IF $CMD_ADDR/$PREFIX) <-> $CTL_NS ($CTL_IF $CTL_ADDR/$PREFIX)"
}

# Exit 1 (with the reason) unless both namespaces exist exactly as `up` builds them.
check() {
    local ns ifname links routes want
    for ns in "$CMD_NS" "$CTL_NS"; do
        if [ "$ns" = "$CMD_NS" ]; then ifname=$CMD_IF; else ifname=$CTL_IF; fi
        if ! ns_exists "$ns"; then
            echo "netns_hosts: $ns does not exist" >&2
            return 1
        fi
        links=$(ip -n "$ns" -o link show | awk -F': ' '{print $2}' | cut -d@ -f1 | sort | tr '\n' ' ')
        want=$(printf '%s\n' lo "$ifname" | sort | tr '\n' ' ')
        if [ "$links" != "$want" ]; then
            echo "netns_hosts: $ns has links [$links], expected [$want]" >&2
            return 1
        fi
        routes=$(ip -n "$ns" route show table all | grep -v '^local \|^broadcast \|^multicast ' || true)
        if [ "$(echo "$routes" | awk '{print $1}' | tr '\n' ' ')" != "$SUBNET " ]; then
            echo "netns_hosts: $ns has routes other than the $SUBNET link route:" >&2
            echo "$routes" >&2
            return 1
        fi
    done
}

status() {
    local ns
    for ns in "$CMD_NS" "$CTL_NS"; do
        if ns_exists "$ns"; then
            echo "== $ns"
            ip -n "$ns" -br addr
            echo "routes:"; ip -n "$ns" route
            echo "processes: $(ip netns pids "$ns" | tr '\n' ' ')"
        else
            echo "== $ns: absent"
        fi
    done
    if check; then
        echo "netns_hosts: up"
    else
        echo "netns_hosts: not up"
        return 1
    fi
}

link() {
    local ns
    for ns in "$CMD_NS" "$CTL_NS"; do
        if ! ns_exists "$ns"; then
            echo "netns_hosts: $ns does not exist (run: $0 up)" >&2
            return 1
        fi
    done
    ip -n "$CMD_NS" link set "$CMD_IF" "$1"
    echo "netns_hosts: link $CMD_IF $1"
}

host_env() {
    case "${1:-}" in
        cmd) echo "NETNS=$CMD_NS IFACE=$CMD_IF ADDR=$CMD_ADDR PEERS=$CMD_ADDR,$CTL_ADDR" ;;
        ctl) echo "NETNS=$CTL_NS IFACE=$CTL_IF ADDR=$CTL_ADDR PEERS=$CMD_ADDR,$CTL_ADDR" ;;
        *) usage ;;
    esac
}

case "${1:-}" in
    up) need_root up; up ;;
    down) need_root down; down; echo "netns_hosts: down" ;;
    status) need_root status; status ;;
    cut) need_root cut; link down ;;
    heal) need_root heal; link up ;;
    env) host_env "${2:-}" ;;
    *) usage ;;
esac
