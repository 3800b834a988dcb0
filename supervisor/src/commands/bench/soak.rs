//! `mrm bench soak`: one long run, the way hardware people test, with its memory sampled from
//! `/proc` while it runs.
//!
//! Writes into OUT: `run/` (the run), `rss.csv` (per sample: wall time, s; resident set of the
//! supervisor, the plant, the largest agent and all processes of the run, kB), `rss.png` (the
//! same over time) and `soak.md`, which it also prints: the run's deadline misses, round trip
//! (p50 to p99.99 and max) and tick jitter per interval of `--interval` seconds (realtime), the
//! peak and the drift of each process's memory, and whether every planned tick is in the log.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mrm_protocol::RunMode;

use super::BenchError;
use crate::plot::{self, Marks, Panel, Series};

/// What to run.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// The configuration.
    pub config: PathBuf,
    /// Lockstep or realtime.
    pub mode: RunMode,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Latency interval, s (realtime).
    pub interval_s: f64,
    /// Memory sample period, s.
    pub sample_s: f64,
    /// Skip ticks.csv (an hour of six_dof is 20 GB of CSV).
    pub no_csv: bool,
    /// Serve the run live on this address with a client attached for the whole soak.
    pub view: Option<std::net::SocketAddr>,
    /// Output directory.
    pub out: PathBuf,
}

/// One column of [`Sample`].
type Field = fn(&Sample) -> u64;

/// One memory sample, kB.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    wall_s: f64,
    supervisor_kb: u64,
    plant_kb: u64,
    largest_agent_kb: u64,
    total_kb: u64,
}

/// The pids of `root` and its descendants, with their command lines.
fn process_tree(root: u32) -> Vec<(u32, String)> {
    let mut parent = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else { return vec![] };
    for e in dir.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else { continue };
        // The fields after the command name (which may hold spaces) in parentheses.
        let Some(rest) = stat.rfind(')').map(|i| &stat[i + 2..]) else { continue };
        let ppid: u32 = rest.split_whitespace().nth(1).and_then(|p| p.parse().ok()).unwrap_or(0);
        parent.push((pid, ppid));
    }
    let mut tree = vec![root];
    let mut grew = true;
    while grew {
        grew = false;
        for &(pid, ppid) in &parent {
            if tree.contains(&ppid) && !tree.contains(&pid) {
                tree.push(pid);
                grew = true;
            }
        }
    }
    tree.into_iter()
        .map(|pid| {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            (pid, String::from_utf8_lossy(&cmd).replace('\0', " "))
        })
        .collect()
}

fn sample(root: u32, wall_s: f64) -> Sample {
    let mut s = Sample { wall_s, ..Default::default() };
    for (pid, cmd) in process_tree(root) {
        let Some((rss, _)) = crate::run::memory_kb(pid) else { continue };
        s.total_kb += rss;
        if pid == root {
            s.supervisor_kb = rss;
        } else if cmd.contains("plant.json") {
            s.plant_kb = rss;
        } else if cmd.contains("joint_") {
            s.largest_agent_kb = s.largest_agent_kb.max(rss);
        }
    }
    s
}

/// Runs the soak and writes its files; returns `soak.md`.
pub fn soak(opts: &SoakOptions) -> Result<String, BenchError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| BenchError::Io { path, source }
    };
    std::fs::create_dir_all(&opts.out).map_err(io(&opts.out))?;
    let run_dir = opts.out.join("run");
    let exe = std::env::current_exe().map_err(io(Path::new("mrm")))?;
    let mode = match opts.mode {
        RunMode::Lockstep => "lockstep",
        RunMode::Realtime => "realtime",
    };
    let mut cmd = std::process::Command::new(exe);
    cmd.arg("run")
        .arg(&opts.config)
        .arg("--out")
        .arg(&run_dir)
        .args(["-q", "--mode", mode, "--duration", &opts.duration_s.to_string()])
        .args(["--set", &format!("runtime.latency_interval_s={}", opts.interval_s)])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    if opts.no_csv {
        cmd.arg("--no-csv");
    }
    if let Some(addr) = opts.view {
        cmd.args(["--view", &addr.to_string()]);
    }
    let mut child = cmd.spawn().map_err(io(&run_dir))?;
    let client = opts.view.map(|addr| crate::viewer::client::ViewClient::start(&format!("ws://{addr}"), Duration::from_secs(30)));
    let root = child.id();
    let started = Instant::now();
    let mut samples = Vec::new();
    let period = Duration::from_secs_f64(opts.sample_s.max(0.05));
    let mut next = started;
    let status = loop {
        if let Some(status) = child.try_wait().map_err(io(&run_dir))? {
            break status;
        }
        if Instant::now() >= next {
            samples.push(sample(root, started.elapsed().as_secs_f64()));
            next += period;
            if samples.len().is_multiple_of(60) {
                eprintln!("soak: {:.0} s wall, {} samples", started.elapsed().as_secs_f64(), samples.len());
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
    }
    let viewer = client.map(crate::viewer::client::ViewClient::finish);
    // rss.csv and rss.png.
    let csv_path = opts.out.join("rss.csv");
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&csv_path).map_err(io(&csv_path))?);
    writeln!(csv, "wall_s,supervisor_kb,plant_kb,largest_agent_kb,total_kb").map_err(io(&csv_path))?;
    for s in &samples {
        writeln!(csv, "{:.3},{},{},{},{}", s.wall_s, s.supervisor_kb, s.plant_kb, s.largest_agent_kb, s.total_kb)
            .map_err(io(&csv_path))?;
    }
    csv.flush().map_err(io(&csv_path))?;
    let series = |label: &str, f: fn(&Sample) -> u64| Series {
        label: label.into(),
        points: samples.iter().map(|s| (s.wall_s, f(s) as f64 / 1024.0)).collect(),
    };
    plot::figure(
        &opts.out.join("rss.png"),
        &format!("resident memory over a {} s {mode} run of {}", opts.duration_s, opts.config.display()),
        "wall time (s)",
        &[Panel {
            title: "VmRSS per process, sampled from /proc".into(),
            y_label: "resident set (MiB)".into(),
            series: vec![
                series("supervisor", |s| s.supervisor_kb),
                series("plant", |s| s.plant_kb),
                series("largest agent", |s| s.largest_agent_kb),
            ],
        }],
        &Marks::default(),
    )?;
    let mut md = soak_table(opts, &run_dir, &samples, status.code(), &stderr);
    if let Some(v) = viewer {
        md.push_str(&format!(
            "\nLive view ({}): a client attached to every channel {}, {} messages, {:.1} MB received.\n",
            opts.view.map(|a| a.to_string()).unwrap_or_default(),
            if v.connected { "for the whole run" } else { "COULD NOT CONNECT" },
            v.messages,
            v.bytes as f64 / 1e6
        ));
    }
    let md_path = opts.out.join("soak.md");
    std::fs::write(&md_path, &md).map_err(io(&md_path))?;
    Ok(md)
}

fn soak_table(opts: &SoakOptions, run_dir: &Path, samples: &[Sample], code: Option<i32>, stderr: &str) -> String {
    let mut md = format!(
        "# Soak: {} s {} run of {}\n\nrun: {} (exit {})\n\n",
        opts.duration_s,
        match opts.mode {
            RunMode::Lockstep => "lockstep",
            RunMode::Realtime => "realtime",
        },
        opts.config.display(),
        run_dir.display(),
        code.map_or("signal".to_string(), |c| c.to_string())
    );
    if code != Some(0) {
        md.push_str(&format!("The run did not complete:\n\n```\n{}\n```\n\n", stderr.trim()));
    }
    let summary = crate::run::summary::Summary::read(run_dir).ok();
    // Every planned tick logged, in order.
    let (mut logged, mut in_order) = (0u64, true);
    if let Ok(reader) = mrm_protocol::record::LogReader::open(&mrm_protocol::layout::ticks_log(run_dir)) {
        for rec in reader.map_while(Result::ok) {
            in_order &= rec.tick == logged;
            logged += 1;
        }
    }
    let planned = summary.as_ref().map_or(0, |s| s.ticks_planned);
    md.push_str(&format!(
        "Ticks logged: {logged} of {planned} planned, {}: {}.\n\n",
        if in_order { "consecutive" } else { "NOT consecutive" },
        if logged == planned && in_order { "every tick was logged" } else { "TICKS MISSING" }
    ));
    if let Some(latency) = crate::run::read_latency(run_dir).filter(|l| !l.intervals.is_empty()) {
        let joints = latency.joints.max(1) as f64;
        md.push_str("| window (s) | deadline misses | miss % | round trip p50 / p99 / p99.9 / p99.99 / max (us) | tick jitter p99 / max (us) |\n|---|---|---|---|---|\n");
        let period = 1.0 / latency.control_rate_hz.max(1e-9);
        for i in &latency.intervals {
            let ticks = (i.end_tick - i.start_tick).max(1) as f64;
            let rt = &i.round_trip;
            md.push_str(&format!(
                "| {:.0}-{:.0} | {} | {:.3} | {:.0} / {:.0} / {:.0} / {:.0} / {:.0} | {:.0} / {:.0} |\n",
                i.start_tick as f64 * period,
                i.end_tick as f64 * period,
                i.deadline_misses,
                100.0 * i.deadline_misses as f64 / (ticks * joints),
                rt.p50_us,
                rt.p99_us,
                rt.p99_9_us,
                rt.p99_99_us,
                rt.max_us,
                i.tick_jitter.p99_us,
                i.tick_jitter.max_us
            ));
        }
        md.push('\n');
    }
    if !samples.is_empty() {
        let peak = |f: fn(&Sample) -> u64| samples.iter().map(f).max().unwrap_or(0) as f64 / 1024.0;
        // Drift: the median of the last tenth of the samples against that of the second tenth
        // (after start-up).
        let tenth = (samples.len() / 10).max(1);
        let median = |part: &[Sample], f: fn(&Sample) -> u64| {
            let mut v: Vec<u64> = part.iter().map(f).collect();
            v.sort_unstable();
            v.get(v.len() / 2).copied().unwrap_or(0) as f64 / 1024.0
        };
        let early = &samples[tenth.min(samples.len() - 1)..(2 * tenth).min(samples.len())];
        let late = &samples[samples.len().saturating_sub(tenth)..];
        md.push_str("| process | peak RSS (MiB) | median RSS, 2nd tenth of the run (MiB) | median RSS, last tenth (MiB) |\n|---|---|---|---|\n");
        let rows: [(&str, Field); 4] = [
            ("supervisor", |s| s.supervisor_kb),
            ("plant", |s| s.plant_kb),
            ("largest agent", |s| s.largest_agent_kb),
            ("all processes", |s| s.total_kb),
        ];
        for (name, f) in rows {
            md.push_str(&format!("| {name} | {:.1} | {:.1} | {:.1} |\n", peak(f), median(early, f), median(late, f)));
        }
        md.push_str(&format!("\n{} samples every {} s; `rss.csv`, `rss.png`.\n", samples.len(), opts.sample_s));
    }
    if let Some(r) = summary.as_ref().and_then(|s| s.resources.as_ref()) {
        md.push_str(&format!(
            "\nsummary.json: supervisor peak {:.1} MiB, largest child peak {:.1} MiB, post-processing {:.2} s ({:.1} % of the wall time).\n",
            r.supervisor_peak_rss_kb as f64 / 1024.0,
            r.largest_child_peak_rss_kb as f64 / 1024.0,
            r.post_processing_s,
            100.0 * r.post_processing_fraction
        ));
    }
    md
}
