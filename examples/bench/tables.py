#!/usr/bin/env python3
"""The benchmark tables of docs/benchmarks.md, rendered from the JSON that `mrm bench` wrote
(committed under docs/bench/).

Usage: tables.py                          print every table
       tables.py --fill docs/benchmarks.md   replace the table after each `<!-- bench: NAME -->`
       tables.py --check docs/benchmarks.md  exit 1, naming each stale line, unless every
                                              marked table is the one the JSON gives

Each table's JSON and the command that wrote it are listed in TABLES below; the words of
judgement in the target tables ("yes", "no") follow from the thresholds written beside them.
After a new `mrm bench` run: write its JSON into docs/bench/, run --fill, reread the prose.
"""
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from marked_tables import fill_or_check  # noqa: E402

BENCH = Path(__file__).resolve().parents[2] / "docs" / "bench"


def load(name):
    return json.loads((BENCH / name).read_text())


def row(*cells):
    return "| " + " | ".join(str(c) for c in cells) + " |"


def header(*names):
    return [row(*names), "|" + "---|" * len(names)]


def in_process(report, cell):
    for robot, joints, m in report["in_process"]:
        if robot == cell["robot"] and joints == cell["joints"]:
            return m
    return None


def ticks(x):
    return f"{x:.0f}"


def physics(m):
    if not m or m.get("physics_us_mean") is None:
        return "-"
    return f"{m['physics_us_mean']:.1f} / {m['physics_us_p99']:.1f}"


def lockstep():
    """`mrm bench throughput --json docs/bench/throughput_lockstep.json` (defaults)."""
    r = load("throughput_lockstep.json")
    t = header("joints", "wait", "bare transport ticks/s", "full system ticks/s", "full/bare time per tick", "in-process ticks/s", "agent RSS / PSS (kB)")
    for c in r["cells"]:
        m = in_process(r, c)
        t.append(row(c["joints"], c["wait"], ticks(c["bare"]["ticks_per_s"]), ticks(c["full"]["ticks_per_s"]), f"{c['full_over_bare']:.2f}", ticks(m["ticks_per_s"]) if m else "-", f"{c['full']['agent_rss_kb']} / {c['full']['agent_pss_kb']}"))
    return t


def lockstep_targets():
    r = load("throughput_lockstep.json")
    cells = r["cells"]
    best = lambda n: max((c for c in cells if c["joints"] == n), key=lambda c: c["full"]["ticks_per_s"])
    def rate(n, target):
        b = best(n)
        others = ", ".join(f"{c['full']['ticks_per_s'] / 1e3:.0f}k ({c['wait']})" for c in cells if c["joints"] == n and c is not b)
        met = "yes" if b["full"]["ticks_per_s"] >= target else "**no**"
        return row(f"n = {n} >= {target // 1000}k ticks/s", f"{b['full']['ticks_per_s'] / 1e3:.0f}k ({b['wait']}); {others}", f"{met} ({b['wait']})")
    spinning = [c for c in cells if c["wait"] != "block"]
    ratio_ok = sorted({c["joints"] for c in spinning if min(d["full_over_bare"] for d in spinning if d["joints"] == c["joints"]) <= 1.5})
    ratio_bad = sorted({c["joints"] for c in spinning} - set(ratio_ok))
    ratios = "; ".join(f"n = {n}: " + " / ".join(f"{c['full_over_bare']:.2f} ({c['wait']})" for c in spinning if c["joints"] == n) for n in sorted({c["joints"] for c in spinning}))
    rss = [c["full"]["agent_rss_kb"] for c in cells]
    pss = [c["full"]["agent_pss_kb"] for c in cells]
    t = header("target", "measured", "met")
    t.append(rate(2, 100000))
    t.append(rate(6, 50000))
    t.append(row("full time per tick <= 1.5x the bare transport's (yield or spin_then_block)", ratios, ("yes for n = " + ", ".join(map(str, ratio_ok)) if ratio_ok else "no") + ("; no for n = " + ", ".join(map(str, ratio_bad)) if ratio_bad else "")))
    t.append(row("RSS per agent <= 8 MB", f"{min(rss) / 1e3:.1f}-{max(rss) / 1e3:.1f} MB (PSS {min(pss) / 1e3:.1f}-{max(pss) / 1e3:.1f} MB)", "yes" if max(rss) <= 8000 else "**no**"))
    return t


def exponent(points):
    """The least-squares slope of log y against log x (as `mrm bench throughput --plot`)."""
    logs = [(math.log(x), math.log(y)) for x, y in points if x > 0 and y > 0]
    mx = sum(p[0] for p in logs) / len(logs)
    my = sum(p[1] for p in logs) / len(logs)
    return sum((p[0] - mx) * (p[1] - my) for p in logs) / sum((p[0] - mx) ** 2 for p in logs)


def size():
    """`mrm bench throughput --joints 2,6,12,24,48 --wait yield --ticks 5000 --repeats 3
    --plot docs/figures/cost_vs_size.png --json docs/bench/cost_vs_size.json`."""
    r = load("cost_vs_size.json")
    t = header("joints", "in-process ticks/s", "distributed ticks/s (yield)", "bare transport ticks/s", "full/bare", "physics us/tick mean / p99")
    for c in r["cells"]:
        m = in_process(r, c)
        t.append(row(c["joints"], ticks(m["ticks_per_s"]), ticks(c["full"]["ticks_per_s"]), ticks(c["bare"]["ticks_per_s"]), f"{c['full_over_bare']:.2f}", physics(m)))
    return t


def size_exponents():
    r = load("cost_vs_size.json")
    series = [
        ("in-process ticks/s", [(m[1], m[2]["ticks_per_s"]) for m in r["in_process"]]),
        ("distributed ticks/s (yield)", [(c["joints"], c["full"]["ticks_per_s"]) for c in r["cells"]]),
        ("bare transport ticks/s", [(c["joints"], c["bare"]["ticks_per_s"]) for c in r["cells"]]),
        ("physics us per tick", [(m[1], m[2]["physics_us_mean"]) for m in r["in_process"]]),
    ]
    t = header("series", "fitted exponent of n")
    t += [row(name, f"{exponent(points):.2f}") for name, points in series]
    return t


def integrator_name(robot):
    return "rk4 x10" if robot.endswith("plant.integrator=rk4") else "**rk4_adaptive** (default)"


def config_cells(report):
    """The cells of the real configurations (not the synthetic chain), each with its
    in-process measurement."""
    return [(c, in_process(report, c)) for c in report["cells"] if c["robot"] != "synthetic"]


def integrators():
    """`mrm bench throughput --joints 6 --config configs/six_dof.toml --config configs/paper_2dof.toml
    --variant plant.integrator=rk4 --wait yield --ticks 10000 --repeats 3
    --json docs/bench/throughput_integrators.json`."""
    t = header("config", "integrator", "distributed ticks/s", "bare ticks/s", "full/bare", "in-process ticks/s", "physics us/tick mean / p99", "evaluations/tick")
    for c, m in config_cells(load("throughput_integrators.json")):
        t.append(row(c["robot"].split()[0], integrator_name(c["robot"]), ticks(c["full"]["ticks_per_s"]), ticks(c["bare"]["ticks_per_s"]), f"{c['full_over_bare']:.2f}", ticks(m["ticks_per_s"]), physics(m), f"{c['full']['evaluations_per_tick']:.1f}"))
    return t


def integrator_split():
    """Where a distributed tick goes beyond the bare transport's: the plant's physics (its mean
    wall time per tick in the distributed run), the controllers and the run loop (the in-process
    tick minus its physics), and the coordination left over (processes, shared memory, waits)."""
    t = header("config", "integrator", "distributed us/tick", "bare us/tick", "gap us", "physics us", "controllers + loop us", "coordination us")
    for c, m in config_cells(load("throughput_integrators.json")):
        full, bare = 1e6 / c["full"]["ticks_per_s"], 1e6 / c["bare"]["ticks_per_s"]
        phys = c["full"]["physics_us_mean"]
        ctrl = 1e6 / m["ticks_per_s"] - m["physics_us_mean"]
        t.append(row(c["robot"].split()[0], integrator_name(c["robot"]), us(full), us(bare), us(full - bare), us(phys), us(ctrl), us(full - bare - phys - ctrl)))
    return t


def integrator_targets():
    r = load("throughput_integrators.json")
    cell = lambda robot: next(c for c in r["cells"] if c["robot"] == robot)
    six, six_ref = cell("six_dof"), cell("six_dof plant.integrator=rk4")
    two = cell("paper_2dof")
    ip = lambda c: in_process(r, c)["ticks_per_s"]
    dist = lambda c: c["full"]["ticks_per_s"]
    yes = lambda ok: "yes" if ok else "**no**"
    t = header("target", "measured (the default, rk4_adaptive)", "met")
    t.append(row("six_dof distributed >= 2.5x rk4 x10's rate", f"{dist(six) / 1e3:.1f}k against {dist(six_ref) / 1e3:.1f}k: {dist(six) / dist(six_ref):.2f}x", yes(dist(six) >= 2.5 * dist(six_ref))))
    t.append(row("six_dof in process >= 4x rk4 x10's rate", f"{ip(six) / 1e3:.1f}k against {ip(six_ref) / 1e3:.1f}k: {ip(six) / ip(six_ref):.2f}x", yes(ip(six) >= 4 * ip(six_ref))))
    t.append(row("six_dof distributed >= 35k ticks/s", f"{dist(six) / 1e3:.1f}k", yes(dist(six) >= 35000)))
    t.append(row("six_dof in process >= 90k ticks/s", f"{ip(six) / 1e3:.1f}k", yes(ip(six) >= 90000)))
    t.append(row("paper_2dof distributed >= 100k ticks/s", f"{dist(two) / 1e3:.1f}k", yes(dist(two) >= 100000)))
    return t


def rate_name(rate):
    return "back-to-back" if rate == "back_to_back" else f"{rate['hz']:.0f} Hz"


def us(x):
    return f"{x:.1f}"


def latency_grid():
    """`mrm bench latency --out runs/bench-latency --json docs/bench/latency_grid.json` (the
    default grid: joints 1, 2, 6, 12 x 500 Hz to 4 kHz and back-to-back x three waits)."""
    r = load("latency_grid.json")
    t = header("joints", "rate", "wait", "p50", "p99", "p99.9", "max", "misses", "bare p50", "p50 full/bare", "jitter p99", "steal %")
    for c in r["cells"]:
        f, b = c["full"], c["bare"]
        if c.get("error"):
            t.append(row(c["joints"], rate_name(c["rate"]), c["wait"], "failed: " + c["error"], *["-"] * 8))
            continue
        rt = f["round_trip"]
        misses = "n/a" if c["rate"] == "back_to_back" else ("0" if f["deadline_misses"] == 0 else f"{100 * f['deadline_miss_fraction']:.3f} %")
        jitter = "-" if c["rate"] == "back_to_back" else us(f["tick_jitter"]["p99_us"])
        t.append(row(c["joints"], rate_name(c["rate"]), c["wait"], us(rt["p50_us"]), us(rt["p99_us"]), us(rt["p99_9_us"]), us(rt["max_us"]), misses, us(b["round_trip"]["p50_us"]), f"{c['p50_full_over_bare']:.2f}", jitter, f"{f['cpu_steal_percent']:.1f}"))
    return t


def latency_hops():
    """The hops of the 6-joint 1 kHz cells of the grid, p50 / p99 us."""
    r = load("latency_grid.json")
    t = header("wait", "plant->agent", "agent compute", "agent->plant", "round trip")
    for c in r["cells"]:
        if c["joints"] == 6 and c["rate"] != "back_to_back" and c["rate"]["hz"] == 1000 and not c.get("error"):
            f = c["full"]
            t.append(row(c["wait"], *(f"{us(f[h]['p50_us'])} / {us(f[h]['p99_us'])}" for h in ("plant_to_agent", "agent_compute", "agent_to_plant", "round_trip"))))
    return t


def latency_targets():
    r = load("latency_grid.json")
    cells = [c for c in r["cells"] if not c.get("error")]
    over = [c for c in cells if c["p50_full_over_bare"] > 1.3]
    listed = ", ".join(f"{c['joints']} j {rate_name(c['rate'])} {c['wait']} {c['p50_full_over_bare']:.2f}" for c in over)
    costs = r["timestamp_cost"]
    t = header("target", "measured", "met")
    t.append(row("p50 within 1.3x of the bare transport, every cell", f"{len(cells) - len(over)} of {len(r['cells'])} cells" + (f"; over: {listed}" if over else ""), "yes" if not over and len(cells) == len(r["cells"]) else "**no**"))
    t.append(row("timestamping costs < 5 % throughput", ", ".join(f"{c['cost_percent']:+.1f} % ({c['joints']} j)" for c in costs), "yes" if all(c["cost_percent"] < 5 for c in costs) else "**no**: " + ", ".join(f"{c['joints']} j" for c in costs if c["cost_percent"] >= 5)))
    return t


TABLES = {
    "lockstep": lockstep,
    "lockstep targets": lockstep_targets,
    "size": size,
    "size exponents": size_exponents,
    "integrators": integrators,
    "integrator split": integrator_split,
    "integrator targets": integrator_targets,
    "latency grid": latency_grid,
    "latency hops": latency_hops,
    "latency targets": latency_targets,
}


def main(argv):
    if len(argv) == 1:
        for name, render in TABLES.items():
            print(f"### {name}\n\n" + "\n".join(render()) + "\n")
        return
    if len(argv) != 3 or argv[1] not in ("--fill", "--check"):
        raise SystemExit(__doc__)
    tables = {name: "\n".join(render()) for name, render in TABLES.items()}
    fill_or_check(argv[1], argv[2], "bench", tables, "docs/bench/", f"{argv[0]} --fill {argv[2]}")


if __name__ == "__main__":
    main(sys.argv)
