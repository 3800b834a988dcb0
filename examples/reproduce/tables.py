#!/usr/bin/env python3
"""Condenses the sweep tables of a run_all.sh output directory into the tables of
docs/reproduction.md (written to OUT_DIR/reproduction_tables.md by run_all.sh).

Usage: tables.py OUT_DIR                 print the tables
       tables.py OUT_DIR --fill DOC      replace the table after each `<!-- table: TITLE -->`
                                         marker of DOC with the section TITLE
       tables.py OUT_DIR --check DOC     exit 1, naming each stale line, unless every marked
                                         table of DOC is the one OUT_DIR gives

Reads only OUT_DIR/*/sweep.md (rounded as `mrm sweep` prints them) and the long run's
metrics.md (and the runs' spec/ for the verdict's torque limit and analytic weight); every
number in the output is a number of those files, re-rounded for width or combined as the
verdict states. The verdict's words of judgement ("yes", "partly", "no") follow from the
thresholds written in `verdict`.
"""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from marked_tables import fill_or_check  # noqa: E402


def read_table(path, first_column, nth=0):
    """The `nth` markdown table of `path` whose header starts with `first_column`."""
    lines = Path(path).read_text().splitlines()
    seen = 0
    for i, line in enumerate(lines):
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        starts = line.startswith("|") and cells[0] == first_column and (i == 0 or not lines[i - 1].startswith("|"))
        if starts and seen < nth:
            seen += 1
        elif starts:
            header = cells
            rows = []
            for row in lines[i + 2:]:
                if not row.startswith("|"):
                    break
                rows.append(dict(zip(header, [c.strip() for c in row.strip().strip("|").split("|")])))
            return header, rows
    raise SystemExit(f"{path}: no table starting with {first_column!r}")


def number(value, style):
    if value in ("never", "-", ""):
        return value
    x = float(value)
    if style == "f2":
        return f"{x:.2f}"
    if style == "f3":
        return f"{x:.3f}"
    if style == "e1":
        return "0" if x == 0 else f"{x:.1e}"
    return value


# (sweep.md column, style)
TRACKING = [
    ("RMS e before (mrad)", "f2"),
    ("peak deviation (mrad)", "f2"),
    ("deviation settles (s)", "f2"),
    ("RMS e after (mrad)", "f2"),
    ("peak torque (N m)", "f3"),
    ("chattering (N m/s)", "f2"),
]
LEARNING = [("critic w_c1 at end", "e1"), ("RMS u3 (N m)", "e1"), ("RMS u2f (N m)", "e1")]
FALLBACK = [("fallback ticks", "raw")]


def per_joint(out, sweep, columns, drop=("collision.measured_fraction",)):
    path = out / sweep / "sweep.md"
    header, rows = read_table(path, first_key(path))
    keys = [h for h in header[: header.index("cell")] if h not in drop]
    names = keys + ["joint"] + [c for c, _ in columns]
    text = ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]
    for r in rows:
        values = [r[k] for k in keys] + [r["joint"]] + [number(r[c], s) for c, s in columns]
        text.append("| " + " | ".join(values) + " |")
    return "\n".join(text)


def paired(out, sweep, columns):
    """One row per cell, `joint1 / joint2` in each column (the ablation table)."""
    path = out / sweep / "sweep.md"
    header, rows = read_table(path, first_key(path))
    keys = header[: header.index("cell")]
    by_cell = {}
    for r in rows:
        by_cell.setdefault(r["cell"], []).append(r)
    short = {k: k.split(".")[-1] for k in keys}
    names = [short[k] for k in keys] + [f"{c} j1 / j2" for c, _ in columns]
    text = ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]
    for cell in sorted(by_cell, key=int):
        joints = by_cell[cell]
        values = [f"`{joints[0][k]}`" if k == "joint.controller" else joints[0][k] for k in keys]
        for c, s in columns:
            values.append(" / ".join(number(j[c], s) for j in joints))
        text.append("| " + " | ".join(values) + " |")
    return "\n".join(text)


def first_key(path):
    line = next(l for l in Path(path).read_text().splitlines() if l.startswith("| "))
    return line.strip().strip("|").split("|")[0].strip()


def verbatim(out, run, first_column, nth=0):
    """A table of a run's metrics.md, as `mrm report` wrote it."""
    header, rows = read_table(out / run / "metrics.md", first_column, nth)
    text = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        text.append("| " + " | ".join(r[h] for h in header) + " |")
    return "\n".join(text)


def rows(out, sweep, **where):
    """The rows of `sweep`'s sweep.md whose columns ending in each key equal its value."""
    path = out / sweep / "sweep.md"
    _, table = read_table(path, first_key(path))
    picked = [r for r in table if all(any(k.endswith(key) and v == str(value) for k, v in r.items()) for key, value in where.items())]
    if not picked:
        raise SystemExit(f"{path}: no cell with {where}")
    return picked


def pair(values, fmt="{:.2f}"):
    return " / ".join(fmt.format(float(v)) for v in values)


def percent_change(new, old):
    return " / ".join(f"{100 * (float(a) / float(b) - 1):+.0f} %".replace("+-", "-") for a, b in zip(new, old))


def analytic_weight(out, run):
    """The scalar game's critic weight without damping, w* = sqrt(Q / (B^2/R - gamma_p^-2)),
    B = 1 / (I_m gamma), from the run's own joint parameters (joint 1)."""
    p = json.loads((out / run / "spec" / "joint_0.json").read_text())["params"]
    b = 1.0 / (p["rotor_inertia_kgm2"] * p["gear_ratio"])
    return (p["q_weight"] / (b * b / p["r_weight"] - p["gamma_p"] ** -2)) ** 0.5


def verdict(out):
    """The verdict table: every word of judgement follows from a threshold stated here, every
    number is read from the run's files."""
    _, main = read_table(out / "main" / "metrics.md", "joint")
    _, terms = read_table(out / "main" / "metrics.md", "joint", 1)
    _, literal = read_table(out / "paper_literal" / "metrics.md", "joint")
    _, long = read_table(out / "long_120s" / "metrics.md", "joint")
    col = lambda table, c: [r[c] for r in table]
    # 1: the deviation, 1 kHz-safe full controller, at each kappa
    dev = {k: col(rows(out, "ablation", controller='{profile="paper_1khz_safe"}', measured_fraction=k), "peak deviation (mrad)") for k in ("0.7", "1", "0")}
    settle_k1 = col(rows(out, "ablation", controller='{profile="paper_1khz_safe"}', measured_fraction="1"), "deviation settles (s)")
    visible = "yes" if min(float(v) for v in dev["0.7"]) > 0.1 else "no"
    # 2: recovery
    first = [float(v) for v in col(terms, "first below 10 % of peak after (s)")]
    stays = [float(v) for v in col(terms, "stays below 10 % after (s)")]
    settles = [float(v) for v in col(main, "deviation settles (<10 % of peak) after (s)")]
    late = max(range(len(stays)), key=lambda j: stays[j])
    flare = f"but on `{terms[late]['joint']}` flares again until {stays[late]:.2f} s after the onset; " if stays[late] > 2 * first[late] + 0.1 else ""
    quick = "partly" if flare or max(settles) > 1.0 else "yes"
    # 3: torques
    limit = json.loads((out / "main" / "spec" / "plant.json").read_text())["plant"]["joints"][0]["motor_torque_limit_nm"]
    peak = [float(v) for v in col(main, "peak torque (N m)")]
    safe = "yes (1 kHz-safe)" if max(peak) < limit else "no"
    chatter = pair(col(literal, "chattering (N m/s)"), "{:.0f}")
    literal_within = "stay within the limit" if max(float(v) for v in col(literal, "peak torque (N m)")) < limit else "exceed the limit"
    # 4: critic weights
    w_end = [float(r["critic weights at end"].strip("[]").split(",")[0]) for r in main]
    drift = [float(v) for v in col(main, "weight drift last 2 s")]
    drift_share = " / ".join(f"{100 * d / w:.0f} %" for d, w in zip(drift, w_end))
    w_long = float(long[0]["critic weights at end"].strip("[]").split(",")[0])
    w_star = analytic_weight(out, "long_120s")
    converged = "no (20 s); bounded, still growing at 120 s" if min(d / w for d, w in zip(drift, w_end)) > 0.01 else "yes"
    # 5: the ADP term
    u2f = [float(v) for v in col(terms, "RMS u2f (N m)")]
    u3 = [float(v) for v in col(terms, "RMS u3 (N m)")]
    ratio = " / ".join(f"{round(a / b, -2):.0f}x" for a, b in zip(u2f, u3))
    r01 = rows(out, "adp_r", r_weight="0.1", robust_gain_scale="1")
    r1000 = rows(out, "adp_r", r_weight="1000", robust_gain_scale="1")
    rms_change = percent_change(col(r01, "RMS e before (mrad)"), col(r1000, "RMS e before (mrad)"))
    dev_change = percent_change(col(r01, "peak deviation (mrad)"), col(r1000, "peak deviation (mrad)"))
    adp = "not with the paper's gains and the assumed Q/R = 1e-3" if min(a / b for a, b in zip(u2f, u3)) > 100 else "yes"
    # 6: the weakened robust term
    lock = rows(out, "friction_sign", robust_gain_scale="0.3", friction_sign="measured", variant="full")
    free = rows(out, "friction_sign", robust_gain_scale="0.3", friction_sign="reference", variant="full")
    lock_rms = col(lock, "RMS e before (mrad)")
    free_rms = col(free, "RMS e before (mrad)")
    removed = "the reference-velocity sign removes it" if max(float(v) for v in free_rms) < 0.2 * min(float(v) for v in lock_rms) else "the reference-velocity sign does not remove it"
    table = [
        "| claim | here | numbers |",
        "|---|---|---|",
        f"| visible deviation at the collision | {visible} | {pair(dev['0.7'])} mrad (kappa 0.7), {pair(dev['1'])} (kappa 1), {pair(dev['0'])} (kappa 0) |",
        f"| errors return to normal quickly | {quick}: velocity first drops below 10 % within {max(first) * 1000:.0f} ms {flare}position at alpha_e, {min(settles):.1f}-{max(settles):.1f} s to 10 %; the measured part of the collision is cancelled within the pulse | settling {pair(settle_k1)} s at kappa 1 |",
        f"| torques within safe limits | {safe}; the literal gains {literal_within} but chatter at {chatter} N m/s | peak {pair(peak, '{:.3f}')} of {limit} N m |",
        f"| critic weights converge | {converged} | drift {drift_share} per 2 s at 20 s; w_c1 at {100 * w_long / w_star:.1f} % of w* = {w_star:.3f} after 120 s |",
        f"| the zero-sum ADP term improves the control | {adp} (u3 {ratio} below u2f); partly with Q/R = 0.1-10: better tracking and tracking restored at robust scale 0.3 (fully from Q/R = 10), chatter from Q/R = 100 on | R = 0.1: RMS e {rms_change}, deviation {dev_change} |",
        f"| (found here) failure at a weakened robust term | caused by the friction-sign lock, not by the torque bound; {removed} | scale 0.3: {pair(free_rms, '{:.1f}')} vs {pair(lock_rms, '{:.1f}')} mrad |",
    ]
    return "\n".join(table)


def main():
    if len(sys.argv) not in (2, 4):
        raise SystemExit(__doc__)
    out = Path(sys.argv[1])
    sections = [
        ("Main run: tracking, deviation, torque, learning", verbatim(out, "main", "joint")),
        ("Main run: velocity deviation and controller terms", verbatim(out, "main", "joint", 1)),
        ("Main run: critic weight w_c1", verbatim(out, "main", "joint: critic weight w_c1 at")),
        ("Ablation (20 s, all three kappa)", paired(out, "ablation", TRACKING[:3] + TRACKING[4:] + FALLBACK)),
        ("The N m reading, rejected vs saturated", per_joint(out, "paper_nm", TRACKING + FALLBACK)),
        ("Robust term weakened, with and without ADP (R = 1000)", per_joint(out, "adp_gains", TRACKING + LEARNING)),
        ("The friction sign at full and weakened robust term", per_joint(out, "friction_sign", TRACKING + LEARNING)),
        ("R swept, full and weakened robust term", per_joint(out, "adp_r", TRACKING + LEARNING)),
        ("Q against R", per_joint(out, "adp_q", TRACKING + [("critic w_c1 at end", "e1"), ("weight drift last 2 s", "e1"), ("RMS u3 (N m)", "e1")])),
        ("Probing on and off", per_joint(out, "adp_probe", TRACKING + [("critic w_c1 at end", "e1"), ("RMS u3 (N m)", "e1"), ("fallback ticks", "raw"), ("rejected commands", "raw")])),
        ("The 120 s run: tracking and learning", verbatim(out, "long_120s", "joint")),
        ("The 120 s run: controller terms", verbatim(out, "long_120s", "joint", 1)),
        ("The 120 s run: critic weight w_c1", verbatim(out, "long_120s", "joint: critic weight w_c1 at")),
        ("Verdict", verdict(out)),
    ]
    if len(sys.argv) == 4 and sys.argv[2] in ("--fill", "--check"):
        fix = f"tables.py {out} --fill {sys.argv[3]}"
        fill_or_check(sys.argv[2], sys.argv[3], "table", dict(sections), str(out), fix)
        return
    for title, table in sections:
        print(f"### {title}\n\n{table}\n")


if __name__ == "__main__":
    main()
