#!/usr/bin/env bash
# Does a live view cost the control loop? six_dof in three variants, interleaved (the order
# rotates from one round to the next) on the same machine:
#   off    - no view (`mrm bench soak`);
#   rust   - `mrm bench soak --view`: the server, and the soak's own client (Rust) subscribed to
#            every channel and reading everything, for the whole run;
#   python - `mrm run --view` with two Python clients on the same machine
#            (examples/foxglove/live_client.py): one subscribed to every channel and reading
#            (JSON and base64 of every message in Python), one subscribed and never reading.
# Measures: lockstep, 60 s simulated: loop rate (ticks / the plant's loop wall time); realtime at
# 1 kHz, 10 s: deadline misses and the round-trip p99.
#
#   examples/foxglove/bench_view.sh OUT [LOCKSTEP_ROUNDS=3] [REALTIME_ROUNDS=3]
#
# Writes OUT/table.md (medians over the rounds, and the median of the per-round ratios to off).
# Needs `mrm` on PATH (or MRM=path) and python3 with websockets.
set -euo pipefail
out=${1:?usage: bench_view.sh OUT [LOCKSTEP_ROUNDS] [REALTIME_ROUNDS]}
lockstep_rounds=${2:-3}
realtime_rounds=${3:-3}
mrm=${MRM:-mrm}
here=$(cd "$(dirname "$0")" && pwd)
cfg="$here/../../configs/six_dof.toml"
mkdir -p "$out"
port=18766

one() { # VARIANT MODE DURATION ROUND
    local name="$2-$1-$4"
    local dir="$out/$name"
    rm -rf "$dir" "$dir.soak"
    case "$1" in
    off) "$mrm" bench soak --config "$cfg" --mode "$2" --duration "$3" --interval "$3" --no-csv --out "$dir.soak" >/dev/null 2>&1 ;;
    rust) "$mrm" bench soak --config "$cfg" --mode "$2" --duration "$3" --interval "$3" --no-csv --view "127.0.0.1:$port" --out "$dir.soak" >/dev/null 2>&1 ;;
    python)
        python3 "$here/live_client.py" "ws://127.0.0.1:$port" --topics /tf,/plant,/log,/events,/robot_description,/joint/joint1,/joint/joint2,/joint/joint3,/joint/joint4,/joint/joint5,/joint/joint6 --timeout 120 >"$dir.client" 2>&1 &
        local client=$!
        python3 "$here/live_client.py" "ws://127.0.0.1:$port" --idle --timeout 120 >/dev/null 2>&1 &
        local idle=$!
        "$mrm" run "$cfg" --out "$dir.soak/run" -q --mode "$2" --duration "$3" --no-reference --no-csv --view "127.0.0.1:$port" 2>/dev/null >/dev/null
        wait "$client" || true
        kill "$idle" 2>/dev/null || true
        wait "$idle" 2>/dev/null || true
        ;;
    esac
}

variants=(off rust python)
for mode in lockstep realtime; do
    if [ "$mode" = lockstep ]; then rounds=$lockstep_rounds; duration=60; else rounds=$realtime_rounds; duration=10; fi
    for k in $(seq 1 "$rounds"); do
        for i in 0 1 2; do
            one "${variants[$(((i + k) % 3))]}" "$mode" "$duration" "$k"
        done
    done
done

python3 - "$out" "$lockstep_rounds" "$realtime_rounds" <<'PY'
import json, os, statistics, sys
out, nl, nr = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
med = statistics.median
def run(mode, variant, k):
    return os.path.join(out, f"{mode}-{variant}-{k}.soak", "run")
def rate(d):
    p = json.load(open(os.path.join(d, "plant_summary.json")))
    return p["ticks"] / p["wall_s"]
def rt(d):
    l = json.load(open(os.path.join(d, "latency.json")))
    return l["deadline_miss_fraction"] * 100, l["all_joints"]["round_trip"]["p99_us"]
variants = ["off", "rust", "python"]
rows = ["| measure | off | rust: server + Rust client | python: server + two Python clients |", "|---|---|---|---|"]
rates = {v: [rate(run("lockstep", v, k)) for k in range(1, nl + 1)] for v in variants}
ratio = lambda v: med([b / a for a, b in zip(rates["off"], rates[v])])
rows.append(f"| lockstep loop rate, ticks/s, median of {nl} | {med(rates['off']):.0f} | {med(rates['rust']):.0f} ({ratio('rust'):.3f} of off) | {med(rates['python']):.0f} ({ratio('python'):.3f} of off) |")
rts = {v: [rt(run("realtime", v, k)) for k in range(1, nr + 1)] for v in variants}
rows.append("| realtime deadline misses, % (each round) | " + " | ".join(", ".join(f"{m:.3f}" for m, _ in rts[v]) for v in variants) + " |")
rows.append("| realtime round trip p99, us (each round) | " + " | ".join(", ".join(f"{p:.1f}" for _, p in rts[v]) for v in variants) + " |")
text = "\n".join(rows) + "\n"
open(os.path.join(out, "table.md"), "w").write(text)
print(text)
PY
