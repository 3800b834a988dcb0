#!/usr/bin/env bash
# `mrm run` with today's defaults against the defaults before docs/benchmarks.md's "Fast by
# default" (RK4 x10, ticks.csv written beside the run), configs/six_dof.toml lockstep,
# distributed and in process: the four variants interleaved, the order rotating each round.
#
#   examples/bench/defaults.sh OUT [ROUNDS] [DURATION_S]     (MRM=path/to/mrm to pick a build)
#
# Loop ticks/s is plant_summary.json's ticks / wall_s (the plant's loop alone, not the start,
# the reference or a CSV written after the run). Prints OUT/table.md.
set -euo pipefail
out=${1:?usage: defaults.sh OUT [ROUNDS] [DURATION_S]}
rounds=${2:-5}
duration=${3:-30}
mrm=${MRM:-mrm}
here=$(cd "$(dirname "$0")/../.." && pwd)
cfg="$here/configs/six_dof.toml"
mkdir -p "$out"
variants=(now_distributed then_distributed now_in_process then_in_process)
args_of() {
    case $1 in
        now_distributed) echo "" ;;
        then_distributed) echo "--set plant.integrator=rk4 --set record.csv=beside" ;;
        now_in_process) echo "--in-process" ;;
        then_in_process) echo "--in-process --set plant.integrator=rk4 --set record.csv=beside" ;;
    esac
}
for r in $(seq 1 "$rounds"); do
    for k in 0 1 2 3; do
        v=${variants[$(( (k + r - 1) % 4 ))]}
        dir="$out/$v.$r"
        rm -rf "$dir"
        # shellcheck disable=SC2046
        "$mrm" run "$cfg" --out "$dir" -q --no-reference --duration "$duration" $(args_of "$v") >/dev/null 2>&1
        echo "round $r: $v $(python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(round(d['ticks']/d['wall_s']))" "$dir/plant_summary.json") ticks/s"
    done
done
python3 - "$out" "$rounds" <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
rate = lambda v, r: (lambda d: d["ticks"] / d["wall_s"])(json.load(open(f"{out}/{v}.{r}/plant_summary.json")))
rows = []
for where in ("distributed", "in_process"):
    now = [rate(f"now_{where}", r) for r in range(1, rounds + 1)]
    then = [rate(f"then_{where}", r) for r in range(1, rounds + 1)]
    ratios = [a / b for a, b in zip(now, then)]
    rows.append(f"| {where.replace('_', ' ')} | {statistics.median(now):.0f} | {statistics.median(then):.0f} | "
                f"{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f}) |")
table = ["| six_dof lockstep | the defaults (rk4_adaptive, csv after), ticks/s | the old defaults (RK4 x10, csv beside), ticks/s | ratio, median of the rounds (range) |",
         "|---|---|---|---|"] + rows
open(f"{out}/table.md", "w").write("\n".join(table) + "\n")
print("\n".join(table))
PY
