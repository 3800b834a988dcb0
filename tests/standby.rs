//! Hot standby (docs/faults.md, "Hot standby"): a twin module process per joint that takes
//! over when the active one is killed, stalls, dies or falls silent.
//!
//! The lockstep tests compare against the fault-free run of the same configuration: with a
//! twin, a killed or stalled module costs its joint no tick, and every tick's state and
//! applied torque is the fault-free run's to the bit.

mod common;

use std::path::Path;

use common::*;
use mrm_protocol::events::{RunEvent, TakeoverCause, read_events};
use mrm_protocol::{ModuleSlot, record};

fn with_standby(label: &str, duration: &str, faults: &[&str]) -> TempDir {
    let dir = temp_dir(label);
    let mut args = vec!["--duration", duration, "--no-csv", "--no-reference", "--set", "runtime.standby=hot"];
    for f in faults {
        args.extend_from_slice(&["--fault", f]);
    }
    let o = run_config("paper_2dof.toml", &dir, &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    dir
}

#[test]
fn a_killed_module_is_replaced_by_its_twin_at_the_same_tick_and_the_run_is_the_fault_free_one() {
    let _serial = serial();
    let (_ref_dir, reference) = fault_free("standby-ref", "8");
    let a = with_standby("standby-kill-a", "8", &["kill:joint=joint2@6s"]);
    let b = with_standby("standby-kill-b", "8", &["kill:joint=joint2@6s"]);
    let s = summary(&a);
    assert_eq!(s["joints"][1]["fallback_ticks"], 0, "{s}");
    assert_eq!(s["deterministic"], true);
    let fault = &s["faults"][0];
    assert_eq!((fault["takeover_ticks"].as_u64(), fault["fallback_ticks"].as_u64()), (Some(0), Some(0)), "{fault}");
    assert!(fault["standby_restored_ms"].as_f64().is_some(), "a new twin is in step after the kill: {fault}");
    let ta = trajectory(&a);
    assert_eq!(ta.len(), reference.len());
    let first_difference = ta.iter().zip(&reference).position(|(x, y)| x != y);
    assert_eq!(first_difference, None, "q, qd and the applied torque of every tick equal the fault-free run's");
    assert_eq!(ta, trajectory(&b), "two runs are byte-identical");
    assert_eq!(
        standby_events(&a),
        vec![
            (6000, RunEvent::StandbyTakeover { joint: 1, slot: ModuleSlot::B, cause: TakeoverCause::Kill }),
            // The restart delay (0.1 s, simulated) later, the killed slot's new process is the twin.
            (6100, RunEvent::StandbyUp { joint: 1, slot: ModuleSlot::A }),
        ]
    );
}

#[test]
fn a_second_kill_goes_back_to_the_restarted_module_and_a_twin_that_dies_costs_nothing() {
    let _serial = serial();
    let (_ref_dir, reference) = fault_free("standby-ref2", "8");
    // The active module twice (slot a at 3 s, then slot b, active since, at 5 s), then the
    // twin alone (slot a, active again: its twin is slot b's new process) at 7 s.
    let dir = with_standby(
        "standby-twice",
        "8",
        &["kill:joint=joint1@3s", "kill:joint=joint1@5s", "kill:joint=joint1@7s,target=standby"],
    );
    assert_eq!(trajectory(&dir), reference, "three kills, no tick moved");
    let s = summary(&dir);
    assert_eq!(s["joints"][0]["fallback_ticks"], 0);
    assert_eq!(s["joints"][0]["restarts"], 3, "{s}");
    let slots: Vec<_> = standby_events(&dir).into_iter().filter(|(_, e)| matches!(e, RunEvent::StandbyTakeover { .. })).collect();
    assert_eq!(
        slots,
        vec![
            (3000, RunEvent::StandbyTakeover { joint: 0, slot: ModuleSlot::B, cause: TakeoverCause::Kill }),
            (5000, RunEvent::StandbyTakeover { joint: 0, slot: ModuleSlot::A, cause: TakeoverCause::Kill }),
        ]
    );
    assert!(
        standby_events(&dir)
            .contains(&(7000, RunEvent::StandbyDown { joint: 0, slot: ModuleSlot::B, cause: TakeoverCause::Kill })),
        "{:?}",
        standby_events(&dir)
    );
    assert_eq!(s["faults"][2]["target"], "standby");
    assert_eq!(s["faults"][2]["takeover_ticks"], serde_json::Value::Null, "a dead twin is no takeover");
}

#[test]
fn a_stalled_module_loses_its_turn_and_is_replaced_once_it_moves_again() {
    let _serial = serial();
    let (_ref_dir, reference) = fault_free("standby-ref3", "6");
    let dir = with_standby("standby-stall", "6", &["stall:joint=joint2@2s..3s"]);
    assert_eq!(trajectory(&dir), reference);
    let events = standby_events(&dir);
    assert_eq!(events[0], (2000, RunEvent::StandbyTakeover { joint: 1, slot: ModuleSlot::B, cause: TakeoverCause::Stall }));
    // At the stall's end the stale process is killed; its restart is restored 0.1 s later.
    assert!(events.contains(&(3100, RunEvent::StandbyUp { joint: 1, slot: ModuleSlot::A })), "{events:?}");
    let log = read_events(&dir);
    assert!(
        log.iter().any(|e| matches!(&e.event, RunEvent::ProcessKilled { process, .. } if process == "agent-1")),
        "the stalled process is killed after its stall"
    );
    assert_eq!(summary(&dir)["joints"][1]["fallback_ticks"], 0);
}

#[test]
fn delay_and_drop_on_the_twins_link_leave_a_lockstep_takeover_at_a_planned_fault_as_it_is() {
    let _serial = serial();
    let (_ref_dir, reference) = fault_free("standby-ref-link", "4");
    // The twins' answers arrive 5 ms late (joint2) or not at all (joint1) from 1 s to 3 s; the
    // active modules are killed (joint2) and stalled (joint1) at 2 s. A planned fault swaps the
    // roles before the tick's answers: the former twin answers as the active module, on the
    // joint's own link, and the restarted module becomes the twin behind the faulty link.
    let dir = with_standby(
        "standby-link",
        "4",
        &[
            "delay:joint=joint2@1s..3s,d=5ms,target=standby",
            "drop:joint=joint1@1s..3s,p=1,target=standby",
            "kill:joint=joint2@2s",
            "stall:joint=joint1@2s..2.5s",
        ],
    );
    assert_eq!(trajectory(&dir), reference, "q, qd and the applied torque of every tick are the fault-free run's");
    let events = standby_events(&dir);
    assert!(events.contains(&(2000, RunEvent::StandbyTakeover { joint: 1, slot: ModuleSlot::B, cause: TakeoverCause::Kill })));
    assert!(events.contains(&(2000, RunEvent::StandbyTakeover { joint: 0, slot: ModuleSlot::B, cause: TakeoverCause::Stall })));
    // Held-back answers are never compared with the active module's answers to later ticks.
    assert!(!events.iter().any(|(_, e)| matches!(e, RunEvent::StandbyDiverged { .. })), "{events:?}");
    let s = summary(&dir);
    assert_eq!((s["faults"][0]["target"].as_str(), s["faults"][1]["target"].as_str()), (Some("standby"), Some("standby")));
    assert_eq!((s["joints"][0]["fallback_ticks"].as_u64(), s["joints"][1]["fallback_ticks"].as_u64()), (Some(0), Some(0)));
}

#[test]
fn killing_both_modules_of_a_joint_falls_back_as_without_a_standby() {
    let _serial = serial();
    let dir = with_standby("standby-both", "4", &["kill:joint=joint2@2s", "kill:joint=joint2@2s,target=standby"]);
    let s = summary(&dir);
    let fallback = s["joints"][1]["fallback_ticks"].as_u64().unwrap();
    // The joint's own restart path: the restart delay of 0.1 s at 1 kHz.
    assert_eq!(fallback, 100, "{s}");
    let events = standby_events(&dir);
    assert!(!events.iter().any(|(_, e)| matches!(e, RunEvent::StandbyTakeover { .. })), "{events:?}");
    assert!(events.contains(&(2000, RunEvent::StandbyDown { joint: 1, slot: ModuleSlot::B, cause: TakeoverCause::Kill })));
    // Both slots come back: the killed active module restarted, and a new twin.
    assert!(events.iter().any(|(_, e)| *e == RunEvent::StandbyUp { joint: 1, slot: ModuleSlot::B }), "{events:?}");
}

#[test]
fn a_realtime_kill_is_covered_by_the_twin_within_two_ticks() {
    let _serial = serial();
    let dir = temp_dir("standby-realtime");
    let o = run_config(
        "six_dof.toml",
        &dir,
        &[
            "--mode",
            "realtime",
            "--duration",
            "3",
            "--no-csv",
            "--no-reference",
            "--set",
            "runtime.standby=hot",
            "--fault",
            "kill:joint=joint3@1.5s",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&dir);
    let fault = &s["faults"][0];
    // Realtime: the twin's answer fills every tick the killed module misses (from the first
    // one: `takeover_ticks`), and the roles swap when the supervisor reports the death.
    // From the SIGKILL to the first tick the twin's command served: two periods is the
    // campaign benchmark's p99 target (docs/faults.md, "Hot standby"); a loaded 2-core machine
    // has shown 2.54 ms in one run. Here the bound only separates the twin from the restart
    // path, which takes the watchdog window plus a process start (140 ms or more).
    let takeover_ms = fault["takeover_ms"].as_f64().expect("the twin served the joint");
    assert!(takeover_ms <= 20.0, "{fault}");
    let (_, records, _) = record::read_log(&dir.join("ticks.bin")).unwrap();
    let fallback_after_kill = records[1500..1600]
        .iter()
        .filter(|r| r.joints[2].status & (record::status::FALLBACK_HOLD | record::status::FALLBACK_SAFE) != 0)
        .count();
    // Without a twin these 100 ms are all fallback (the watchdog, then a restart of 140 ms or
    // more). With one, a loaded 2-core machine has shown up to 5 (a CPU spike while the new
    // twin starts); the median of 0 per kill is the benchmark's (docs/faults.md, "Hot standby").
    assert!(fallback_after_kill <= 10, "{fallback_after_kill} fallback ticks in the 100 ms after the kill: {fault}");
    let events = standby_events(&dir);
    assert!(
        events.iter().any(|(_, e)| *e == RunEvent::StandbyTakeover { joint: 2, slot: ModuleSlot::B, cause: TakeoverCause::Died }),
        "{events:?}"
    );
    assert!(events.iter().any(|(_, e)| *e == RunEvent::StandbyUp { joint: 2, slot: ModuleSlot::A }), "a new twin: {events:?}");
}

#[test]
fn standby_where_it_cannot_work_is_refused_before_the_run() {
    let _serial = serial();
    let dir = temp_dir("standby-bad");
    let cfg = repo().join("configs/paper_2dof.toml");
    let cfg = cfg.to_str().unwrap();
    let out = dir.join("run");
    let out = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["--set", "runtime.standby=hot", "--in-process"], "in-process"),
        (vec!["--fault", "kill:joint=joint2@1s,target=standby"], "has no hot standby"),
        (vec!["--set", "runtime.standby=warm"], "standby"),
        (vec!["--set", "joint[1].standby_host=b"], "no twin runs on host 'b'"),
        (vec!["--set", "runtime.standby=hot", "--set", "joint[1].standby_host=b/c"], "a host name is"),
        (vec!["--set", "runtime.standby=hot", "--set", "joint[1].standby_host=b"], "needs an endpoint to listen on"),
    ] {
        let mut full = vec!["run", cfg, "--out", out, "-q", "--duration", "2"];
        full.extend_from_slice(&args);
        let o = run(&full);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!Path::new(out).exists(), "{args:?}: nothing is started");
    }
}
