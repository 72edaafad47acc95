#!/usr/bin/env bash
# Two "hosts" on this machine for trying the rig with its ECU on another box
# (docs/bus.md, "Two machines"): a rig host and an ECU host, each its own
# network namespace, joined by a veth pair (rig 10.77.0.1, ECU 10.77.0.2,
# /24); the ECU host also has its own mount namespace with a private
# /dev/shm and /tmp, so none of the rig's shared memory can be reached from
# it — for the bus it is another machine. Needs root (ip netns, mounts).
# Nothing is routed anywhere else: the two addresses exist only inside the
# namespaces this script made.
#
#   scripts/netns-ecu.sh up   [NAME]           create NAME-rig, NAME-ecu (NAME: default clutch, ≤ 10 chars)
#   scripts/netns-ecu.sh rig  NAME CMD...       run CMD on the rig host
#   scripts/netns-ecu.sh ecu  NAME CMD...       run CMD on the ECU host (its network, its /dev/shm and /tmp)
#   scripts/netns-ecu.sh link NAME down|up      unplug / replug the cable (the rig host's end)
#   scripts/netns-ecu.sh down [NAME]           remove everything `up` made (also half-made)
#
# Example (two terminals; build first: cargo build --release --workspace):
#   scripts/netns-ecu.sh up
#   scripts/netns-ecu.sh rig clutch target/release/rig run tip-in --remote-listen tcp/10.77.0.1:7447
#   scripts/netns-ecu.sh ecu clutch target/release/rig remote --connect tcp/10.77.0.1:7447 \
#       --session <the session the rig prints> --out ecu-run --ecu
#   scripts/netns-ecu.sh down
# (--out of the ECU host must not be under /tmp: that /tmp is the ECU host's own.)
set -euo pipefail

readonly RIG_ADDR=10.77.0.1
readonly ECU_ADDR=10.77.0.2
readonly MNT_DIR=/run/clutch-hil-netns

die() { echo "netns-ecu.sh: $*" >&2; exit 2; }

name_of() {
    local n="${1:-clutch}"
    [[ "$n" =~ ^[A-Za-z0-9_]{1,10}$ ]] || die "NAME \"$n\": 1-10 characters from A-Z a-z 0-9 _ (interface names are short)"
    echo "$n"
}

down() {
    local n="$1"
    if mountpoint -q "$MNT_DIR/$n-ecu.mnt" 2>/dev/null || grep -q " $MNT_DIR/$n-ecu.mnt " /proc/self/mountinfo 2>/dev/null; then
        umount "$MNT_DIR/$n-ecu.mnt" 2>/dev/null || umount -l "$MNT_DIR/$n-ecu.mnt" 2>/dev/null || true
    fi
    rm -f "$MNT_DIR/$n-ecu.mnt"
    ip netns del "$n-rig" 2>/dev/null || true
    ip netns del "$n-ecu" 2>/dev/null || true
}

up() {
    local n="$1"
    [[ $(id -u) -eq 0 ]] || die "needs root (network and mount namespaces)"
    down "$n"
    trap 'down "$n"' ERR
    ip netns add "$n-rig"
    ip netns add "$n-ecu"
    ip link add "$n-r" netns "$n-rig" type veth peer name "$n-e" netns "$n-ecu"
    ip -n "$n-rig" addr add "$RIG_ADDR/24" dev "$n-r"
    ip -n "$n-ecu" addr add "$ECU_ADDR/24" dev "$n-e"
    for ns in "$n-rig" "$n-ecu"; do
        ip -n "$ns" link set lo up
    done
    ip -n "$n-rig" link set "$n-r" up
    ip -n "$n-ecu" link set "$n-e" up
    # A mount namespace that outlives this command (bound to a file), with
    # its own tmpfs on /dev/shm and /tmp; its parent mount must be private.
    mkdir -p "$MNT_DIR"
    if ! grep -q " $MNT_DIR " /proc/self/mountinfo; then
        mount --bind "$MNT_DIR" "$MNT_DIR"
    fi
    mount --make-private "$MNT_DIR"
    touch "$MNT_DIR/$n-ecu.mnt"
    unshare --mount="$MNT_DIR/$n-ecu.mnt" --propagation private \
        sh -c 'mount -t tmpfs -o mode=1777 clutch-ecu-shm /dev/shm && mount -t tmpfs -o mode=1777 clutch-ecu-tmp /tmp'
    trap - ERR
}

cmd="${1:-}"
shift || true
case "$cmd" in
    up) up "$(name_of "${1:-}")" ;;
    down) down "$(name_of "${1:-}")" ;;
    rig)
        n="$(name_of "${1:-}")"; shift || true
        [[ $# -gt 0 ]] || die "rig NAME CMD...: no command"
        exec ip netns exec "$n-rig" "$@"
        ;;
    ecu)
        n="$(name_of "${1:-}")"; shift || true
        [[ $# -gt 0 ]] || die "ecu NAME CMD...: no command"
        [[ -e "$MNT_DIR/$n-ecu.mnt" ]] || die "no ECU host \"$n\" (run: $0 up $n)"
        exec nsenter --mount="$MNT_DIR/$n-ecu.mnt" --net="/run/netns/$n-ecu" -- "$@"
        ;;
    link)
        n="$(name_of "${1:-}")"
        case "${2:-}" in
            down|up) ip -n "$n-rig" link set "$n-r" "$2" ;;
            *) die "link NAME down|up" ;;
        esac
        ;;
    *) die "usage: $0 up|rig|ecu|link|down [NAME] ... (see the top of this file)" ;;
esac
