#!/usr/bin/env python3
"""Tick-by-tick differences between two runs of the same configuration (the integrator tables
of docs/benchmarks.md and docs/physics.md).

Usage: compare_logs.py REFERENCE_RUN_DIR RUN_DIR [--json]

Reads both `ticks.bin` and prints, over all ticks and joints, the maximum and RMS of the
differences of q (rad), qd (rad/s) and tau_s (the torque sensor's reading, N m), the
per-joint RMS tracking error and peak applied torque of each run with their largest relative
difference, the first tick with a contact torque in each, and the plant's evaluations per tick
and substep distribution (`plant_summary.json` -> `physics`) of each. Needs numpy.
"""
import json
import sys
from pathlib import Path

import numpy as np

from read_ticks import read_ticks


def outcome(ticks, names):
    rms = [float(np.sqrt(np.mean((ticks[f"joint{k}"]["q"] - ticks[f"joint{k}"]["q_des"]) ** 2))) for k in range(len(names))]
    peak = [float(np.max(np.abs(ticks[f"joint{k}"]["tau_applied"]))) for k in range(len(names))]
    contact = np.zeros(len(ticks), dtype=bool)
    for k in range(len(names)):
        contact |= ticks[f"joint{k}"]["contact_torque"] != 0.0
    first_contact = int(ticks["tick"][np.argmax(contact)]) if contact.any() else None
    return rms, peak, first_contact


def physics(run):
    path = Path(run) / "plant_summary.json"
    if not path.exists():
        return None
    p = json.loads(path.read_text()).get("physics") or {}
    return {k: p.get(k) for k in ("integrator", "evaluations_per_tick", "steps_distribution")}


def compare(reference, run):
    a, names, _ = read_ticks(Path(reference) / "ticks.bin")
    b, names_b, _ = read_ticks(Path(run) / "ticks.bin")
    if names != names_b:
        raise SystemExit(f"{run}: joints {names_b} differ from {reference}'s {names}")
    n = min(len(a), len(b))
    if n == 0 or not (a["tick"][:n] == b["tick"][:n]).all():
        raise SystemExit(f"{run}: its ticks are not those of {reference}")
    a, b = a[:n], b[:n]
    out = {"ticks": n}
    for field in ("q", "qd", "tau_s"):
        d = np.concatenate([b[f"joint{k}"][field] - a[f"joint{k}"][field] for k in range(len(names))])
        out[field] = {"max": float(np.max(np.abs(d))), "rms": float(np.sqrt(np.mean(d * d)))}
    (rms_a, peak_a, contact_a), (rms_b, peak_b, contact_b) = outcome(a, names), outcome(b, names)
    rel = lambda x, y: max(abs(q - p) / abs(p) if p else abs(q) for p, q in zip(x, y))
    out["outcome"] = {
        "rms_error_rad": [rms_a, rms_b],
        "peak_torque_nm": [peak_a, peak_b],
        "largest_relative_difference": {"rms_error": rel(rms_a, rms_b), "peak_torque": rel(peak_a, peak_b)},
        "first_contact_tick": [contact_a, contact_b],
    }
    out["physics"] = [physics(reference), physics(run)]
    return out


def main(argv):
    if len(argv) < 3:
        raise SystemExit(__doc__)
    out = compare(argv[1], argv[2])
    if "--json" in argv:
        print(json.dumps(out))
        return
    print(f"{out['ticks']} ticks compared")
    for field, unit in (("q", "rad"), ("qd", "rad/s"), ("tau_s", "N m")):
        print(f"  {field}: max {out[field]['max']:.2e} {unit}, RMS {out[field]['rms']:.2e} {unit}")
    o = out["outcome"]
    print(f"  RMS tracking error and peak torque: largest relative difference "
          f"{o['largest_relative_difference']['rms_error']:.1e} / {o['largest_relative_difference']['peak_torque']:.1e}")
    print(f"  first contact tick: {o['first_contact_tick'][0]} / {o['first_contact_tick'][1]}")
    for label, p in zip(("reference", "run"), out["physics"]):
        if p:
            print(f"  {label}: {p['integrator']}, {p['evaluations_per_tick']:.1f} evaluations per tick")


if __name__ == "__main__":
    main(sys.argv)
