//! The tables and figures of `mrm bench latency`: one markdown table of every cell beside its
//! bare transport, and the round-trip CDFs and percentiles against rate and joint count.

use std::path::{Path, PathBuf};

use mrm_protocol::config_text;
use mrm_protocol::latency::Percentiles;
use mrm_protocol::wait::WaitStrategy;

use super::{LatencyBenchReport, LatencyCell, Rate, SideStats};
use crate::plot::{self, Panel, Series};

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "-".into())
}

/// The report as markdown tables (round trip of the full system beside the bare transport,
/// then the hops, then the timestamping cost).
/// A side's realtime deadline misses with their fraction, `n/a` back-to-back.
fn misses(side: Option<&SideStats>) -> String {
    match side.and_then(|s| s.deadline_misses.zip(s.deadline_miss_fraction)) {
        Some((m, fr)) => format!("{m} ({:.3} %)", 100.0 * fr),
        None => "n/a".into(),
    }
}

pub fn latency_table(r: &LatencyBenchReport) -> String {
    let mut s = String::from(
        "| joints | rate | wait | p50 us | p90 us | p99 us | p99.9 us | p99.99 us | max us | deadline misses | bare p50 us | bare p99 us | p50 full/bare | tick jitter p99 us | CPU steal % |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in &r.cells {
        let f = c.full.as_ref();
        let b = c.bare.as_ref();
        let rt = |x: Option<&SideStats>, g: fn(&Percentiles) -> f64| opt(x.map(|s| g(&s.round_trip)), 1);
        let missed = misses(f);
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            c.joints,
            c.rate.label(),
            config_text(&c.wait),
            rt(f, |p| p.p50_us),
            rt(f, |p| p.p90_us),
            rt(f, |p| p.p99_us),
            rt(f, |p| p.p99_9_us),
            rt(f, |p| p.p99_99_us),
            rt(f, |p| p.max_us),
            if c.error.is_some() && f.is_none() { "failed".into() } else { missed },
            rt(b, |p| p.p50_us),
            rt(b, |p| p.p99_us),
            opt(c.p50_full_over_bare, 2),
            opt(f.and_then(|s| s.tick_jitter.map(|j| j.p99_us)), 1),
            opt(f.and_then(|s| s.cpu_steal_percent), 1),
        ));
    }
    s.push_str(
        "\nHops of the full system (p50 / p99, us):\n\n| joints | rate | wait | plant->agent | agent compute | agent->plant |\n|---|---|---|---|---|---|\n",
    );
    for c in &r.cells {
        if let Some(f) = &c.full {
            let h = |p: &Percentiles| format!("{:.1} / {:.1}", p.p50_us, p.p99_us);
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                c.joints,
                c.rate.label(),
                config_text(&c.wait),
                h(&f.plant_to_agent),
                h(&f.agent_compute),
                h(&f.agent_to_plant)
            ));
        }
    }
    if !r.timestamp_cost.is_empty() {
        s.push_str("\nCost of timestamping (lockstep back-to-back, full system, median ticks/s):\n\n| joints | wait | with | without | cost |\n|---|---|---|---|---|\n");
        for t in &r.timestamp_cost {
            s.push_str(&format!(
                "| {} | {} | {:.0} | {:.0} | {:+.1} % |\n",
                t.joints,
                config_text(&t.wait),
                t.with_timestamps_ticks_per_s,
                t.without_timestamps_ticks_per_s,
                t.cost_percent
            ));
        }
    }
    if r.cells.iter().any(|c| c.zenoh_bare.is_some()) {
        s.push_str("\nRemote joints over zenoh against the bare zenoh round trip to the same host daemon (us):\n\n| joints | rate | wait | full p50 | full p99 | bare zenoh p50 | bare zenoh p99 | p50 full/bare zenoh | deadline misses |\n|---|---|---|---|---|---|---|---|---|\n");
        for c in r.cells.iter().filter(|c| c.zenoh_bare.is_some()) {
            let f = c.full.as_ref();
            let z = c.zenoh_bare.as_ref();
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                c.joints,
                c.rate.label(),
                config_text(&c.wait),
                opt(f.map(|x| x.round_trip.p50_us), 1),
                opt(f.map(|x| x.round_trip.p99_us), 1),
                opt(z.map(|x| x.p50_us), 1),
                opt(z.map(|x| x.p99_us), 1),
                opt(c.p50_full_over_zenoh, 2),
                f.and_then(|x| x.deadline_miss_fraction).map(|m| format!("{:.3} %", 100.0 * m)).unwrap_or_else(|| "n/a".into()),
            ));
        }
    }
    if r.cells.iter().any(|c| c.module.is_some()) {
        s.push_str(&format!(
            "\nModule program `{}` on every joint beside the built-in module (round trip, us; agent compute p50, us):\n\n| joints | rate | wait | built-in p50 | module p50 | p50 module/built-in | built-in p99 | module p99 | built-in compute | module compute | built-in deadline misses | module deadline misses |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            r.module_command.join(" ")
        ));
        for c in r.cells.iter().filter(|c| c.module.is_some()) {
            let (f, m) = (c.full.as_ref(), c.module.as_ref());
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                c.joints,
                c.rate.label(),
                config_text(&c.wait),
                opt(f.map(|x| x.round_trip.p50_us), 1),
                opt(m.map(|x| x.round_trip.p50_us), 1),
                opt(c.p50_module_over_full, 2),
                opt(f.map(|x| x.round_trip.p99_us), 1),
                opt(m.map(|x| x.round_trip.p99_us), 1),
                opt(f.map(|x| x.agent_compute.p50_us), 1),
                opt(m.map(|x| x.agent_compute.p50_us), 1),
                misses(f),
                misses(m),
            ));
        }
    }
    for c in r.cells.iter().filter(|c| c.error.is_some()) {
        s.push_str(&format!(
            "\nnote: {} joints, {}, {}: {}\n",
            c.joints,
            c.rate.label(),
            config_text(&c.wait),
            c.error.as_deref().unwrap_or("")
        ));
    }
    s
}

/// The figures of a report: a CDF per cell (full and bare), and per wait strategy the round-trip
/// p50 and p99 against the rate and against the joint count.
pub fn plots(r: &LatencyBenchReport, dir: &Path) -> Result<Vec<PathBuf>, crate::plot::PlotError> {
    let cdf_dir = dir.join("cdf");
    std::fs::create_dir_all(&cdf_dir).map_err(|e| crate::plot::PlotError { path: cdf_dir.clone(), source: e.into() })?;
    let mut written = Vec::new();
    for c in &r.cells {
        let mut series = Vec::new();
        for (label, side) in [("full system", &c.full), ("bare transport", &c.bare)] {
            if let Some(s) = side {
                series.push(Series { label: label.into(), points: s.round_trip_cdf.iter().map(|p| (p[0], p[1])).collect() });
            }
        }
        if series.is_empty() {
            continue;
        }
        let marks: Vec<(f64, String)> = match c.rate {
            Rate::Hz(h) => vec![(1e6 / h, "control period".into())],
            Rate::BackToBack => vec![],
        };
        let path = dir.join("cdf").join(format!("{}j_{}_{}.png", c.joints, c.rate.slug(), config_text(&c.wait)));
        plot::cdf_figure(
            &path,
            &format!("Round trip, {} joints, {}, {}", c.joints, c.rate.label(), config_text(&c.wait)),
            "round trip (us)",
            &series,
            &marks,
        )?;
        written.push(path);
    }
    let mut waits: Vec<WaitStrategy> = Vec::new();
    for c in &r.cells {
        if !waits.contains(&c.wait) {
            waits.push(c.wait);
        }
    }
    let mut joints: Vec<usize> = r.cells.iter().map(|c| c.joints).collect();
    joints.dedup();
    let mut rates: Vec<Rate> = Vec::new();
    for c in &r.cells {
        if !rates.contains(&c.rate) {
            rates.push(c.rate);
        }
    }
    let value = |c: &LatencyCell, bare: bool, f: fn(&Percentiles) -> f64| {
        let side = if bare { &c.bare } else { &c.full };
        side.as_ref().map(|s| f(&s.round_trip))
    };
    for &w in &waits {
        let panels_vs = |series_of: &dyn Fn(f64) -> Vec<Series>| {
            vec![
                Panel { title: "round trip p50".into(), y_label: "us".into(), series: series_of(0.5) },
                Panel { title: "round trip p99".into(), y_label: "us".into(), series: series_of(0.99) },
            ]
        };
        let pick = |q: f64| -> fn(&Percentiles) -> f64 { if q < 0.9 { |p| p.p50_us } else { |p| p.p99_us } };
        // Against the rate (realtime cells).
        let by_rate = |q: f64| -> Vec<Series> {
            let mut out = Vec::new();
            for &n in &joints {
                for bare in [false, true] {
                    let points: Vec<(f64, f64)> = r
                        .cells
                        .iter()
                        .filter(|c| c.joints == n && c.wait == w)
                        .filter_map(|c| match c.rate {
                            Rate::Hz(h) => value(c, bare, pick(q)).map(|v| (h, v)),
                            Rate::BackToBack => None,
                        })
                        .collect();
                    if !points.is_empty() {
                        out.push(Series { label: format!("{n} joints{}", if bare { " (bare)" } else { "" }), points });
                    }
                }
            }
            out
        };
        let panels = panels_vs(&by_rate);
        if panels.iter().any(|p| !p.series.is_empty()) {
            let path = dir.join(format!("percentiles_vs_rate_{}.png", config_text(&w)));
            plot::log_log_figure(
                &path,
                &format!("Round trip against control rate ({})", config_text(&w)),
                "control rate (Hz)",
                &panels,
            )?;
            written.push(path);
        }
        // Against the joint count (every rate, back-to-back included).
        let by_joints = |q: f64| -> Vec<Series> {
            let mut out = Vec::new();
            for &rate in &rates {
                for bare in [false, true] {
                    let points: Vec<(f64, f64)> = r
                        .cells
                        .iter()
                        .filter(|c| c.rate == rate && c.wait == w)
                        .filter_map(|c| value(c, bare, pick(q)).map(|v| (c.joints as f64, v)))
                        .collect();
                    if !points.is_empty() {
                        out.push(Series { label: format!("{}{}", rate.label(), if bare { " (bare)" } else { "" }), points });
                    }
                }
            }
            out
        };
        let panels = panels_vs(&by_joints);
        if panels.iter().any(|p| !p.series.is_empty()) {
            let path = dir.join(format!("percentiles_vs_joints_{}.png", config_text(&w)));
            plot::log_log_figure(&path, &format!("Round trip against joint count ({})", config_text(&w)), "joints", &panels)?;
            written.push(path);
        }
    }
    Ok(written)
}
