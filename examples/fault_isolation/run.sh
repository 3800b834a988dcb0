#!/usr/bin/env bash
# Realtime fault isolation, measured: configs/six_dof.toml, 4 s at 1 kHz, spin_then_block, no
# fault / joint5 stalled from 1 s to 3 s / joint3 killed at 2 s (restarted), REPEATS times each
# (default 3), interleaved so that machine noise falls on every case alike. Prints one
# markdown row per case: the median over the repeats of the other joints' deadline misses
# (summed over the 5 joints not under the fault), the faulted joint's misses, and the plant's
# tick jitter p50 / p99 / max.
#
#   MRM=target/release/mrm REPEATS=5 examples/fault_isolation/run.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/../.."
mrm=${MRM:-target/release/mrm}
repeats=${REPEATS:-3}
out=${1:-$(mktemp -d)}
mkdir -p "$out"
cases=("none|" "stall|stall:joint=joint5@1s..3s" "kill|kill:joint=joint3@2s")
for r in $(seq 1 "$repeats"); do
    for c in "${cases[@]}"; do
        name=${c%%|*}; fault=${c#*|}
        args=(run configs/six_dof.toml --mode realtime --duration 4 --wait spin_then_block --no-reference -q --out "$out/$name-$r")
        [ -n "$fault" ] && args+=(--fault "$fault")
        "$mrm" "${args[@]}" > /dev/null
    done
done
python3 - "$out" "$repeats" <<'PY'
import json, statistics, sys
out, repeats = sys.argv[1], int(sys.argv[2])
faulted = {"none": None, "stall": 4, "kill": 2}
print("| case | other joints' misses (sum of 5) | faulted joint's misses | tick jitter p50 / p99 / max (us) |")
print("|---|---|---|---|")
for case, fj in faulted.items():
    others, own, p50, p99, mx = [], [], [], [], []
    for r in range(1, repeats + 1):
        d = f"{out}/{case}-{r}"
        m = json.load(open(f"{d}/plant_summary.json"))["deadline_misses"]
        ref = fj if fj is not None else 4
        others.append(sum(v for j, v in enumerate(m) if j != ref))
        own.append(m[ref])
        t = json.load(open(f"{d}/latency.json"))["tick_jitter"]
        p50.append(t["p50_us"]); p99.append(t["p99_us"]); mx.append(t["max_us"])
    med = statistics.median
    label = {"none": "no fault (joint5's column: joint5)", "stall": "stall joint5 1-3 s", "kill": "kill joint3 at 2 s"}[case]
    print(f"| {label} | {med(others):.0f} ({', '.join(map(str, others))}) | {med(own):.0f} | {med(p50):.0f} / {med(p99):.0f} / {med(mx):.0f} |")
PY
