#!/usr/bin/env python3
"""The integrator table of docs/benchmarks.md from the runs `examples/integrators/run.sh`
wrote: per configuration and candidate, evaluations per tick and the errors against RK4 at
1000 substeps, each against the accuracy criterion of docs/physics.md ("Integrator"), which
the last column sums up.

Usage: table.py OUT_DIR
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
from compare_logs import compare  # noqa: E402

# The criterion (docs/physics.md): a tenth of an encoder count (2^19 per turn), a tenth of the
# torque sensor's noise sigma (0.02 N m), a tenth of the friction layer's regularisation
# velocity (0.01 rad/s); the outcome within 1e-4 relative; the first contact unchanged.
CRITERION = {"q": (1.2e-6, 1.2e-7), "qd": (1e-3, None), "tau_s": (2e-3, 2e-4)}
OUTCOME = 1e-4

CONFIGS = ["paper_2dof", "six_dof", "seven_dof", "contact"]
CANDIDATES = [
    ("rk4x10", "rk4, 10 substeps"),
    ("ad10", "rk4_adaptive, 10"),
    ("ad6", "rk4_adaptive, 6"),
    ("ad5", "rk4_adaptive, 5"),
    ("ad4", "rk4_adaptive, 4"),
    ("ad5c80", "rk4_adaptive, 5, contact 80"),
    ("ros10", "ros34pw2, tolerance 10"),
    ("ros20", "ros34pw2, tolerance 20"),
    ("ros30", "ros34pw2, tolerance 30"),
]


def cell(value, bound):
    mark = "" if bound is None or value <= bound else " **x**"
    return f"{value:.1e}{mark}"


def main(argv):
    if len(argv) != 2:
        raise SystemExit(__doc__)
    out = Path(argv[1])
    print("| config | integrator | evaluations / tick | q max / RMS (rad) | qd max (rad/s) | tau_s max / RMS (N m) | outcome (rel.) | meets |")
    print("|---|---|---|---|---|---|---|---|")
    for c in CONFIGS:
        ref = out / f"{c}-ref"
        for key, name in CANDIDATES:
            run = out / f"{c}-{key}"
            if not (run / "ticks.bin").exists():
                continue
            d = compare(ref, run)
            ok = all(d[f]["max"] <= mx and (rms is None or d[f]["rms"] <= rms) for f, (mx, rms) in CRITERION.items())
            o = d["outcome"]
            rel = max(o["largest_relative_difference"].values())
            ok = ok and rel <= OUTCOME and o["first_contact_tick"][0] == o["first_contact_tick"][1]
            evals = d["physics"][1]["evaluations_per_tick"]
            q, qd, ts = d["q"], d["qd"], d["tau_s"]
            print(
                f"| {c} | {name} | {evals:.1f} | {cell(q['max'], 1.2e-6)} / {cell(q['rms'], 1.2e-7)} | {cell(qd['max'], 1e-3)} "
                f"| {cell(ts['max'], 2e-3)} / {cell(ts['rms'], 2e-4)} | {cell(rel, OUTCOME)} | {'yes' if ok else 'no'} |"
            )


if __name__ == "__main__":
    main(sys.argv)
