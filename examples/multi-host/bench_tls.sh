#!/bin/sh
# Remote-joint latency over mutual TLS (zenoh's `tls/` and `quic/` links, certificates of
# `mrm certs`) against plain TCP, side by side: three joints at 1 kHz on host daemons in
# namespace mrm-b, `--wait yield`, ROUNDS interleaved rounds of `mrm bench latency --transport
# zenoh`, one per link (each: 3 repeats of 5 s, and the bare zenoh round trip).
# Needs `netns.sh up` first (it makes the certificates); starts and stops its own daemons.
#
#   examples/multi-host/bench_tls.sh OUT [ROUNDS]
#
# OUT/round-K-{tls,quic,tcp}/latency_bench.{json,md} hold each invocation's table;
# OUT/summary.txt the full system's round-trip p50 and p99, its deadline misses and the bare
# zenoh p50 of each, the p50 ratios to plain TCP per round, and the medians over the rounds.
set -eu
OUT=${1:?usage: $0 OUT [ROUNDS]}
ROUNDS=${2:-3}
MRM=${MRM:-mrm}
CERTS=${CERTS:-/tmp/mrm-netns-certs}
EXE=$(command -v "$MRM")
mkdir -p "$OUT"
# The daemons in b's namespace, each in its own mount namespace with its own tmpfs.
daemon() {
    label=$1
    shift
    ip netns exec mrm-b unshare --mount --propagation private sh -c \
        "set -e; mount -t tmpfs tmpfs /dev/shm; cp -a $CERTS/b /dev/shm/certs-b; exec $EXE host $*" \
        > "$OUT/daemon-$label.log" 2>&1 &
}
daemon tls --connect tls/10.213.250.1:7447 --certs /dev/shm/certs-b
TLS_PID=$!
daemon quic --connect quic/10.213.250.1:7449 --certs /dev/shm/certs-b
QUIC_PID=$!
daemon tcp --connect tcp/10.213.250.1:7448 --insecure --name b-tcp
TCP_PID=$!
trap 'kill $TLS_PID $QUIC_PID $TCP_PID 2>/dev/null || true' EXIT
common="--transport zenoh --joints 3 --rates 1000 --wait yield --duration 5 --repeats 3 --timestamp-cost-repeats 0 --no-plots"
: > "$OUT/summary.txt"
# One invocation; a failure (zenoh's TLS link can abort: docs/multi-host.md) is recorded in
# OUT/failures.txt with the tail of its output, and the round is left out of the summary.
bench() {
    link=$1
    shift
    status=0
    ip netns exec mrm-a "$EXE" bench latency $common "$@" --out "$OUT/round-$k-$link" > "$OUT/round-$k-$link.log" 2>&1 || status=$?
    if [ "$status" -ne 0 ] || grep -q '"error": "' "$OUT/round-$k-$link/latency_bench.json" 2>/dev/null; then
        echo "round $k, $link: exit status $status: $(grep -m1 -E 'memory allocation|panicked|error' "$OUT/round-$k-$link.log")" >> "$OUT/failures.txt"
    fi
}
: > "$OUT/failures.txt"
k=1
while [ "$k" -le "$ROUNDS" ]; do
    bench tls --listen tls/10.213.250.1:7447 --certs "$CERTS" --host b
    bench quic --listen quic/10.213.250.1:7449 --certs "$CERTS" --host b
    bench tcp --listen tcp/10.213.250.1:7448 --insecure --host b-tcp
    k=$((k + 1))
done
python3 - "$OUT" "$ROUNDS" >> "$OUT/summary.txt" <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
links = ["tls", "quic", "tcp"]
def cell(k, link):
    try:
        c = json.load(open(f"{out}/round-{k}-{link}/latency_bench.json"))["cells"][0]
    except (OSError, ValueError, KeyError, IndexError):
        return None
    f = c["full"]
    if f is None or c.get("zenoh_bare") is None:
        return None
    return f["round_trip"]["p50_us"], f["round_trip"]["p99_us"], 100 * f["deadline_miss_fraction"], c["zenoh_bare"]["p50_us"]
cells = {(k, l): cell(k, l) for k in range(1, rounds + 1) for l in links}
for k in range(1, rounds + 1):
    parts = [f"{l} p50 {c[0]:.1f} p99 {c[1]:.1f} misses {c[2]:.3f} % bare p50 {c[3]:.1f}" if (c := cells[k, l]) else f"{l} failed"
             for l in links]
    ratios = [f"p50 {l}/tcp {cells[k, l][0] / cells[k, 'tcp'][0]:.3f}" for l in ("tls", "quic") if cells[k, l] and cells[k, "tcp"]]
    print(f"round {k}: " + "; ".join(parts + ratios))
# Each link over the rounds it completed; its ratio to plain TCP over the rounds both completed.
for l in links:
    done = [k for k in range(1, rounds + 1) if cells[k, l]]
    if not done:
        print(f"{l}: no round completed")
        continue
    med = lambda i: statistics.median(cells[k, l][i] for k in done)
    line = f"median over {len(done)} of {rounds} rounds, {l}: p50 {med(0):.1f} us, p99 {med(1):.1f} us, misses {med(2):.3f} %"
    both = [k for k in done if cells[k, "tcp"]]
    if l != "tcp" and both:
        r = [cells[k, l][0] / cells[k, "tcp"][0] for k in both]
        line += f"; p50 {l}/tcp over {len(both)} rounds: median {statistics.median(r):.3f} (min {min(r):.3f}, max {max(r):.3f})"
    print(line)
PY
cat "$OUT/summary.txt" "$OUT/failures.txt"
