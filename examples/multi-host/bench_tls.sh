#!/bin/sh
# Remote-joint latency over mutual TLS against plain TCP, side by side: three joints at 1 kHz
# on host daemons in namespace mrm-b, `--wait yield`, ROUNDS interleaved pairs of
# `mrm bench latency --transport zenoh` (each: 3 repeats of 5 s, and the bare zenoh round trip).
# Needs `netns.sh up` first (it makes the certificates); starts and stops its own daemons.
#
#   examples/multi-host/bench_tls.sh OUT [ROUNDS]
#
# OUT/round-K-{tls,tcp}/latency_bench.{json,md} hold each invocation's table; OUT/summary.txt
# the full system's round-trip p50 and p99, its deadline misses and the bare zenoh p50 of each,
# the TLS/TCP p50 ratio per round, and the medians over the rounds.
set -eu
OUT=${1:?usage: $0 OUT [ROUNDS]}
ROUNDS=${2:-3}
MRM=${MRM:-mrm}
CERTS=${CERTS:-/tmp/mrm-netns-certs}
EXE=$(command -v "$MRM")
mkdir -p "$OUT"
# Both daemons in b's namespace, each in its own mount namespace with its own tmpfs.
daemon() {
    label=$1
    shift
    ip netns exec mrm-b unshare --mount --propagation private sh -c \
        "set -e; mount -t tmpfs tmpfs /dev/shm; cp -a $CERTS/b /dev/shm/certs-b; exec $EXE host $*" \
        > "$OUT/daemon-$label.log" 2>&1 &
}
daemon tls --connect tls/10.213.250.1:7447 --certs /dev/shm/certs-b
TLS_PID=$!
daemon tcp --connect tcp/10.213.250.1:7448 --insecure --name b-tcp
TCP_PID=$!
trap 'kill $TLS_PID $TCP_PID 2>/dev/null || true' EXIT
common="--transport zenoh --joints 3 --rates 1000 --wait yield --duration 5 --repeats 3 --timestamp-cost-repeats 0 --no-plots"
: > "$OUT/summary.txt"
k=1
while [ "$k" -le "$ROUNDS" ]; do
    ip netns exec mrm-a "$EXE" bench latency $common --listen tls/10.213.250.1:7447 --certs "$CERTS" --host b \
        --out "$OUT/round-$k-tls" > /dev/null
    ip netns exec mrm-a "$EXE" bench latency $common --listen tcp/10.213.250.1:7448 --insecure --host b-tcp \
        --out "$OUT/round-$k-tcp" > /dev/null
    python3 - "$OUT" "$k" >> "$OUT/summary.txt" <<'PY'
import json, sys
out, k = sys.argv[1], sys.argv[2]
def cell(mode):
    c = json.load(open(f"{out}/round-{k}-{mode}/latency_bench.json"))["cells"][0]
    f = c["full"]
    return f["round_trip"]["p50_us"], f["round_trip"]["p99_us"], 100 * f["deadline_miss_fraction"], c["zenoh_bare"]["p50_us"]
t, p = cell("tls"), cell("tcp")
print(f"round {k}: tls p50 {t[0]:.1f} p99 {t[1]:.1f} misses {t[2]:.3f} % bare p50 {t[3]:.1f}; "
      f"tcp p50 {p[0]:.1f} p99 {p[1]:.1f} misses {p[2]:.3f} % bare p50 {p[3]:.1f}; p50 tls/tcp {t[0]/p[0]:.3f}")
PY
    k=$((k + 1))
done
python3 - "$OUT" "$ROUNDS" >> "$OUT/summary.txt" <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
p50 = lambda k, mode: json.load(open(f"{out}/round-{k}-{mode}/latency_bench.json"))["cells"][0]["full"]["round_trip"]["p50_us"]
t = [p50(k, "tls") for k in range(1, rounds + 1)]
p = [p50(k, "tcp") for k in range(1, rounds + 1)]
r = [a / b for a, b in zip(t, p)]
print(f"median over {rounds} rounds: tls p50 {statistics.median(t):.1f}, tcp p50 {statistics.median(p):.1f}, "
      f"p50 tls/tcp per round {statistics.median(r):.3f} (min {min(r):.3f}, max {max(r):.3f})")
PY
cat "$OUT/summary.txt"
