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
