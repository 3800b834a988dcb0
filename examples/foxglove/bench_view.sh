#!/usr/bin/env bash
# Does a live view cost the control loop? six_dof with and without `--view` (two clients
# attached: one subscribed to every channel and reading, one subscribed to every channel and
# never reading), in interleaved pairs on the same machine:
#   - lockstep, 60 s simulated: loop rate (ticks / the plant's loop wall time);
#   - realtime at 1 kHz, 10 s: deadline misses and the round-trip p99.
# Also the size of one run's MCAP export against the same export without its 3D channels.
#
#   examples/foxglove/bench_view.sh OUT [LOCKSTEP_PAIRS=5] [REALTIME_PAIRS=3]
#
# Writes OUT/table.md (medians, and the median of the per-pair ratios). Needs `mrm` on PATH
# (or MRM=path) and python3 with websockets.
set -euo pipefail
out=${1:?usage: bench_view.sh OUT [LOCKSTEP_PAIRS] [REALTIME_PAIRS]}
lockstep_pairs=${2:-5}
realtime_pairs=${3:-3}
mrm=${MRM:-mrm}
here=$(cd "$(dirname "$0")" && pwd)
cfg="$here/../../configs/six_dof.toml"
mkdir -p "$out"
port=18766

one() { # NAME MODE DURATION VIEW(0|1)
    local dir="$out/$1" client=""
    rm -rf "$dir"
    if [ "$4" = 1 ]; then
        python3 "$here/live_client.py" "ws://127.0.0.1:$port" --topics /tf,/plant,/scene,/log,/events,/robot_description,/joint/joint1,/joint/joint2,/joint/joint3,/joint/joint4,/joint/joint5,/joint/joint6 --timeout 120 >"$dir.client" 2>&1 &
        client=$!
        python3 "$here/live_client.py" "ws://127.0.0.1:$port" --idle --timeout 120 >/dev/null 2>&1 &
        idle=$!
        "$mrm" run "$cfg" --out "$dir" -q --mode "$2" --duration "$3" --no-reference --no-csv --view "127.0.0.1:$port" 2>"$dir.err"
        wait "$client" || true
        kill "$idle" 2>/dev/null || true
        wait "$idle" 2>/dev/null || true
    else
        "$mrm" run "$cfg" --out "$dir" -q --mode "$2" --duration "$3" --no-reference --no-csv 2>"$dir.err"
    fi
}

for k in $(seq 1 "$lockstep_pairs"); do
    if [ $((k % 2)) = 1 ]; then one "lockstep-off-$k" lockstep 60 0; one "lockstep-on-$k" lockstep 60 1
    else one "lockstep-on-$k" lockstep 60 1; one "lockstep-off-$k" lockstep 60 0; fi
done
for k in $(seq 1 "$realtime_pairs"); do
    if [ $((k % 2)) = 1 ]; then one "realtime-off-$k" realtime 10 0; one "realtime-on-$k" realtime 10 1
    else one "realtime-on-$k" realtime 10 1; one "realtime-off-$k" realtime 10 0; fi
done
"$mrm" export "$out/lockstep-on-1" --format mcap --out "$out/with-3d.mcap" >/dev/null

python3 - "$out" "$lockstep_pairs" "$realtime_pairs" <<'PY'
import json, os, statistics, sys
from mcap.reader import make_reader
out, nl, nr = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def load(name, f):
    return json.load(open(os.path.join(out, name, f)))
def rate(name):
    p = load(name, "plant_summary.json")
    return p["ticks"] / p["wall_s"]
def rt(name):
    l = load(name, "latency.json")
    return l["deadline_miss_fraction"] * 100, l["all_joints"]["round_trip"]["p99_us"]
def received(name):
    try:
        return open(os.path.join(out, name + ".client")).read().split()[1]
    except (OSError, IndexError):
        return "?"
med = statistics.median
rows = ["| measure | without --view | with --view, two clients | ratio (median of pairs) |", "|---|---|---|---|"]
off = [rate(f"lockstep-off-{k}") for k in range(1, nl + 1)]
on = [rate(f"lockstep-on-{k}") for k in range(1, nl + 1)]
rows.append(f"| lockstep loop rate, ticks/s ({nl} pairs) | {med(off):.0f} | {med(on):.0f} | {med([b / a for a, b in zip(off, on)]):.3f} |")
roff = [rt(f"realtime-off-{k}") for k in range(1, nr + 1)]
ron = [rt(f"realtime-on-{k}") for k in range(1, nr + 1)]
rows.append(f"| realtime deadline misses, % ({nr} pairs) | {', '.join(f'{m:.3f}' for m, _ in roff)} | {', '.join(f'{m:.3f}' for m, _ in ron)} | - |")
rows.append(f"| realtime round trip p99, us ({nr} pairs) | {', '.join(f'{p:.1f}' for _, p in roff)} | {', '.join(f'{p:.1f}' for _, p in ron)} | - |")
sizes = {}
with open(os.path.join(out, "with-3d.mcap"), "rb") as f:
    for _, ch, m in make_reader(f).iter_messages():
        sizes[ch.topic] = sizes.get(ch.topic, 0) + len(m.data)
three_d = sum(v for k, v in sizes.items() if k in ("/tf", "/scene", "/log", "/robot_description"))
rows.append(f"| MCAP message bytes of the 3D channels, share of all (60 s run, uncompressed) | - | {100 * three_d / sum(sizes.values()):.2f} % | - |")
client = [received(f"lockstep-on-{k}") for k in range(1, nl + 1)] + [received(f"realtime-on-{k}") for k in range(1, nr + 1)]
rows.append(f"| messages the client received per run (lockstep pairs, then realtime) | - | {', '.join(client)} | - |")
text = "\n".join(rows) + "\n"
open(os.path.join(out, "table.md"), "w").write(text)
print(text)
PY
