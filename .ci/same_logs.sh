#!/usr/bin/env bash
# Byte identity of run logs between two builds: runs every shipped config (lockstep, distributed
# and in process) and the fault runs of tests/faults.rs with the `mrm` of each directory, and
# compares ticks.bin and ticks.csv. A refactoring that must not change behaviour passes this
# against the binaries built from main before it (docs/testing.md, "Byte identity between
# builds").
#
#   .ci/same_logs.sh BASE_BIN_DIR NEW_BIN_DIR [--csv-only | --frames]
#
# BASE_BIN_DIR and NEW_BIN_DIR each hold `mrm` (and its sibling `plant-sim`, `joint-agent`).
# --csv-only compares ticks.csv alone (a change of the log's binary layout that keeps every
# value); --frames compares ticks.bin after its header line (a change of the header alone, as
# when the header came to name each joint's terms) and ticks.csv. Exit 0 when every log is
# identical, 1 otherwise; the differing runs are listed.
set -uo pipefail
base=${1:?usage: same_logs.sh BASE_BIN_DIR NEW_BIN_DIR [--csv-only | --frames]}
new=${2:?usage: same_logs.sh BASE_BIN_DIR NEW_BIN_DIR [--csv-only | --frames]}
csv_only=${3:-}
repo=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d "${TMPDIR:-/tmp}/mrm-same-logs.XXXXXX")
trap 'rm -rf "$work"' EXIT

faults=(--fault kill:joint=0@0.3s --fault kill:joint=0@1.2s --fault 'stall:joint=1@0.5s..0.6s'
    --fault 'delay:joint=1@0.7s..0.9s,d=3ms,jitter=1ms' --fault 'drop:joint=0@0.7s..0.9s,p=0.4'
    --fault 'corrupt:joint=1@1s..1.02s,value=stale_tick')
cases=()
for cfg in "$repo"/configs/*.toml; do
    name=$(basename "$cfg" .toml)
    cases+=("$name|$cfg|")
    cases+=("$name-in-process|$cfg|--in-process")
    cases+=("$name-faults|$cfg|--duration 1.5 ${faults[*]}")
    cases+=("$name-faults-in-process|$cfg|--in-process --duration 1.5 ${faults[*]}")
done

failed=0
for case in "${cases[@]}"; do
    IFS='|' read -r name cfg args <<<"$case"
    for side in base new; do
        bin=$base
        [ "$side" = new ] && bin=$new
        # shellcheck disable=SC2086
        if ! "$bin/mrm" run "$cfg" --out "$work/$side/$name" -q --no-reference $args >"$work/$side-$name.out" 2>&1; then
            echo "FAIL $name: the $side build's run failed:" >&2
            tail -5 "$work/$side-$name.out" >&2
            failed=1
            continue 2
        fi
    done
    files=(ticks.csv)
    [ "$csv_only" = --csv-only ] || files=(ticks.bin ticks.csv)
    if [ "$csv_only" = --frames ]; then
        if cmp -s <(tail -n +2 "$work/base/$name/ticks.bin") <(tail -n +2 "$work/new/$name/ticks.bin"); then
            echo "same $name/ticks.bin frames ($(stat -c %s "$work/new/$name/ticks.bin") bytes with the header)"
        else
            echo "DIFFERENT $name/ticks.bin frames"
            failed=1
        fi
        files=(ticks.csv)
    fi
    for f in "${files[@]}"; do
        if cmp -s "$work/base/$name/$f" "$work/new/$name/$f"; then
            echo "same $name/$f ($(stat -c %s "$work/new/$name/$f") bytes)"
        else
            echo "DIFFERENT $name/$f"
            failed=1
        fi
    done
    rm -rf "$work/base/$name" "$work/new/$name"
done
exit $failed
