#!/bin/sh
# Two network namespaces joined by a veth pair, for trying remote joints on one machine:
# `mrm-a` (10.213.250.1: the supervisor and the plant) and `mrm-b` (10.213.250.2: a host
# daemon, in its own mount namespace with empty tmpfs over /dev/shm and /tmp, so nothing can
# pass through shared memory). Needs root, ip and unshare. Traffic stays on these addresses.
#
#   examples/multi-host/netns.sh up          # create the namespaces and their certificates
#   examples/multi-host/netns.sh host        # run `mrm host` as b in mrm-b (foreground)
#   examples/multi-host/netns.sh down        # remove them
#
# The certificates (`mrm certs`) are in $CERTS (default /tmp/mrm-netns-certs): the supervisor's
# names 10.213.250.1, host b's is copied into b's own tmpfs. Then, in another shell, run the
# supervisor in mrm-a, e.g.
#   ip netns exec mrm-a mrm run configs/three_dof.toml --listen tls/10.213.250.1:7447 \
#       --certs /tmp/mrm-netns-certs \
#       --set 'joint[0].host=b' --set 'joint[1].host=b' --set 'joint[2].host=b' --mode realtime
set -eu
MRM=${MRM:-mrm}
CERTS=${CERTS:-/tmp/mrm-netns-certs}
case "${1:-}" in
up)
    ip netns add mrm-a
    ip netns add mrm-b
    ip link add mrm-va type veth peer name mrm-vb
    ip link set mrm-va netns mrm-a
    ip link set mrm-vb netns mrm-b
    ip -n mrm-a addr add 10.213.250.1/24 dev mrm-va
    ip -n mrm-b addr add 10.213.250.2/24 dev mrm-vb
    for ns in mrm-a mrm-b; do ip -n $ns link set lo up; done
    ip -n mrm-a link set mrm-va up
    ip -n mrm-b link set mrm-vb up
    [ -d "$CERTS/b" ] || "$MRM" certs --out "$CERTS" --host b --address 10.213.250.1
    ;;
host)
    # mrm itself may live under /tmp: then it is copied into the new /tmp at the same path.
    EXE=$(command -v "$MRM")
    exec ip netns exec mrm-b unshare --mount --propagation private sh -c \
        "set -e; mount -t tmpfs tmpfs /dev/shm; cp -a $CERTS/b /dev/shm/certs-b;
         case $EXE in /tmp/*) cp $EXE /dev/shm/mrm; mount -t tmpfs tmpfs /tmp;
           mkdir -p \$(dirname $EXE); cp /dev/shm/mrm $EXE; rm /dev/shm/mrm;;
         *) mount -t tmpfs tmpfs /tmp;; esac;
         exec $EXE host --connect tls/10.213.250.1:7447 --certs /dev/shm/certs-b"
    ;;
down)
    ip netns del mrm-a 2>/dev/null || true
    ip netns del mrm-b 2>/dev/null || true
    rm -rf "$CERTS"
    ;;
*)
    echo "usage: $0 up|host|down" >&2
    exit 2
    ;;
esac
