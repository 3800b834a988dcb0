//! What Foxglove shows of a run: the 3D channels of the MCAP export checked against `mrm
//! dynamics` and the log, the live view (local and remote joints) checked against the export, the robot description read
//! back by the project's own URDF loader, and the bad inputs of `--view` and `--tf-rate`.
//!
//! The Python checks (examples/foxglove/) need the `mcap`, `protobuf`, `numpy` and `websockets`
//! packages; without them they are skipped with a note, unless MRM_REQUIRE_PYTHON=1.

mod common;
#[path = "multi_host/support.rs"]
mod support;

use common::*;
use std::path::Path;
use std::process::{Command, Stdio};

fn python(script: &str, args: &[&str]) -> String {
    let o = Command::new("python3").arg(repo().join(script)).args(args).output().expect("python3");
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{script}: {out}\n{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn export_mcap(dir: &Path, extra: &[&str]) {
    let mut args = vec!["export", dir.to_str().unwrap(), "--format", "mcap"];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `/tf` of the export: every link's pose at every sampled tick equals `mrm dynamics`'s forward
/// kinematics at the logged q to 1e-12, at the default 100 Hz and at a rate given with
/// `--tf-rate`; `/log` has every event; the SDK's schema names; the joint channels unchanged.
#[test]
fn the_exported_arm_is_where_mrm_dynamics_puts_it() {
    let _serial = serial();
    let dir = temp_dir("viewer-export");
    let o = run_config("six_dof.toml", &dir, &["--duration", "2", "--fault", "stall:joint=joint3@0.5s..0.7s", "--no-reference"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    export_mcap(&dir, &[]);
    if !python_has("mcap, google.protobuf, numpy") {
        return;
    }
    let out = python("examples/foxglove/check_mcap.py", &[dir.to_str().unwrap(), "--mrm", mrm()]);
    assert!(out.contains("/tf: 200 messages (every 10 ticks)") && out.contains("ok: 1200 link poses"), "{out}");
    let out = python("examples/python/read_mcap.py", &[dir.to_str().unwrap()]);
    assert!(out.contains("/joint/joint3: 2000 messages") && out.contains("ok: "), "{out}");
    let at_25 = dir.join("tf25.mcap");
    export_mcap(&dir, &["--tf-rate", "25", "--out", at_25.to_str().unwrap()]);
    let out = python(
        "examples/foxglove/check_mcap.py",
        &[dir.to_str().unwrap(), "--mrm", mrm(), "--mcap", at_25.to_str().unwrap(), "--tf-rate", "25"],
    );
    assert!(out.contains("/tf: 50 messages (every 40 ticks)"), "{out}");
}

/// A run with an obstacle: `/scene` draws it and marks a contact exactly at the samples where
/// the plant logged a contact torque.
#[test]
fn the_exported_scene_shows_contact_where_the_plant_felt_it() {
    let _serial = serial();
    let dir = temp_dir("viewer-contact");
    let cfg = repo().join("examples/integrators/contact.toml");
    let o = run(&["run", cfg.to_str().unwrap(), "--out", dir.to_str().unwrap(), "-q", "--duration", "3", "--no-reference"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    export_mcap(&dir, &[]);
    if !python_has("mcap, google.protobuf, numpy") {
        return;
    }
    let out = python("examples/foxglove/check_mcap.py", &[dir.to_str().unwrap(), "--mrm", mrm()]);
    let contacts: u64 = out
        .split("a contact at ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{out}"));
    assert!(out.contains("/scene: 1 obstacles") && contacts > 0, "the arm touches the table in 3 s: {out}");
}

/// Runs six_dof with `--view` in `mode` for `duration` s with a reading client (/tf and
/// /joint/joint2) and, when `idle`, a second client that subscribes and never reads; checks
/// that every message received equals the export's at the same log time; returns the counts
/// per topic. `extra`: more `mrm run` arguments.
fn live_view_run(mode: &str, duration: &str, idle: bool, subprotocol: &str, extra: &[&str]) -> (u64, u64, TempDir) {
    let dir = temp_dir("viewer-live");
    let port = free_port();
    let url = format!("ws://127.0.0.1:{port}");
    let addr = format!("127.0.0.1:{port}");
    let cfg = repo().join("configs/six_dof.toml");
    let mut run_child = Command::new(mrm())
        .args(["run", cfg.to_str().unwrap(), "--out", dir.to_str().unwrap(), "-q", "--mode", mode, "--duration", duration])
        .args(["--no-reference", "--no-csv", "--view", &addr])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let script = repo().join("examples/foxglove/live_client.py");
    let idle = idle.then(|| {
        Command::new("python3").arg(&script).args([&url, "--idle", "--timeout", "60"]).stdout(Stdio::null()).spawn().unwrap()
    });
    let received = dir.join("received.json");
    let reader = Command::new("python3")
        .arg(&script)
        .args([&url, "--topics", "/tf,/joint/joint2", "--out", received.to_str().unwrap(), "--timeout", "60"])
        .args(["--subprotocol", subprotocol])
        .output()
        .unwrap();
    let status = run_child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(run_child.stderr.as_mut().unwrap(), &mut err).unwrap();
    if let Some(mut idle) = idle {
        let _ = idle.kill();
        let _ = idle.wait();
    }
    assert!(status.success(), "{err}");
    assert!(reader.status.success(), "{}", String::from_utf8_lossy(&reader.stderr));
    export_mcap(&dir, &[]);
    let out = python(
        "examples/foxglove/live_client.py",
        &["--check", received.to_str().unwrap(), dir.join("ticks.mcap").to_str().unwrap()],
    );
    let count = |topic: &str| -> u64 {
        out.split(&format!("{topic} "))
            .nth(1)
            .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).next())
            .and_then(|n| n.parse().ok())
            .unwrap_or(0)
    };
    eprintln!("{mode}: {out}");
    (count("/tf"), count("/joint/joint2"), dir)
}

/// `mrm run --view`: a client that joins a realtime run receives `/tf` and a joint channel, each
/// message byte-equal to the export's at the same log time; a second client that never reads
/// does not stop the run or the first client.
#[test]
fn a_live_view_sends_what_the_export_holds() {
    let _serial = serial();
    if !python_has("mcap, websockets") {
        return;
    }
    // 3 s at 100 Hz: up to 300 samples per topic; a client that joins a moment late misses the first.
    let (tf, joint, _) = live_view_run("realtime", "3", true, "foxglove.sdk.v1", &[]);
    assert!(tf >= 250 && joint >= 250, "{tf} {joint}");
}

/// The same in lockstep, where the run goes faster than real time: the view keeps up with the
/// log (every message equal to the export's) and the client receives samples; this client
/// offers the protocol's older name, `foxglove.websocket.v1` (Lichtblick's), which the SDK's
/// server alone refuses.
#[test]
fn a_live_view_of_a_lockstep_run_sends_what_the_export_holds() {
    let _serial = serial();
    if !python_has("mcap, websockets") {
        return;
    }
    let (tf, joint, _) = live_view_run("lockstep", "30", false, "foxglove.websocket.v1", &[]);
    assert!(tf > 0 && joint > 0, "{tf} {joint}");
}

/// With joints on another host (a daemon on loopback runs joints 2 and 5 over zenoh), the live
/// view is the same: it follows the plant's log, which cannot tell a remote joint from a local
/// one.
#[cfg(feature = "zenoh")]
#[test]
fn a_live_view_of_a_run_with_remote_joints_sends_what_the_export_holds() {
    let _serial = serial();
    if !python_has("mcap, websockets") {
        return;
    }
    let endpoint = format!("tcp/127.0.0.1:{}", support::port());
    let work = temp_dir("viewer-host");
    let _b = support::daemon(&endpoint, "b", work.to_str().unwrap());
    let remote = ["--listen", &endpoint, "--set", "joint[1].host=b", "--set", "joint[4].host=b"];
    let (tf, joint, dir) = live_view_run("realtime", "3", false, "foxglove.sdk.v1", &remote);
    assert!(tf >= 250 && joint >= 250, "{tf} {joint}");
    let s = summary(&dir);
    assert_eq!(s["hosts"][0]["name"], "b");
    assert_eq!(s["hosts"][0]["joints"], serde_json::json!([1, 4]), "joints 2 and 5 ran on the host");
}

/// The robot description read back by the project's URDF loader is the run's model: the same
/// joints, links, placements, axes and mass properties, for a URDF config and an assembly.
#[test]
fn a_written_description_reads_back_as_the_same_model() {
    for config in ["configs/six_dof.toml", "configs/seven_dof_assembly.toml", "configs/paper_2dof.toml"] {
        let loaded = supervisor::config::load(&repo().join(config)).unwrap();
        let model = loaded.model();
        let text = supervisor::viewer::robot_description::urdf_of(model);
        let back = plant_sim::model::urdf::parse_urdf(&text, Path::new("robot.urdf"))
            .unwrap_or_else(|e| panic!("{config}: {e}\n{text}"));
        assert_eq!(back.base_link, model.base_link, "{config}");
        assert_eq!(back.joints.len(), model.joints.len(), "{config}");
        for (a, b) in model.joints.iter().zip(&back.joints) {
            assert_eq!((&a.name, &a.link_name), (&b.name, &b.link_name), "{config}");
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * (1.0 + x.abs());
            let placement = (a.placement.rotation - b.placement.rotation).abs().max()
                + (a.placement.translation - b.placement.translation).abs().max();
            assert!(placement < 1e-12, "{config} {}: placement differs by {placement}", a.name);
            assert!((a.axis - b.axis).abs().max() < 1e-12, "{config} {}", a.name);
            assert!(close(a.body.mass, b.body.mass), "{config} {}", a.name);
            assert!((a.body.com - b.body.com).abs().max() < 1e-12, "{config} {}", a.name);
            assert!((a.body.inertia_com - b.body.inertia_com).abs().max() < 1e-12, "{config} {}", a.name);
        }
        // The same fixed frames, on the same links at the same poses (the loader's order may differ).
        let frames = |m: &plant_sim::model::RobotModel| {
            let mut f: Vec<_> = m.frames.iter().map(|f| (f.name.clone(), f.joint, f.placement)).collect();
            f.sort_by(|a, b| a.0.cmp(&b.0));
            f
        };
        let (fa, fb) = (frames(model), frames(&back));
        assert_eq!(fa.len(), fb.len(), "{config}");
        for (a, b) in fa.iter().zip(&fb) {
            assert_eq!((&a.0, a.1), (&b.0, b.1), "{config}");
            let d = (a.2.rotation - b.2.rotation).abs().max() + (a.2.translation - b.2.translation).abs().max();
            assert!(d < 1e-12, "{config} frame {}: differs by {d}", a.0);
        }
    }
}

/// `--view` on a port in use, on a non-loopback address without `--view-public`, and `--tf-rate
/// 0`: exit 2 with a message, before any process starts (no run directory is written).
#[test]
fn bad_viewer_input_is_refused_before_the_run() {
    let _serial = serial();
    let cfg = repo().join("configs/paper_2dof.toml");
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = busy.local_addr().unwrap().to_string();
    let dir = temp_dir("viewer-busy");
    let out = dir.join("run");
    let o = run(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--view", &addr]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("--view {addr}: cannot listen")), "{err}");
    assert!(!out.join("events.jsonl").exists(), "nothing ran");
    let o = run(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--view", "0.0.0.0:0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("not a loopback address") && err.contains("--view-public"), "{err}");
    let o = run(&["export", dir.to_str().unwrap(), "--format", "mcap", "--tf-rate", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("a rate must be above 0 Hz"));
}

/// examples/foxglove/layout.json names only channels and fields the export has: the 3D panel's
/// topics and URDF layer, the plots' `/joint/NAME.FIELD` paths, the log panel's topic.
#[test]
fn the_layout_names_channels_the_export_has() {
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(repo().join("examples/foxglove/layout.json")).unwrap()).unwrap();
    let panels = layout["configById"].as_object().unwrap();
    let mut checked = 0;
    for (id, panel) in panels {
        if id.starts_with("3D!") {
            for topic in panel["topics"].as_object().unwrap().keys() {
                assert!(["/tf", "/scene"].contains(&topic.as_str()), "{id}: {topic}");
                checked += 1;
            }
            let urdf =
                panel["layers"].as_object().unwrap().values().find(|l| l["layerId"] == "foxglove.Urdf").expect("a URDF layer");
            assert_eq!(urdf["topic"], "/robot_description");
            checked += 1;
        } else if id.starts_with("Plot!") {
            for path in panel["paths"].as_array().unwrap() {
                let path = path["value"].as_str().unwrap();
                let (topic, field) = path.split_once('.').unwrap();
                assert!(
                    topic.starts_with("/joint/joint") && mrm_protocol::record::schema::COMMON_COLUMNS.contains(&field),
                    "{id}: {path}"
                );
                checked += 1;
            }
        } else if id.starts_with("RosOut!") {
            assert_eq!(panel["topicToRender"], "/log");
            checked += 1;
        }
    }
    assert_eq!(checked, 8, "3D topics 2, URDF layer 1, plot paths 4, log 1");
}
