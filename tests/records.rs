//! Runs of any length: memory that does not grow with the run, logs that stay readable when
//! their writer dies, and the export of a run for the field's viewers.

mod common;

use common::*;
use std::path::Path;

/// Runs `mrm args...` and returns whether it succeeded, its stderr and the peak resident set of
/// it and every process it waited for (wait4's rusage covers the whole tree), kB.
#[allow(clippy::zombie_processes)] // reaped by wait4, which also gives its rusage
fn run_measured(args: &[&str]) -> (bool, String, u64) {
    let child = std::process::Command::new(mrm())
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn mrm");
    let pid = child.id() as libc::pid_t;
    let mut stderr = child.stderr.expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut s);
        s
    });
    let mut status = 0;
    // SAFETY: wait4 on our own child, with valid out-pointers.
    let usage = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        assert_eq!(libc::wait4(pid, &mut status, 0, &mut usage), pid);
        usage
    };
    let ok = libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0;
    (ok, reader.join().unwrap(), usage.ru_maxrss as u64)
}

/// The peak RSS figures of a run: the supervisor's, the largest child's, and `mrm report`'s.
fn peaks(dir: &Path, seconds: &str) -> [u64; 3] {
    let cfg = repo().join("configs/six_dof.toml");
    let duration = format!("run.duration_s={seconds}");
    // A stall gives the run its fault metrics and its in-process reference run.
    let (ok, err, _) = run_measured(&[
        "run",
        cfg.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "-q",
        "--set",
        &duration,
        "--fault",
        "stall:joint=joint2@5s..6s",
    ]);
    assert!(ok, "{err}");
    let s = summary(dir);
    assert!(s["faults"][0]["peak_deviation_rad"].as_f64().is_some(), "the fault metrics ran against the reference");
    let r = &s["resources"];
    let (ok, err, report) = run_measured(&["report", dir.to_str().unwrap()]);
    assert!(ok, "{err}");
    [r["supervisor_peak_rss_kb"].as_u64().unwrap(), r["largest_child_peak_rss_kb"].as_u64().unwrap(), report]
}

/// Six times the run, the same memory: the summary, CSV, fault metrics, reference run and
/// report all stream the log. Before they did, the supervisor held the whole log (238 MB at
/// 60 s of six_dof). Each process's peak at 120 s simulated is within 20 % of its peak at 20 s.
#[test]
fn memory_does_not_grow_with_the_length_of_a_run() {
    let _serial = serial();
    let short_dir = temp_dir("rss-20s");
    let long_dir = temp_dir("rss-120s");
    let short = peaks(&short_dir, "20");
    let long = peaks(&long_dir, "120");
    for (what, (s, l)) in ["supervisor", "largest child (plant or agent)", "mrm report"].iter().zip(short.iter().zip(&long)) {
        assert!(*s > 0 && *l > 0, "{what}: no measurement");
        assert!((*l as f64) <= 1.2 * *s as f64, "{what}: peak RSS {l} kB at 120 s against {s} kB at 20 s");
    }
}

/// A time in [lo, hi) ms that differs from run to run (a "random tick"), printed for a rerun.
fn random_ms(lo: u64, hi: u64) -> u64 {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos() as u64;
    let ms = lo + nanos % (hi - lo);
    eprintln!("killing after {ms} ms");
    ms
}

/// Starts a 60 s distributed lockstep six_dof run into `dir` (with the `extra` arguments) and
/// returns once it has run for a random 0.2-1.5 s after all its processes were ready.
#[allow(clippy::zombie_processes)] // the callers wait for it
fn run_until_a_random_tick(dir: &Path, extra: &[&str]) -> std::process::Child {
    let cfg = repo().join("configs/six_dof.toml");
    let child = std::process::Command::new(mrm())
        .args(["run", cfg.to_str().unwrap(), "--out", dir.to_str().unwrap(), "-q", "--set", "run.duration_s=60"])
        .args(extra)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    assert!(wait_for_event(dir, "all_ready", std::time::Duration::from_secs(20)));
    std::thread::sleep(std::time::Duration::from_millis(random_ms(200, 1500)));
    child
}

/// `mrm export` and `mrm report` read a log cut short (plain or compressed) and say where it
/// ends and why; the CSV export has one row per joint of every complete record. Returns the
/// ticks the export found.
fn assert_readable_to_its_last_frame(dir: &Path) -> u64 {
    let log = mrm_protocol::layout::ticks_log(dir);
    let mut reader = mrm_protocol::record::LogReader::open(&log).expect("the log opens");
    let records: Vec<_> = reader.by_ref().map(|r| r.expect("every frame decodes")).collect();
    let truncated = reader.truncated();
    let note = reader.end_note().unwrap_or("the last frame is incomplete");
    assert!(!records.is_empty());
    assert!(records.iter().enumerate().all(|(k, r)| r.tick == k as u64), "every complete frame, in order");
    let csv = dir.join("cut.csv");
    let o = run(&["export", dir.to_str().unwrap(), "--format", "csv", "--out", csv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(said.contains(&format!("log: {} ticks", records.len())), "{said}");
    assert_eq!(said.contains(note), truncated, "{said}");
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
    assert_eq!(rows, records.len() * records[0].joints.len());
    let o = run(&["report", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(said.contains(&format!("log: {} ticks", records.len())), "{said}");
    assert_eq!(said.contains(note), truncated, "{said}");
    records.len() as u64
}

/// Every line of events.jsonl is a whole event (a crash of one process does not tear the
/// event log the supervisor writes).
fn assert_events_whole(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    text.lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("torn event line {l:?}: {e}"))).collect()
}

/// The plant SIGKILLed at a random tick: the supervisor says so (failed, exit 1), and the log
/// reads up to the last frame the plant completed.
#[test]
fn a_plant_killed_at_a_random_tick_leaves_a_log_readable_to_its_last_frame() {
    let _serial = serial();
    let dir = temp_dir("kill-plant");
    let mut child = run_until_a_random_tick(&dir, &[]);
    let plant = child_pid(&dir, "plant").expect("plant pid");
    unsafe { libc::kill(plant as i32, libc::SIGKILL) };
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1));
    let s = summary(&dir);
    assert_eq!(s["status"], "failed");
    assert!(s["error"].as_str().unwrap().contains("plant"), "{}", s["error"]);
    let ticks = assert_readable_to_its_last_frame(&dir);
    assert_eq!(s["ticks"].as_u64(), Some(ticks));
    assert_events_whole(&dir);
    assert_nothing_left(&dir);
}

/// The supervisor SIGKILLed mid-run: its children follow it, the stand-in summary says
/// `running` (the real one was never written), and the log reads up to its last frame.
#[test]
fn a_supervisor_killed_mid_run_leaves_a_stand_in_summary_and_a_readable_log() {
    let _serial = serial();
    let dir = temp_dir("kill-supervisor");
    let mut child = run_until_a_random_tick(&dir, &[]);
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    let _ = child.wait();
    // The plant and the agents die with their parent (PR_SET_PDEATHSIG).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    while !processes_mentioning(dir.to_str().unwrap()).is_empty() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert_eq!(summary(&dir)["status"], "running");
    assert_readable_to_its_last_frame(&dir);
    let o = run(&["report", dir.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("summary.json: running: the run did not finish"));
    assert_events_whole(&dir);
    // What the dead supervisor left in shared memory goes with the next `mrm clean`.
    let _ = run(&["clean"]);
    assert_nothing_left(&dir);
}

/// A disk that fills up mid-run (a 12 MiB tmpfs; the log needs 37 MB): the run goes on without
/// its log, the final records still fit (the space reserve), summary.json says disk_full, and
/// the log reads up to its last complete frame. Needs the right to mount (root); skipped with a
/// message otherwise.
#[test]
fn a_full_disk_leaves_a_log_readable_to_its_last_frame_and_a_summary_that_says_so() {
    let _serial = serial();
    let mount = temp_dir("full-disk");
    let ok = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=12m", "tmpfs", mount.to_str().unwrap()])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        eprintln!("skipped: cannot mount a small tmpfs here (needs root)");
        return;
    }
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(self.0).status();
        }
    }
    let _unmount = Unmount(&mount);
    let dir = mount.join("run");
    let o = run_config("six_dof.toml", &dir, &["--set", "run.duration_s=20"]);
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&dir);
    assert_eq!(s["status"], "disk_full");
    let error = s["error"].as_str().unwrap();
    assert!(error.contains("No space left on device") && error.contains("ticks.bin"), "{error}");
    let events = assert_events_whole(&dir);
    assert_eq!(events.last().unwrap()["kind"], "run_finished");
    assert!(!dir.join(".space_reserve").exists());
    // Read it where there is room: a copy of the run beside the full disk.
    let copy = temp_dir("full-disk-copy");
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        if e.path().is_file() {
            std::fs::copy(e.path(), copy.join(e.file_name())).unwrap();
        }
    }
    std::fs::create_dir_all(copy.join("spec")).unwrap();
    for e in std::fs::read_dir(dir.join("spec")).unwrap().flatten() {
        std::fs::copy(e.path(), copy.join("spec").join(e.file_name())).unwrap();
    }
    let ticks = assert_readable_to_its_last_frame(&copy);
    let o = run(&["report", copy.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("summary.json: disk_full"));
    assert!(ticks > 1000 && ticks < 20_000, "{ticks} ticks before the disk filled up");
    assert_eq!(s["ticks"].as_u64(), Some(ticks));
}

/// A compressed log of a plant SIGKILLed at a random tick ends in an unfinished zstd frame: it
/// reads to what reached the file (at least up to the last flush), every record in order, and
/// the readers say why it ends there.
#[test]
fn a_compressed_log_of_a_killed_plant_reads_to_its_last_flush() {
    let _serial = serial();
    let dir = temp_dir("kill-plant-zstd");
    let mut child = run_until_a_random_tick(&dir, &["--set", "record.compression=zstd"]);
    let plant = child_pid(&dir, "plant").expect("plant pid");
    unsafe { libc::kill(plant as i32, libc::SIGKILL) };
    assert_eq!(child.wait().unwrap().code(), Some(1));
    assert!(!dir.join("ticks.bin").exists() && dir.join("ticks.bin.zst").exists());
    let ticks = assert_readable_to_its_last_frame(&dir);
    let s = summary(&dir);
    assert_eq!(
        (s["status"].as_str(), s["ticks"].as_u64(), s["log_truncated"].as_bool()),
        (Some("failed"), Some(ticks), Some(true))
    );
    // The CSV written beside the run stops where the log does.
    let rows = std::fs::read_to_string(dir.join("ticks.csv")).unwrap().lines().count() - 1;
    assert_eq!(rows as u64, ticks * 6);
    assert_nothing_left(&dir);
}

/// `[record] compression = "zstd"`: the same run gives the same ticks (the stream decompresses
/// to the plain run's ticks.bin, byte for byte), the same ticks.csv, the same summary metrics
/// and fault metrics (its reference run is compressed too), and `mrm report` and `mrm export`
/// read it; the file is smaller.
#[test]
fn a_compressed_run_logs_exactly_the_ticks_of_a_plain_one() {
    let _serial = serial();
    let (plain, zst) = (temp_dir("plain"), temp_dir("zstd"));
    let args = ["--set", "run.duration_s=2", "--fault", "stall:joint=joint2@0.5s..0.8s"];
    let o = run_config("six_dof.toml", &plain, &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run_config(
        "six_dof.toml",
        &zst,
        &[&args[..], &["--set", "record.compression=zstd", "--set", "record.zstd_level=5"]].concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (dir, file) in [(&*zst, "ticks.bin"), (&zst.join("reference"), "ticks.bin")] {
        assert!(!dir.join(file).exists() && dir.join("ticks.bin.zst").exists(), "{}", dir.display());
    }
    let bin = std::fs::read(plain.join("ticks.bin")).unwrap();
    let compressed = std::fs::read(zst.join("ticks.bin.zst")).unwrap();
    assert!(zstd::stream::decode_all(&compressed[..]).unwrap() == bin, "the compressed stream is the plain log");
    assert!(compressed.len() < bin.len() * 9 / 10, "{} vs {} bytes", compressed.len(), bin.len());
    assert!(std::fs::read(plain.join("ticks.csv")).unwrap() == std::fs::read(zst.join("ticks.csv")).unwrap());
    let (a, b) = (summary(&plain), summary(&zst));
    assert_eq!(a["joints"], b["joints"]);
    for key in ["peak_deviation_rad", "fallback_ticks", "recovery_time_s"] {
        assert_eq!(a["faults"][0][key], b["faults"][0][key], "{key}");
    }
    assert!(b["faults"][0]["peak_deviation_rad"].as_f64().unwrap() > 0.0, "the reference run was read: {}", b["faults"]);
    let o = run(&["export", zst.to_str().unwrap(), "--format", "csv", "--out", zst.join("again.csv").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(zst.join("again.csv")).unwrap() == std::fs::read(zst.join("ticks.csv")).unwrap());
    for dir in [&plain, &zst] {
        let o = run(&["report", dir.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).contains("log: 2000 ticks"));
    }
    // metrics.md names its run in its first line; the tables below are the same.
    let tables =
        |dir: &Path| std::fs::read_to_string(dir.join("metrics.md")).unwrap().lines().skip(1).collect::<Vec<_>>().join("\n");
    assert!(tables(&plain) == tables(&zst), "metrics.md differs");
}

fn python_has_mcap() -> bool {
    std::process::Command::new("python3").args(["-c", "import mcap, numpy"]).output().map(|o| o.status.success()).unwrap_or(false)
}

/// `mrm export --format mcap` read back by the Python `mcap` package: every value of every
/// joint channel and of /plant equals ticks.bin (decoded with numpy), NaN as null, on a run
/// with dropped commands (NaN commands) and a stall (fallback). Skipped (with a note) without
/// the packages, unless MRM_REQUIRE_PYTHON=1.
#[test]
fn an_mcap_export_holds_every_value_of_the_log() {
    let _serial = serial();
    let dir = temp_dir("mcap");
    let o = run_config(
        "six_dof.toml",
        &dir,
        &["--set", "run.duration_s=2", "--fault", "drop:joint=joint3@0.5s..1s,p=0.5", "--no-reference"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&["export", dir.to_str().unwrap(), "--format", "mcap"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("ticks.mcap").exists() && !dir.join("ticks.mcap.tmp").exists());
    // The CSV export of the whole run is ticks.csv, byte for byte.
    let csv = dir.join("again.csv");
    let o = run(&["export", dir.to_str().unwrap(), "--format", "csv", "--out", csv.to_str().unwrap()]);
    assert!(o.status.success());
    assert!(std::fs::read(&csv).unwrap() == std::fs::read(dir.join("ticks.csv")).unwrap());
    // A cut: 0.5..0.502 s of two joints is 3 ticks x 2 rows.
    let o =
        run(&["export", dir.to_str().unwrap(), "--format", "csv", "--from", "0.5", "--to", "0.502", "--joints", "joint2,joint6"]);
    assert!(o.status.success());
    let cut = std::fs::read_to_string(dir.join("export.csv")).unwrap();
    let rows: Vec<&str> = cut.lines().skip(1).collect();
    assert_eq!(rows.len(), 6, "{cut}");
    assert!(rows[0].starts_with("500,0.5,1,joint2,") && rows[1].starts_with("500,0.5,5,joint6,"), "{cut}");
    let o = run(&["export", dir.to_str().unwrap(), "--format", "csv", "--joints", "elbow"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no joint named \"elbow\""));
    if !python_has_mcap() {
        assert!(std::env::var("MRM_REQUIRE_PYTHON").is_err(), "MRM_REQUIRE_PYTHON is set but `import mcap, numpy` fails");
        eprintln!("skipped the readback: python3 with the mcap and numpy packages is not installed (pip install mcap numpy)");
        return;
    }
    let script = repo().join("examples/python/read_mcap.py");
    let o = std::process::Command::new("python3").arg(script).arg(&*dir).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    for j in 1..=6 {
        assert!(out.contains(&format!("/joint/joint{j}: 2000 messages")), "{out}");
    }
    assert!(out.contains("/plant: 2000 messages") && out.contains("ok: "), "{out}");
}

/// `[record] csv`: after the run (the default) and beside it give the same file; `off` none.
#[test]
fn the_csv_written_after_the_run_is_the_csv_written_beside_it() {
    let _serial = serial();
    let dirs: Vec<_> = ["after", "beside", "off"].iter().map(|m| (m, temp_dir(&format!("csv-{m}")))).collect();
    for (mode, dir) in &dirs {
        let o = run_config("three_dof.toml", dir, &["--duration", "2", "--set", &format!("record.csv={mode}")]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let csv = |d: &std::path::Path| std::fs::read(d.join("ticks.csv")).ok();
    let after = csv(&dirs[0].1).expect("ticks.csv after the run");
    assert!(after.len() > 100_000);
    assert_eq!(Some(after), csv(&dirs[1].1), "after and beside write the same bytes");
    assert!(csv(&dirs[2].1).is_none(), "off writes none");
    let default = temp_dir("csv-default");
    assert!(run_config("three_dof.toml", &default, &["--duration", "2"]).status.success());
    assert_eq!(csv(&default), csv(&dirs[0].1), "the default is after");
}

/// `physics.steps_distribution`: every tick counted once, at its own number of integrator
/// steps; RK4 takes its `substeps` every tick, `rk4_adaptive` varies, and the distribution's
/// mean is the reported `steps_per_tick`.
#[test]
fn the_summary_counts_the_ticks_of_each_number_of_integrator_steps() {
    let dist = |integrator: &str| {
        let out = temp_dir(&format!("steps-{integrator}"));
        let o = run_config(
            "six_dof.toml",
            &out,
            &[
                "--in-process",
                "--duration",
                "3",
                "--no-csv",
                "--no-reference",
                "--set",
                &format!("plant.integrator={integrator}"),
            ],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let p = summary(&out)["physics"].clone();
        let d: Vec<(u64, u64)> = p["steps_distribution"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| (b["steps"].as_u64().unwrap(), b["ticks"].as_u64().unwrap()))
            .collect();
        (p, d)
    };
    // configs/six_dof.toml leaves `plant.substeps` at each integrator's documented default.
    let (p, d) = dist("rk4");
    assert_eq!(d, vec![(10, p["ticks"].as_u64().unwrap())]);
    let (p, d) = dist("rk4_adaptive");
    let ticks: u64 = d.iter().map(|b| b.1).sum();
    assert_eq!(ticks, p["ticks"].as_u64().unwrap());
    assert!(d.len() > 2 && d[0].0 == 1 && d.last().unwrap().0 == 5, "{d:?}");
    let mean = d.iter().map(|(s, t)| (s * t) as f64).sum::<f64>() / ticks as f64;
    assert!((mean - p["steps_per_tick"].as_f64().unwrap()).abs() < 1e-9, "{mean} vs {}", p["steps_per_tick"]);
}
