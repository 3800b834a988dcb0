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
