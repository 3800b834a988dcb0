//! The paper's Section 4 experiment end to end: `configs/paper_2dof.toml` as separate
//! processes, `mrm report` writes the figures and metrics, and the qualitative claims hold with
//! margins taken from the measured values in `docs/reproduction.md`; `mrm sweep` over the two
//! profiles shows the chattering of the paper-literal gains at 1 kHz.

mod common;

use common::*;
use serde_json::Value;

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

const PNG_MAGIC: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

/// The whole 20 s experiment (0.7 s of wall time: no need to shorten it), distributed.
#[test]
fn the_collision_experiment_runs_distributed_and_its_figures_and_claims_hold() {
    let _serial = serial();
    let out = temp_dir("repro");
    let o = run_config("paper_2dof.toml", &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["distributed"], true, "the experiment must run as separate processes");
    assert_eq!(s["ticks"], 20000);
    assert!(out.join("collision_free/ticks.bin").exists(), "the collision-free reference run is missing");
    assert_nothing_left(&out);

    let r = run(&["report", out.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for fig in [
        "fig1a_position_error.png",
        "fig1b_velocity_error.png",
        "fig2a_control_torque.png",
        "fig2b_critic_weights.png",
        "hji_residual.png",
        "deviation.png",
        "controller_terms.png",
    ] {
        let bytes = std::fs::read(out.join(fig)).unwrap_or_else(|e| panic!("{fig}: {e}"));
        assert!(bytes.len() > 20_000 && bytes[..8] == PNG_MAGIC, "{fig} is not a plotted PNG ({} bytes)", bytes.len());
    }
    let metrics_md = std::fs::read_to_string(out.join("metrics.md")).unwrap();
    assert!(metrics_md.contains("Collision at t = 10 s") && metrics_md.contains("| joint1 |"), "{metrics_md}");

    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(f(&m["collision_s"]), 10.0);
    let limit = 0.5; // motor_torque_limit_nm of the paper module
    for (j, joint) in m["joints"].as_array().unwrap().iter().enumerate() {
        let name = joint["name"].as_str().unwrap();
        // A visible deviation at the collision: measured 2.77 / 0.95 mrad (kappa = 0.7); the
        // encoder-free sensors resolve far below 0.1 mrad, so 0.2 mrad is "visible" with 4x margin.
        let peak = f(&joint["peak_collision_deviation_rad"]);
        assert!(peak > 0.2e-3, "{name}: collision deviation {peak} rad is not visible");
        // ... that decays: measured 4.4 / 4.9 s to stay below 10 % of the peak; the run leaves 10 s.
        let settle = joint["deviation_settling_time_s"].as_f64();
        assert!(settle.is_some_and(|t| t < 8.0), "{name}: deviation does not decay within the run ({settle:?})");
        // Safe torques: measured peaks 0.168 / 0.146 N m against the 0.5 N m limit, never saturated.
        let peak_torque = f(&joint["peak_torque_nm"]);
        assert!(peak_torque < 0.6 * limit, "{name}: peak torque {peak_torque} N m");
        assert_eq!(s["joints"][j]["saturated_ticks"], 0, "{name} saturated");
        // Weights finite, learning, settling: measured end weights ~2e-4 and a drift over the
        // last 2 s of 3.7e-5 / 3.0e-5 (15 % of the weight); 1e-4 allows 2.7x.
        let w: Vec<f64> = joint["critic_weights_end"].as_array().unwrap().iter().map(f).collect();
        assert!(w.iter().all(|x| x.is_finite()), "{name}: {w:?}");
        assert!(w[0].abs() > 1e-5, "{name}: the critic learned nothing: {w:?}");
        let drift = f(&joint["critic_weight_drift_last_2s"]);
        assert!(drift < 1e-4, "{name}: weights still moving by {drift} over the last 2 s");
        assert!(f(&joint["hji_rms_last_s"]).is_finite());
    }
}

/// The 1 kHz-safe profile's chattering index is far below the paper-literal one (measured
/// 0.36 vs 276 N m/s on joint 1 over 20 s; here over 3 s, asserted with a 50x margin), and the
/// sweep writes its table in three forms with one row per cell and joint.
#[test]
fn sweep_over_the_profiles_shows_the_paper_literal_gains_chatter_at_1khz() {
    let _serial = serial();
    let out_scratch = temp_dir("sweep");
    let out = out_scratch.join("s");
    let cfg = repo().join("configs/paper_2dof.toml");
    let o = run(&[
        "sweep",
        cfg.to_str().unwrap(),
        "--set",
        "joint.controller.profile=paper,paper_1khz_safe",
        "--duration",
        "3",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let cells = report["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 2);
    let chattering = |cell: &Value, j: usize| f(&cell["joints"][j]["chattering_index_nm_per_s"]);
    for c in cells {
        assert_eq!(c["status"], "completed");
        let index = c["index"].as_u64().unwrap();
        let cfg_text = std::fs::read_to_string(out.join(format!("cell-{index:03}/config.toml")));
        assert!(cfg_text.unwrap().contains(&format!("profile = \"{}\"", c["settings"][0][1].as_str().unwrap())));
        // Each cell is a distributed run with its own summary.
        let s = summary(&out.join(format!("cell-{index:03}/run")));
        assert_eq!(s["distributed"], true);
        assert_eq!(f(&s["sim_duration_s"]), 3.0);
    }
    assert_eq!(cells[0]["settings"][0][1], "paper");
    for j in 0..2 {
        let (paper, safe) = (chattering(&cells[0], j), chattering(&cells[1], j));
        assert!(paper > 50.0 * safe, "joint {j}: paper {paper} N m/s vs 1khz-safe {safe} N m/s");
    }
    let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    assert_eq!(md.lines().filter(|l| l.starts_with("| paper")).count(), 4, "{md}");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4, "{csv}");
    assert!(csv.lines().next().unwrap().starts_with("joint.controller.profile,cell,status,joint,"));
}

/// A key or value that makes an invalid configuration is refused before anything runs.
#[test]
fn sweep_refuses_bad_keys_and_values_before_running_anything() {
    let cfg = repo().join("configs/paper_2dof.toml");
    for (set, needle) in [
        ("joint.controller.profile=paper,bogus", "joint[0].controller.profile"),
        ("joint.controller.r_weigth=1,2", "r_weigth"),
        ("run.duration_s.x=1", "run.duration_s.x: duration_s is a float, not a table"),
        ("joint[5].controller.profile=paper", "joint has 2 entries, no [5]"),
        ("collision.measured_fraction=0.5,1.5", "measured_fraction"),
        ("joint.controller.profile", "expected KEY=V1,V2"),
    ] {
        let out_scratch = temp_dir("sweep-bad");
        let out = out_scratch.join("s");
        let o = run(&["sweep", cfg.to_str().unwrap(), "--set", set, "--out", out.to_str().unwrap(), "-q"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--set {set}: {err}");
        assert!(err.contains(needle), "--set {set}: {err}");
        assert!(!out.exists(), "--set {set}: the sweep directory was created");
    }
    // A missing or invalid base configuration: its own error, exit 2.
    let out_scratch = temp_dir("sweep-bad");
    let out = out_scratch.join("s");
    let o = run(&["sweep", "/nonexistent/base.toml", "--set", "run.seed=1", "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("/nonexistent/base.toml: cannot read configuration"), "{err}");
    assert!(!out.exists());
    // The same key in two --set arguments.
    let out_scratch = temp_dir("sweep-bad");
    let out = out_scratch.join("s");
    let o =
        run(&["sweep", cfg.to_str().unwrap(), "--set", "run.seed=1,2", "--set", "run.seed=3", "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--set run.seed: the key is set twice"), "{err}");
    assert!(!out.exists());
}

/// SIGINT stops a sweep: the running cells are stopped cleanly (nothing of theirs left), and
/// the table of the finished cells is written, marked interrupted (exit 130).
#[test]
fn an_interrupted_sweep_keeps_its_finished_cells_and_leaves_nothing() {
    let _serial = serial();
    let out_scratch = temp_dir("sweep-int");
    let out = out_scratch.join("s");
    let cfg = repo().join("configs/paper_2dof.toml");
    let child = std::process::Command::new(mrm())
        .args([
            "sweep",
            cfg.to_str().unwrap(),
            "--set",
            "run.seed=1,2,3,4,5,6,7,8",
            "--set",
            "run.mode=realtime",
            "--duration",
            "1.5",
            "--out",
            out.to_str().unwrap(),
            "-q",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Two cells at a time, 1.5 s each: after ~2.5 s two have finished and two are running.
    std::thread::sleep(std::time::Duration::from_millis(2500));
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("sweep interrupted"), "{err}");
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(report["interrupted"], true);
    assert_eq!(report["total_cells"], 8);
    let finished = report["cells"].as_array().unwrap();
    assert!(finished.len() < 8, "{} cells", finished.len());
    assert!(std::fs::read_to_string(out.join("sweep.md")).unwrap().contains("interrupted"));
    // Every cell that started has a run directory, and none left a process or a resource.
    for i in 0..8 {
        let run_dir = out.join(format!("cell-{i:03}/run"));
        let started = std::fs::read_to_string(run_dir.join("events.jsonl")).is_ok_and(|t| t.contains("run_started"));
        if started {
            assert_nothing_left(&run_dir);
        } else {
            assert!(processes_mentioning(run_dir.to_str().unwrap()).is_empty(), "cell {i} left a process");
        }
    }
}

/// A numeric axis spanning a decade gets its curves (`sweep_<key>.png`); a non-numeric one none.
#[test]
fn a_numeric_sweep_axis_gets_its_curves() {
    let _serial = serial();
    let out_scratch = temp_dir("sweep-curves");
    let out = out_scratch.join("s");
    let cfg = repo().join("configs/paper_2dof.toml");
    let o = run(&[
        "sweep",
        cfg.to_str().unwrap(),
        "--set",
        "joint.controller.r_weight=1000,10,0.1",
        "--set",
        "joint.controller.variant=full,robust_only",
        "--duration",
        "1",
        "--in-process",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(out.join("sweep_joint_controller_r_weight.png")).expect("the r_weight curves");
    assert!(bytes.len() > 20_000 && bytes[..8] == PNG_MAGIC);
    let pngs = std::fs::read_dir(&out).unwrap().flatten().filter(|e| e.path().extension().is_some_and(|x| x == "png")).count();
    assert_eq!(pngs, 1, "only the numeric axis is plotted");
    // In-process cells: the same sweep machinery, no processes.
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(report["cells"].as_array().unwrap().len(), 6);
    assert_eq!(summary(&out.join("cell-000/run"))["distributed"], false);
}

/// docs/reproduction.md agrees with what `examples/reproduce/run_all.sh` regenerates: every
/// table marked `<!-- table: TITLE -->` is, digit for digit, the section TITLE that
/// `examples/reproduce/tables.py` condenses from the regenerated sweeps and reports (`--check`;
/// the verdict included), and every
/// figure the page shows is regenerated. About 2 min on 2 cores: run by `.ci/run`
/// (`cargo test --release --test reproduction -- --ignored`).
#[test]
#[ignore = "about 2 minutes: run by .ci/run"]
fn every_table_of_the_reproduction_page_is_regenerated_by_run_all() {
    let _serial = serial();
    let out = temp_dir("run-all");
    let script = repo().join("examples/reproduce/run_all.sh");
    let o = std::process::Command::new("bash")
        .arg(&script)
        .arg(&out)
        .current_dir(repo())
        .env("MRM", mrm())
        .output()
        .expect("run run_all.sh");
    assert!(o.status.success(), "run_all.sh failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let doc_path = repo().join("docs/reproduction.md");
    let doc = std::fs::read_to_string(&doc_path).unwrap();
    let py = std::process::Command::new("python3")
        .arg(repo().join("examples/reproduce/tables.py"))
        .arg(&out)
        .arg("--check")
        .arg(&doc_path)
        .output()
        .expect("python3");
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    assert!(doc.lines().filter(|l| l.starts_with("<!-- table: ")).count() >= 14, "the page's tables are no longer marked");
    assert!(doc.contains("<!-- table: Verdict -->"), "the verdict is no longer generated");
    // Every figure the page shows is one run_all.sh writes.
    for name in doc.split("](figures/").skip(1).map(|s| &s[..s.find(')').unwrap()]) {
        assert!(
            out.join("figures").join(name).exists(),
            "docs/reproduction.md shows figures/{name}, which run_all.sh does not write"
        );
        assert!(repo().join("docs/figures").join(name).exists(), "docs/figures/{name} is missing");
    }
    let _ = std::fs::remove_dir_all(&out);
}
