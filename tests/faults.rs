//! Fault injection and supervision end to end: every fault kind, restart policies, warm and
//! cold restarts, deaths of the plant, determinism of lockstep fault runs, a campaign.

mod common;

use std::time::Duration;

use common::*;

fn fault(s: &serde_json::Value, id: usize) -> &serde_json::Value {
    &s["faults"][id]
}

fn joint(s: &serde_json::Value, j: usize) -> &serde_json::Value {
    &s["joints"][j]
}

fn ok(o: &std::process::Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn every_fault_kind_on_the_two_dof_arm_in_lockstep() {
    let _serial = serial();
    let out = temp_dir("kinds2");
    let o = run_config(
        "paper_2dof.toml",
        &out,
        &[
            "--duration",
            "3",
            "--fault",
            "kill:joint=1@0.5s",
            "--fault",
            "stall:joint=0@1s..1.2s",
            "--fault",
            "delay:joint=1@1.5s..1.8s,d=3ms,jitter=1ms",
            "--fault",
            "drop:joint=0@2s..2.3s,p=0.3",
            "--fault",
            "corrupt:joint=0@2.5s..2.6s,value=absurd",
        ],
    );
    ok(&o);
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["deterministic"], true, "planned lockstep faults keep the run deterministic");
    assert_eq!(s["ticks"], 3000);
    // kill: joint 1 down for the 0.1 s restart delay, restarted once (warm), detected at once.
    assert_eq!(joint(&s, 1)["restarts"], 1);
    assert_eq!(fault(&s, 0)["kind"], "kill");
    assert_eq!(fault(&s, 0)["fallback_ticks"], 100);
    assert!(fault(&s, 0)["restart_ms"].as_f64().unwrap() > 0.0);
    assert_eq!(fault(&s, 0)["detection_delay_ticks"], 0);
    // stall: 200 ticks without commands.
    assert_eq!(fault(&s, 1)["fallback_ticks"], 200);
    // delay 3 +- 1 ms: commands applied 2-4 ticks late, some ticks without a new command.
    let delay_fallback = fault(&s, 2)["fallback_ticks"].as_u64().unwrap();
    assert!(delay_fallback > 2 && delay_fallback < 300, "{delay_fallback}");
    // drop p = 0.3 over 300 ticks.
    let dropped = fault(&s, 3)["fallback_ticks"].as_u64().unwrap();
    assert!((50..=140).contains(&dropped), "{dropped} dropped");
    // corrupt absurd torque for 100 ticks: every one rejected, never applied.
    assert_eq!(joint(&s, 0)["rejected_commands"], 100);
    let limit = 0.5;
    assert!(joint(&s, 0)["peak_torque_nm"].as_f64().unwrap() <= limit);
    // Deviations against the fault-free reference run.
    assert!(out.join("reference/ticks.bin").exists());
    assert!(fault(&s, 1)["peak_deviation_rad"].as_f64().unwrap() > 1e-3, "a 0.2 s stall moves the arm");
    assert_nothing_left(&out);
}

#[test]
fn every_corruption_is_rejected_and_never_reaches_the_plant() {
    let _serial = serial();
    for value in ["nan", "inf", "absurd", "stale_tick", "wrong_joint"] {
        let out = temp_dir(&format!("corrupt-{value}"));
        let spec = format!("corrupt:joint=1@0.5s..0.55s,value={value}");
        let o = run_config("paper_2dof.toml", &out, &["--duration", "1", "--fault", &spec, "--no-reference"]);
        ok(&o);
        let s = summary(&out);
        assert_eq!(joint(&s, 1)["rejected_commands"], 50, "{value}");
        let csv = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
        assert!(
            !csv.lines().skip(1).any(|l| {
                let f: Vec<&str> = l.split(',').collect();
                f[4] == "NaN" || f[10] == "NaN" || f[10] == "inf"
            }),
            "{value}: a non-finite state or applied torque"
        );
        assert_nothing_left(&out);
    }
}

#[test]
fn every_fault_kind_on_the_six_dof_arm() {
    let _serial = serial();
    let out = temp_dir("kinds6");
    let o = run_config(
        "six_dof.toml",
        &out,
        &[
            "--duration",
            "1.2",
            "--fault",
            "kill:joint=5@0.2s",
            "--fault",
            "stall:joint=2@0.4s..0.5s",
            "--fault",
            "delay:joint=0@0.6s..0.7s,d=2ms",
            "--fault",
            "drop:joint=3@0.8s..0.9s,p=0.5",
            "--fault",
            "corrupt:joint=4@1s..1.05s,value=nan",
        ],
    );
    ok(&o);
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(joint(&s, 5)["restarts"], 1);
    assert_eq!(fault(&s, 1)["fallback_ticks"], 100);
    assert_eq!(joint(&s, 4)["rejected_commands"], 50);
    assert_eq!(s["faults"].as_array().unwrap().len(), 5);
    assert_nothing_left(&out);
}

#[test]
fn killing_each_joint_in_turn() {
    let _serial = serial();
    let out = temp_dir("eachkill");
    let mut args: Vec<String> = vec!["--duration".into(), "2".into(), "--no-reference".into()];
    for j in 0..6 {
        args.push("--fault".into());
        args.push(format!("kill:joint={j}@{}s", 0.2 + 0.25 * j as f64));
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = run_config("six_dof.toml", &out, &args);
    ok(&o);
    let s = summary(&out);
    for j in 0..6 {
        assert_eq!(joint(&s, j)["restarts"], 1, "joint {j}");
        assert_eq!(joint(&s, j)["fallback_ticks"], 100, "joint {j}");
    }
    assert_eq!(s["deterministic"], true);
    assert_nothing_left(&out);
}

#[test]
fn a_lockstep_fault_run_repeated_gives_identical_logs() {
    let _serial = serial();
    let faults = [
        "kill:joint=0@0.3s",
        "stall:joint=1@0.5s..0.6s",
        "delay:joint=1@0.7s..0.9s,d=3ms,jitter=1ms",
        "drop:joint=0@0.7s..0.9s,p=0.4",
        "corrupt:joint=1@1s..1.02s,value=stale_tick",
    ];
    let mut dirs = vec![];
    for (k, wait) in ["spin_then_block", "block"].iter().enumerate() {
        let out = temp_dir(&format!("repeat{k}"));
        let mut args = vec!["--duration", "1.5", "--wait", wait, "--no-reference"];
        for f in &faults {
            args.push("--fault");
            args.push(f);
        }
        ok(&run_config("paper_2dof.toml", &out, &args));
        dirs.push(out);
    }
    assert_eq!(std::fs::read(dirs[0].join("ticks.bin")).unwrap(), std::fs::read(dirs[1].join("ticks.bin")).unwrap());
    assert_eq!(summary(&dirs[0])["deterministic"], true);
}

/// The in-process runner drives the same coordination core and supervisor policy as the
/// processes: with every fault kind its log is the distributed log, bit for bit.
#[test]
fn the_in_process_runner_gives_the_distributed_log_for_every_fault_kind() {
    let _serial = serial();
    let faults = [
        "kill:joint=0@0.3s",
        "kill:joint=0@1.2s",
        "stall:joint=1@0.5s..0.6s",
        "delay:joint=1@0.7s..0.9s,d=3ms,jitter=1ms",
        "drop:joint=0@0.7s..0.9s,p=0.4",
        "corrupt:joint=1@1s..1.02s,value=stale_tick",
    ];
    for config in ["paper_2dof.toml", "six_dof.toml"] {
        let mut logs = vec![];
        for in_process in [false, true] {
            let out = temp_dir(&format!("inproc-{in_process}"));
            let mut args = vec!["--duration", "1.5", "--no-reference"];
            if in_process {
                args.push("--in-process");
            }
            for f in &faults {
                args.push("--fault");
                args.push(f);
            }
            ok(&run_config(config, &out, &args));
            let s = summary(&out);
            assert_eq!(s["deterministic"], true);
            assert_eq!(joint(&s, 0)["restarts"], 2, "{config}, in process {in_process}: both kills restarted");
            assert_eq!(fault(&s, 2)["fallback_ticks"], 100, "{config}: the stall withholds 100 ticks");
            logs.push(std::fs::read(out.join("ticks.bin")).unwrap());
        }
        assert!(logs[0] == logs[1], "{config}: in-process and distributed logs differ");
    }
    // A kill the policy does not restart ends both runs as failed, with the same message.
    let mut messages = vec![];
    for in_process in [false, true] {
        let out = temp_dir(&format!("inproc-never-{in_process}"));
        let mut args = vec!["--duration", "1", "--no-reference", "--fault", "kill:joint=1@0.2s", "--restart", "never"];
        if in_process {
            args.push("--in-process");
        }
        let o = run_config("paper_2dof.toml", &out, &args);
        assert!(!o.status.success());
        let s = summary(&out);
        assert_eq!(s["status"], "failed");
        let m = s["error"].as_str().unwrap_or_default().lines().next().unwrap_or_default().to_string();
        messages.push(m);
    }
    for m in &messages {
        assert!(m.starts_with("agent-1 was killed by a planned fault and its restart policy is Never"), "{messages:?}");
    }
}

#[test]
fn warm_restart_resumes_the_controller_and_cold_restart_starts_from_zero_weights() {
    let _serial = serial();
    let warm = temp_dir("warm");
    let cold_cfg_scratch = temp_dir("coldcfg");
    let cold_cfg = cold_cfg_scratch.join("cold.toml");
    let text = std::fs::read_to_string(repo().join("configs/paper_2dof.toml")).unwrap();
    std::fs::write(&cold_cfg, text.replace("[robot.assembly]", "[runtime]\nwarm_restart = false\n\n[robot.assembly]")).unwrap();
    let cold = temp_dir("cold");
    ok(&run_config("paper_2dof.toml", &warm, &["--duration", "2", "--fault", "kill:joint=0@1s", "--no-reference"]));
    let o = run(&[
        "run",
        cold_cfg.to_str().unwrap(),
        "--out",
        cold.to_str().unwrap(),
        "-q",
        "--duration",
        "2",
        "--fault",
        "kill:joint=0@1s",
        "--no-reference",
    ]);
    ok(&o);
    let w1 = |dir: &std::path::Path, tick: usize| -> f64 {
        let csv = std::fs::read_to_string(dir.join("ticks.csv")).unwrap();
        let line = csv.lines().nth(1 + 2 * tick).unwrap();
        line.split(',').nth(27).unwrap().parse().unwrap()
    };
    // Just before the kill (tick 999) and right after the restart (tick 1101, 0.1 s later).
    let before = w1(&warm, 999);
    assert!(before > 0.0);
    assert_ne!(w1(&warm, 1101).to_bits(), before.to_bits(), "learning continues after the restart");
    assert!((w1(&warm, 1101) - before).abs() < 0.05 * before, "warm: {} vs {before}", w1(&warm, 1101));
    assert!(w1(&cold, 1101) < 0.05 * before, "cold: {} vs {before}", w1(&cold, 1101));
    // Identical up to the kill.
    assert_eq!(w1(&warm, 999).to_bits(), w1(&cold, 999).to_bits());
}

#[test]
fn realtime_faults_act_on_the_wall_clock() {
    let _serial = serial();
    let out = temp_dir("rtfaults");
    let o = run_config(
        "paper_2dof.toml",
        &out,
        &[
            "--duration",
            "2",
            "--mode",
            "realtime",
            "--fault",
            "kill:joint=1@0.5s",
            "--fault",
            "stall:joint=0@1s..1.2s",
            "--fault",
            "drop:joint=0@1.5s..1.7s,p=0.5",
        ],
    );
    ok(&o);
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(joint(&s, 1)["restarts"], 1);
    // Realtime: the kill costs the restart delay plus the process start-up, measured.
    let kill_fallback = fault(&s, 0)["fallback_ticks"].as_u64().unwrap();
    // (margins for a loaded CI guest: process start-up under CPU steal has taken 300+ ms)
    assert!((100..1200).contains(&kill_fallback), "{kill_fallback}");
    let stall_fallback = fault(&s, 1)["fallback_ticks"].as_u64().unwrap();
    assert!((150..700).contains(&stall_fallback), "{stall_fallback}");
    assert_eq!(s["deterministic"], false);
    assert_nothing_left(&out);
}

/// Regression (issue: realtime fault isolation): while one joint of the six-joint arm was
/// stopped, the plant waited for it every tick and its waits overslept by a jiffy, so every
/// other joint missed 40 to 70 % of its deadlines (900-1400 misses each in 2 s, against ~100
/// without the fault). The other joints' misses during a 2 s stall must stay within a wide band
/// of a fault-free run made in the same test: twice its misses plus 10 % of the window's
/// joint-ticks (a loaded guest moves both runs alike; before the fix the stall cost ~50 %).
#[test]
fn a_realtime_stall_of_one_joint_leaves_the_other_joints_alone() {
    let _serial = serial();
    let args = |extra: &[&'static str]| {
        let mut a = vec!["--duration", "3", "--mode", "realtime", "--wait", "spin_then_block", "--no-reference"];
        a.extend_from_slice(extra);
        a
    };
    let free = temp_dir("rt-free");
    ok(&run_config("six_dof.toml", &free, &args(&[])));
    let stalled = temp_dir("rt-stall");
    ok(&run_config("six_dof.toml", &stalled, &args(&["--fault", "stall:joint=joint5@0.5s..2.5s"])));
    let misses = |dir: &std::path::Path| -> Vec<u64> {
        (0..6).map(|j| joint(&summary(dir), j)["deadline_misses"].as_u64().unwrap()).collect()
    };
    let (free_misses, stall_misses) = (misses(&free), misses(&stalled));
    let others = |m: &[u64]| m.iter().enumerate().filter(|(j, _)| *j != 4).map(|(_, v)| v).sum::<u64>();
    let bound = 2 * others(&free_misses) + 5 * 2000 / 10;
    assert!(
        others(&stall_misses) <= bound,
        "other joints' misses {stall_misses:?} with joint5 stalled, {free_misses:?} without (bound {bound})"
    );
    assert!(stall_misses[4] >= 1900, "the stalled joint misses its window: {stall_misses:?}");
    // The summary reports the same as collateral damage, against the run's own baseline.
    let s = summary(&stalled);
    let c = &fault(&s, 0)["collateral"];
    // The window: the stall's 2 s, plus the ticks until the joint is back if the 2 s watchdog
    // fired at its very end.
    assert!((2000..2200).contains(&c["window_ticks"].as_u64().unwrap()), "{c}");
    assert!(c["extra_misses"].as_f64().unwrap() <= (5 * 2000 / 10) as f64, "{c}");
}

#[test]
fn the_restart_limit_stops_the_run_with_a_clear_message() {
    let _serial = serial();
    let out = temp_dir("limit");
    let mut args = vec!["--duration", "3"];
    let kills = ["kill:joint=1@0.5s", "kill:joint=1@1s", "kill:joint=1@1.5s", "kill:joint=1@2s"];
    for k in &kills {
        args.push("--fault");
        args.push(k);
    }
    let o = run_config("paper_2dof.toml", &out, &args);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("restart limit exceeded (3 restarts within 60 s)"), "{err}");
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    assert_eq!(joint(&s, 1)["restarts"], 3);
    assert_nothing_left(&out);
}

#[test]
fn restart_policy_never_ends_the_run_at_the_first_death() {
    let _serial = serial();
    let out = temp_dir("never");
    let o = run_config("paper_2dof.toml", &out, &["--duration", "2", "--restart", "never", "--fault", "kill:joint=0@0.5s"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("agent-0 was killed by a planned fault and its restart policy is Never"), "{err}");
    assert_nothing_left(&out);
}

#[test]
fn an_agent_killed_during_start_up_is_restarted() {
    let _serial = serial();
    let out = temp_dir("startupkill");
    let cfg = repo().join("configs/six_dof.toml");
    let mut child = std::process::Command::new(mrm())
        .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--duration", "1"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Kill agent-3 as soon as it exists, before the run is ready.
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    let pid = loop {
        if let Some(p) = child_pid(&out, "agent-3") {
            break p;
        }
        assert!(std::time::Instant::now() < deadline, "agent-3 never started");
        std::thread::sleep(Duration::from_millis(1));
    };
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let status = child.wait().unwrap();
    assert!(status.success());
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(joint(&s, 3)["restarts"], 1);
    assert_nothing_left(&out);
}

#[test]
fn a_killed_plant_stops_the_run_with_its_log_flushed_as_far_as_it_went() {
    let _serial = serial();
    let out = temp_dir("plantkill");
    let cfg = repo().join("configs/paper_2dof.toml");
    let child = std::process::Command::new(mrm())
        .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--mode", "realtime", "--duration", "30"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(10)));
    std::thread::sleep(Duration::from_millis(1500));
    let pid = child_pid(&out, "plant").unwrap();
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("plant exited unexpectedly (killed by signal 9)"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    // The recorder flushes every 1000 ticks: what it flushed is intact.
    assert!(s["ticks"].as_u64().unwrap() >= 1000, "{}", s["ticks"]);
    assert_nothing_left(&out);
}

#[test]
fn bad_fault_specs_are_refused_before_anything_starts() {
    let _serial = serial();
    for (spec, needle) in [
        ("kill:joint=7@1s", "joint index 7 does not exist"),
        ("kill:joint=elbow@1s", "no joint named `elbow`"),
        ("stall:joint=0@1s", "needs a window"),
        ("kill:joint=0@1s..2s", "a kill is instant"),
        ("stall:joint=0@2s..1s", "is empty"),
        ("drop:joint=0@0.5s..9s,p=0.2", "after the end of the run"),
        ("delay:joint=0@0.5s..0.8s", "needs delay_ms"),
        ("drop:joint=0@0.5s..0.8s,p=1.5", "must be in (0, 1]"),
        ("explode:joint=0@1s", "unknown fault kind"),
    ] {
        let out = temp_dir("badfault");
        let o = run_config("paper_2dof.toml", &out, &["--duration", "2", "--fault", spec]);
        assert_eq!(o.status.code(), Some(2), "{spec}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{spec}: {err}");
        assert!(std::fs::read_dir(&out).unwrap().next().is_none(), "{spec}: nothing is written");
    }
    // Overlapping windows on one joint.
    let out = temp_dir("overlap");
    let o = run_config(
        "paper_2dof.toml",
        &out,
        &["--duration", "2", "--fault", "stall:joint=0@0.5s..1s", "--fault", "drop:joint=0@0.8s..1.2s,p=0.2"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("overlaps fault[0]"));
}

#[test]
fn a_campaign_of_twenty_runs_has_no_nan_logs_every_tick_and_leaves_nothing() {
    let _serial = serial();
    let out = temp_dir("campaign");
    let cfg = repo().join("configs/paper_2dof.toml");
    let o = run(&[
        "campaign",
        cfg.to_str().unwrap(),
        "--runs",
        "20",
        "--seed",
        "11",
        "--duration",
        "1.5",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("campaign.json")).unwrap()).unwrap();
    assert_eq!(report["completed"], 20);
    assert_eq!(report["nan_count"], 0);
    assert_eq!(report["ticks_logged"], report["ticks_expected"]);
    assert_eq!(report["ticks_expected"], 20 * 1500);
    let faults: usize = report["runs"].as_array().unwrap().iter().map(|r| r["faults"].as_array().unwrap().len()).sum();
    assert!(faults >= 20);
    for r in report["runs"].as_array().unwrap() {
        assert_nothing_left(std::path::Path::new(r["dir"].as_str().unwrap()));
    }
    assert!(std::fs::read_to_string(out.join("campaign.md")).unwrap().contains("runs completed | 20 / 20"));
}
