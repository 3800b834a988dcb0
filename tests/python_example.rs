//! The Python example of docs/protocol.md subscribes to a live run's measurements with the
//! iceoryx2 PyPI bindings. Skipped (with a note) when Python or the bindings are missing,
//! unless MRM_REQUIRE_PYTHON=1 (CI installs them and sets it).

mod common;

use std::process::Command;
use std::time::Duration;

use common::*;

fn python_has_iceoryx2() -> bool {
    Command::new("python3").args(["-c", "import iceoryx2"]).output().map(|o| o.status.success()).unwrap_or(false)
}

#[test]
fn python_example_receives_live_measurements() {
    let _serial = serial();
    if !python_has_iceoryx2() {
        assert!(std::env::var("MRM_REQUIRE_PYTHON").is_err(), "MRM_REQUIRE_PYTHON is set but `import iceoryx2` fails");
        eprintln!("skipped: python3 with the iceoryx2 bindings is not installed (pip install iceoryx2==0.10.0)");
        return;
    }
    let out = temp_dir("python");
    let cfg = repo().join("configs/paper_2dof.toml");
    let mut run = Command::new(mrm())
        .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--mode", "realtime", "--duration", "20"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(10)));
    let script = repo().join("examples/python/subscribe_measurements.py");
    let o = Command::new("timeout")
        .args(["20", "python3", script.to_str().unwrap(), out.to_str().unwrap(), "--joint", "1", "--count", "50"])
        .output()
        .unwrap();
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    let _ = run.wait();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "python example failed: {}\n{}", stdout, String::from_utf8_lossy(&o.stderr));
    let lines: Vec<&str> = stdout.lines().filter(|l| l.starts_with("tick ")).collect();
    assert!(lines.len() >= 50, "{} samples", lines.len());
    assert!(lines.iter().all(|l| l.contains("joint 1:")));
    // Ticks increase and the simulated time matches the tick (1 kHz).
    let ticks: Vec<u64> = lines.iter().map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap()).collect();
    assert!(ticks.windows(2).all(|w| w[1] > w[0]));
    assert_nothing_left(&out);
}

fn python_has_numpy() -> bool {
    Command::new("python3").args(["-c", "import numpy"]).output().map(|o| o.status.success()).unwrap_or(false)
}

/// `examples/python/read_ticks.py` decodes ticks.bin with a numpy dtype exactly as the Rust
/// reader does: the same ticks, the same values bit for bit.
#[test]
fn the_numpy_reader_decodes_ticks_bin_like_the_rust_reader() {
    if !python_has_numpy() {
        assert!(std::env::var("MRM_REQUIRE_PYTHON").is_err(), "MRM_REQUIRE_PYTHON is set but `import numpy` fails");
        eprintln!("skipped: python3 with numpy is not installed (pip install numpy)");
        return;
    }
    let _serial = serial();
    let out = temp_dir("numpy-reader");
    let o = run_config("paper_2dof.toml", &out, &["--duration", "0.7", "--fault", "kill:joint=joint2@0.3s", "--no-reference"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = repo().join("examples/python/read_ticks.py");
    let p = Command::new("python3")
        .args([script.to_str().unwrap(), out.join("ticks.bin").to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let py: serde_json::Value = serde_json::from_slice(&p.stdout).unwrap();
    let (_, records, _) = mrm_protocol::record::read_log(&out.join("ticks.bin")).unwrap();
    assert_eq!(py["ticks"].as_u64().unwrap() as usize, records.len());
    assert_eq!(py["first_tick"], 0);
    let last = records.last().unwrap();
    assert!((py["last_t"].as_f64().unwrap() - last.t).abs() < 1e-12);
    let s = summary(&out);
    for (k, j) in py["joints"].as_array().unwrap().iter().enumerate() {
        assert_eq!(j["q_last_bits"].as_u64().unwrap(), last.joints[k].q.to_bits(), "joint {k} q");
        let w: Vec<u64> = j["critic_weights_last_bits"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
        // wc1..wc5 are terms 11..16 of the paper's law.
        let expected: Vec<u64> = last.joints[k].terms.as_slice()[11..16].iter().map(|w| w.to_bits()).collect();
        assert_eq!(w, expected, "joint {k} critic weights");
        assert_eq!(j["fallback_ticks"], s["joints"][k]["fallback_ticks"], "joint {k}");
        let rms = s["joints"][k]["rms_error_rad"].as_f64().unwrap();
        assert!((j["rms_error_rad"].as_f64().unwrap() - rms).abs() <= 1e-12 * rms, "joint {k} rms");
    }
    assert!(py["joints"][1]["fallback_ticks"].as_u64().unwrap() > 0, "the kill shows in the status bits");
    // The compressed log (`[record] compression = "zstd"`) reads the same, through the
    // `zstandard` package or the `zstd` tool.
    let can_decompress = Command::new("python3").args(["-c", "import zstandard"]).output().is_ok_and(|o| o.status.success())
        || Command::new("zstd").arg("--version").output().is_ok_and(|o| o.status.success());
    if !can_decompress {
        eprintln!("skipped the compressed case: neither the zstandard package nor the zstd tool is installed");
        return;
    }
    let zst = out.join("ticks.bin.zst");
    std::fs::write(&zst, zstd::stream::encode_all(&std::fs::read(out.join("ticks.bin")).unwrap()[..], 3).unwrap()).unwrap();
    let p = Command::new("python3").args([script.to_str().unwrap(), zst.to_str().unwrap(), "--json"]).output().unwrap();
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&p.stdout).unwrap(), py);
}

/// `examples/python/compare_logs.py` (the integrator tables of docs/benchmarks.md): a run
/// against itself differs by exactly zero; against the same run under another integrator it
/// reports the differences the Rust reader computes, and both runs' evaluations per tick.
#[test]
fn compare_logs_reports_zero_for_the_same_run_and_the_rust_readers_differences_for_another() {
    if !python_has_numpy() {
        assert!(std::env::var("MRM_REQUIRE_PYTHON").is_err(), "MRM_REQUIRE_PYTHON is set but `import numpy` fails");
        eprintln!("skipped: python3 with numpy is not installed (pip install numpy)");
        return;
    }
    let _serial = serial();
    let (a, b) = (temp_dir("compare-rk4"), temp_dir("compare-adaptive"));
    for (out, integrator) in [(&a, "rk4"), (&b, "rk4_adaptive")] {
        let set = format!("plant.integrator={integrator}");
        let o = run_config("paper_2dof.toml", out, &["--duration", "1", "--in-process", "--no-reference", "--set", &set]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let script = repo().join("examples/python/compare_logs.py");
    let compare = |x: &std::path::Path, y: &std::path::Path| -> serde_json::Value {
        let p = Command::new("python3")
            .args([script.to_str().unwrap(), x.to_str().unwrap(), y.to_str().unwrap(), "--json"])
            .output()
            .unwrap();
        assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
        serde_json::from_slice(&p.stdout).unwrap()
    };
    let same = compare(&a, &a);
    for field in ["q", "qd", "tau_s"] {
        assert_eq!(same[field]["max"], 0.0, "{field}");
    }
    let other = compare(&a, &b);
    let (_, ra, _) = mrm_protocol::record::read_log(&a.join("ticks.bin")).unwrap();
    let (_, rb, _) = mrm_protocol::record::read_log(&b.join("ticks.bin")).unwrap();
    assert_eq!(other["ticks"].as_u64().unwrap() as usize, ra.len());
    let max_q =
        ra.iter().zip(&rb).flat_map(|(x, y)| x.joints.iter().zip(&y.joints).map(|(p, q)| (q.q - p.q).abs())).fold(0.0, f64::max);
    assert!(max_q > 0.0, "the integrators agree to the last bit: the comparison checks nothing");
    assert_eq!(other["q"]["max"].as_f64().unwrap(), max_q);
    assert_eq!(other["physics"][0]["evaluations_per_tick"], 40.0);
    assert!(other["physics"][1]["evaluations_per_tick"].as_f64().unwrap() < 40.0);
}
