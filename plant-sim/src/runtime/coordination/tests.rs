//! Every fault kind and every restart path of the coordination core, without a process.

use super::*;
use crate::runtime::engine::RejectReason;
use mrm_protocol::events::{AgentSignal, Comeback};
use mrm_protocol::faults::{CorruptValue, RestartPolicy, RestartSpec};

const PERIOD: f64 = 1e-3;

fn fault(id: usize, kind: FaultKind, joint: usize, start_tick: u64, end_tick: u64) -> FaultSpec {
    FaultSpec {
        id,
        kind,
        joint,
        start_tick,
        end_tick,
        delay_s: 0.003,
        jitter_s: 0.0,
        probability: 1.0,
        value: CorruptValue::Nan,
        target: Default::default(),
    }
}

fn restart(policy: RestartPolicy) -> RestartSpec {
    RestartSpec { policy, max_restarts: 2, window_s: 60.0, delay_s: 0.01, backoff: 2.0 }
}

fn plan(faults: Vec<FaultSpec>, policy: RestartPolicy) -> FaultPlan {
    FaultPlan { faults, restart: vec![restart(policy); 2] }
}

fn started(mode: RunMode, plan: &FaultPlan) -> Coordinator {
    let mut c = Coordinator::new(2, mode, PERIOD, 42, plan);
    c.ready_at_startup(0);
    assert!(!c.all_ready());
    c.ready_at_startup(1);
    assert!(c.all_ready());
    c.start(0);
    assert_eq!(c.joints_up_mask(), 0b11);
    c
}

fn cmd(j: usize, tick: u64) -> JointCommand {
    JointCommand { tick, joint: j as u32, torque_nm: tick as f64, ..Default::default() }
}

fn ready(j: usize) -> JointCommand {
    JointCommand { tick: u64::MAX, joint: j as u32, flags: COMMAND_READY, ..Default::default() }
}

fn events(c: &mut Coordinator) -> Vec<RunEvent> {
    c.drain_events().collect()
}

/// The events of fault `f` starting (with the signal it asks for, if any).
fn starts(f: usize, joint: usize, fault_kind: FaultKind, signal: Option<AgentSignal>) -> Vec<RunEvent> {
    let mut e = vec![RunEvent::FaultStarted { fault: f, joint, fault_kind }];
    e.extend(signal.map(|signal| RunEvent::RequestSignal { joint, signal, fault: f, slot: mrm_protocol::ModuleSlot::A }));
    e
}

/// The events of fault `f` ending.
fn ends(f: usize, joint: usize, fault_kind: FaultKind, signal: Option<AgentSignal>) -> Vec<RunEvent> {
    let mut e = vec![RunEvent::FaultEnded { fault: f, joint, fault_kind }];
    e.extend(signal.map(|signal| RunEvent::RequestSignal { joint, signal, fault: f, slot: mrm_protocol::ModuleSlot::A }));
    e
}

/// One lockstep tick in which every joint that receives a measurement answers at once (as the
/// in-process runner does); returns the slots.
fn lockstep_tick(c: &mut Coordinator, k: u64) -> Vec<Slot> {
    c.begin_tick(k, k * 1_000_000);
    for j in 0..c.joints() {
        if c.restore_due(j, k) == RestoreDue::Now {
            c.restored(j, true, k * 1_000_000);
        }
    }
    c.begin_lockstep_tick();
    for j in 0..c.joints() {
        if c.receives_measurements(j) && c.arrival(j, &cmd(j, k), k, k * 1_000_000) == Arrival::Accepted && c.awaits_answer(j) {
            c.answer_lockstep(j, k, Slot::Command(cmd(j, k)));
        }
    }
    assert!(c.all_answered());
    c.slots().to_vec()
}

fn applied(slot: Slot) -> Option<u64> {
    match slot {
        Slot::Command(c) => Some(c.tick),
        _ => None,
    }
}

#[test]
fn a_lockstep_stall_withholds_measurements_for_its_window_and_signals_stop_and_continue() {
    let p = plan(vec![fault(0, FaultKind::Stall, 1, 3, 6)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    let mut joint1 = Vec::new();
    for k in 0..8 {
        joint1.push((applied(lockstep_tick(&mut c, k)[1]), c.receives_measurements(1)));
        if k == 3 {
            assert_eq!(c.presence(1), Presence::Stalled);
            assert_eq!(events(&mut c), starts(0, 1, FaultKind::Stall, Some(AgentSignal::Stop)));
            assert_eq!(c.joints_up_mask(), 0b01);
        }
        if k == 6 {
            assert_eq!(events(&mut c), ends(0, 1, FaultKind::Stall, Some(AgentSignal::Continue)));
        }
    }
    let expected: Vec<(Option<u64>, bool)> =
        (0..8).map(|k| if (3..6).contains(&k) { (None, false) } else { (Some(k), true) }).collect();
    assert_eq!(joint1, expected);
    assert!(c.deterministic(), "a planned stall is part of the plan");
}

#[test]
fn a_realtime_stall_only_signals_the_supervisor() {
    let p = plan(vec![fault(0, FaultKind::Stall, 0, 2, 4)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Realtime, &p);
    for k in 0..5 {
        c.begin_tick(k, 0);
        assert_eq!(c.presence(0), Presence::Up, "realtime: the watchdog and deadlines see the stall");
    }
    let expected =
        [starts(0, 0, FaultKind::Stall, Some(AgentSignal::Stop)), ends(0, 0, FaultKind::Stall, Some(AgentSignal::Continue))]
            .concat();
    assert_eq!(events(&mut c), expected);
}

#[test]
fn a_lockstep_kill_holds_the_joint_down_for_the_restart_delay_and_resumes_it_warm() {
    let p = plan(vec![fault(0, FaultKind::Kill, 0, 5, 6)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    for k in 0..5 {
        lockstep_tick(&mut c, k);
    }
    c.begin_tick(5, 0);
    // 10 ms at 1 ms per tick.
    assert_eq!(c.presence(0), Presence::Killed { resume_at: Some(15) });
    assert_eq!(events(&mut c), starts(0, 0, FaultKind::Kill, Some(AgentSignal::Kill)));
    for k in 6..15 {
        assert_eq!(c.restore_due(0, k), RestoreDue::No);
    }
    assert_eq!(c.restore_due(0, 15), RestoreDue::AwaitAgent, "the restarted agent has not announced itself");
    assert_eq!(c.arrival(0, &ready(0), 9, 0), Arrival::Ready);
    assert_eq!(c.presence(0), Presence::Killed { resume_at: Some(15) }, "a READY while killed does not resume early");
    assert_eq!(c.restore_due(0, 14), RestoreDue::No);
    assert_eq!(c.restore_due(0, 15), RestoreDue::Now);
    c.restored(0, true, 0);
    assert_eq!(c.presence(0), Presence::Up);
    assert_eq!(events(&mut c), vec![RunEvent::JointUp { joint: 0, how: Comeback::Warm }]);
    assert!(c.deterministic());
}

#[test]
fn a_lockstep_kill_without_restart_keeps_the_joint_down_for_good() {
    for policy in [RestartPolicy::Never] {
        let p = plan(vec![fault(0, FaultKind::Kill, 1, 2, 3)], policy);
        let mut c = started(RunMode::Lockstep, &p);
        for k in 0..40 {
            let slots = lockstep_tick(&mut c, k);
            assert_eq!(applied(slots[1]).is_some(), k < 2, "tick {k}");
        }
        assert_eq!(c.presence(1), Presence::Killed { resume_at: None });
    }
}

#[test]
fn repeated_lockstep_kills_back_off_until_the_restart_limit() {
    let p = plan(
        vec![
            fault(0, FaultKind::Kill, 0, 10, 11),
            fault(1, FaultKind::Kill, 0, 100, 101),
            fault(2, FaultKind::Kill, 0, 200, 201),
        ],
        RestartPolicy::Always,
    );
    let mut c = started(RunMode::Lockstep, &p);
    let mut resumes = Vec::new();
    for k in 0..300 {
        if c.restore_due(0, k) == RestoreDue::AwaitAgent {
            c.arrival(0, &ready(0), k, 0);
        }
        lockstep_tick(&mut c, k);
        if let Presence::Killed { resume_at } = c.presence(0)
            && [10, 100, 200].contains(&k)
        {
            resumes.push(resume_at);
        }
    }
    // 10 ms, then 20 ms (backoff 2), then the limit of 2 restarts within 60 s.
    assert_eq!(resumes, vec![Some(20), Some(120), None]);
}

#[test]
fn a_restarted_agent_that_does_not_come_back_is_given_up_and_the_run_is_not_deterministic() {
    let p = plan(vec![fault(0, FaultKind::Kill, 0, 1, 2)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    c.begin_tick(0, 0);
    c.begin_tick(1, 0);
    assert_eq!(c.restore_due(0, 11), RestoreDue::AwaitAgent);
    c.restart_missed(0);
    assert_eq!(c.presence(0), Presence::Killed { resume_at: None });
    assert!(!c.deterministic());
}

#[test]
fn a_lockstep_drop_loses_the_answers_of_its_window() {
    let p = plan(vec![fault(0, FaultKind::Drop, 0, 2, 4)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    let got: Vec<Option<u64>> = (0..6).map(|k| applied(lockstep_tick(&mut c, k)[0])).collect();
    assert_eq!(got, vec![Some(0), Some(1), None, None, Some(4), Some(5)]);
}

#[test]
fn a_lockstep_delay_applies_each_answer_its_delay_later_and_the_newest_wins_after_the_window() {
    let p = plan(vec![fault(0, FaultKind::Delay, 1, 2, 6)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    let got: Vec<Option<u64>> = (0..9).map(|k| applied(lockstep_tick(&mut c, k)[1])).collect();
    // 3 ms = 3 ticks: the answer of tick 2 applies at tick 5; after the window the fresh answer
    // supersedes what is still held.
    assert_eq!(got, vec![Some(0), Some(1), None, None, None, Some(2), Some(6), Some(7), Some(8)]);
}

#[test]
fn a_rejected_answer_passes_the_delay_shim_unchanged() {
    let p = plan(vec![fault(0, FaultKind::Delay, 0, 0, 10)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    c.begin_tick(0, 0);
    c.begin_lockstep_tick();
    c.arrival(0, &cmd(0, 0), 0, 0);
    c.answer_lockstep(0, 0, Slot::Rejected { reason: RejectReason::NotFinite, torque_nm: f64::INFINITY });
    assert_eq!(c.slots()[0], Slot::Rejected { reason: RejectReason::NotFinite, torque_nm: f64::INFINITY });
    c.answer_lockstep(0, 0, Slot::Command(cmd(0, 0)));
    assert_eq!(
        c.slots()[0],
        Slot::Rejected { reason: RejectReason::NotFinite, torque_nm: f64::INFINITY },
        "only the first answer of a tick counts"
    );
}

#[test]
fn a_corrupt_fault_is_the_agents_business_and_only_marks_its_window() {
    let p = plan(vec![fault(0, FaultKind::Corrupt, 0, 1, 3)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    let got: Vec<Option<u64>> = (0..4).map(|k| applied(lockstep_tick(&mut c, k)[0])).collect();
    assert_eq!(got, vec![Some(0), Some(1), Some(2), Some(3)]);
    assert_eq!(events(&mut c), [starts(0, 0, FaultKind::Corrupt, None), ends(0, 0, FaultKind::Corrupt, None)].concat());
}

#[test]
fn the_lockstep_watchdog_declares_silent_joints_down_and_a_current_answer_brings_them_back() {
    let p = plan(vec![], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    c.begin_tick(0, 0);
    c.begin_lockstep_tick();
    c.arrival(0, &cmd(0, 0), 0, 0);
    c.answer_lockstep(0, 0, Slot::Command(cmd(0, 0)));
    assert!(!c.all_answered() && c.needs_reading(1) && !c.needs_reading(0));
    c.watchdog_lockstep(500.0);
    assert_eq!(c.slots()[1], Slot::Down);
    assert_eq!(events(&mut c), vec![RunEvent::JointDown { joint: 1, silent_ms: 500.0 }]);
    assert!(!c.deterministic());
    // Next tick: joint 1 still gets measurements and is read, but not awaited.
    c.begin_lockstep_tick();
    assert!(c.receives_measurements(1) && c.needs_reading(1) && !c.awaits_answer(1));
    assert_eq!(c.arrival(1, &cmd(1, 0), 2, 0), Arrival::Ignored, "an answer two ticks old");
    assert_eq!(c.arrival(1, &cmd(1, 1), 2, 0), Arrival::Accepted, "answering the previous tick: recovered");
    assert_eq!(c.presence(1), Presence::Up);
    assert_eq!(events(&mut c), vec![RunEvent::JointUp { joint: 1, how: Comeback::Recovered }]);
    assert_eq!(c.slots()[1], Slot::Down, "it rejoins with the next tick");
}

#[test]
fn an_unplanned_restart_is_served_as_soon_as_the_agent_is_ready() {
    let p = plan(vec![], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    // An agent that announces READY while up was restarted behind the plant's back.
    assert_eq!(c.arrival(0, &ready(0), 3, 0), Arrival::Ready);
    assert_eq!(c.presence(0), Presence::Down);
    assert!(!c.deterministic());
    assert_eq!(c.restore_due(0, 3), RestoreDue::Now);
    c.restored(0, false, 0);
    assert_eq!(events(&mut c), vec![RunEvent::JointUp { joint: 0, how: Comeback::Cold }]);
    // A death reported by the supervisor.
    c.slot_died(1, ModuleSlot::A);
    assert_eq!(c.presence(1), Presence::Down);
    assert_eq!(c.restore_due(1, 4), RestoreDue::No, "not before its READY");
    c.arrival(1, &ready(1), 4, 0);
    assert_eq!(c.restore_due(1, 4), RestoreDue::Now);
}

#[test]
fn a_death_during_a_planned_kill_is_expected() {
    let p = plan(vec![fault(0, FaultKind::Kill, 0, 0, 1)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Lockstep, &p);
    c.begin_tick(0, 0);
    c.slot_died(0, ModuleSlot::A);
    assert!(matches!(c.presence(0), Presence::Killed { .. }));
    assert!(c.deterministic());
}

#[test]
fn realtime_applies_the_newest_available_command_and_counts_deadline_misses() {
    let p = plan(vec![fault(0, FaultKind::Delay, 0, 10, 20)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Realtime, &p);
    assert!(c.realtime_awaits(0, 0) && !c.realtime_all_received(0));
    c.offer_realtime(0, cmd(0, 0), 100);
    c.offer_realtime(1, cmd(1, 0), 100);
    assert!(c.realtime_all_received(0) && !c.realtime_awaits(0, 0) && c.realtime_awaits(0, 1));
    assert_eq!(c.pick_realtime(0, 0, 200).map(|c| c.tick), Some(0));
    assert_eq!(c.pick_realtime(1, 0, 200).map(|c| c.tick), Some(0));
    // Nothing for tick 1; the old command is not applied twice.
    assert_eq!(c.pick_realtime(0, 1, 300), None);
    // Late: the answer of tick 2 is applied over tick 3 (a miss).
    c.offer_realtime(0, cmd(0, 2), 400);
    assert_eq!(c.pick_realtime(0, 3, 500).map(|c| c.tick), Some(2));
    // Inside the delay window the command of tick 10 is available 3 ms after its arrival.
    c.offer_realtime(0, cmd(0, 10), 1_000_000);
    assert_eq!(c.pick_realtime(0, 10, 3_999_999), None);
    assert_eq!(c.pick_realtime(0, 10, 4_000_000).map(|c| c.tick), Some(10));
    assert_eq!(c.deadline_misses().collect::<Vec<_>>(), vec![3, 0]);
}

#[test]
fn realtime_waits_only_for_joints_that_answered_the_previous_tick() {
    let p = plan(vec![], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Realtime, &p);
    for j in 0..2 {
        c.offer_realtime(j, cmd(j, 0), 100);
    }
    // Tick 1: joint 0 answers, joint 1 falls silent (a stall).
    c.offer_realtime(0, cmd(0, 1), 1_100);
    assert!(c.realtime_awaits(1, 1) && !c.realtime_all_received(1), "one miss could be a late answer");
    // Tick 2: joint 1 missed tick 1, so the tick does not wait for it; joint 0 still counts.
    assert!(!c.realtime_awaits(1, 2) && c.realtime_awaits(0, 2));
    c.offer_realtime(0, cmd(0, 2), 2_100);
    assert!(c.realtime_all_received(2), "the silent joint does not hold the others' tick");
    // Its late answer is taken, and from then on it is waited for again.
    c.offer_realtime(1, cmd(1, 2), 2_900);
    assert!(c.realtime_awaits(1, 3));
    assert_eq!(c.pick_realtime(1, 2, 3_000).map(|c| c.tick), Some(2));
}

#[test]
fn a_fault_window_lasts_until_its_joint_is_back_and_its_misses_are_kept_apart() {
    let p = plan(vec![fault(0, FaultKind::Kill, 1, 2, 3), fault(1, FaultKind::Delay, 0, 10, 12)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Realtime, &p);
    let tick = |c: &mut Coordinator, k: u64, answer: [bool; 2]| {
        c.begin_tick(k, k * 1_000_000);
        for j in 0..2 {
            if answer[j] {
                c.offer_realtime(j, cmd(j, k), k * 1_000_000 + 100);
            }
            let _ = c.pick_realtime(j, k, k * 1_000_000 + 200);
        }
    };
    tick(&mut c, 0, [true, true]);
    tick(&mut c, 1, [true, true]);
    assert_eq!(c.disturbing(), None);
    // The kill at tick 2: the window stays open past its end tick while the joint is away.
    tick(&mut c, 2, [true, false]);
    assert_eq!(c.disturbing(), Some(0));
    c.slot_died(1, ModuleSlot::A);
    for k in 3..6 {
        tick(&mut c, k, [k != 4, false]);
        assert_eq!(c.disturbing(), Some(0), "tick {k}: joint 1 is not back");
    }
    c.restored(1, true, 6_000_000);
    tick(&mut c, 6, [true, true]);
    assert_eq!(c.disturbing(), None);
    tick(&mut c, 7, [true, true]);
    let (windows, outside) = c.miss_ledgers();
    // Window of the kill: ticks 2..=5; joint 0 missed tick 4, joint 1 every tick.
    assert_eq!((windows[0].ticks, windows[0].misses.clone()), (4, vec![1, 4]));
    assert_eq!((outside.ticks, outside.misses.clone()), (4, vec![0, 0]));
    assert_eq!(windows[1].ticks, 0, "the delay has not started");
}

#[test]
fn a_realtime_drop_loses_the_command_but_not_the_arrival() {
    let p = plan(vec![fault(0, FaultKind::Drop, 1, 0, 5)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Realtime, &p);
    c.offer_realtime(1, cmd(1, 0), 0);
    assert!(!c.realtime_awaits(1, 0), "it arrived (the agent is alive)");
    assert_eq!(c.pick_realtime(1, 0, 1), None, "but was lost");
}

#[test]
fn the_realtime_watchdog_fires_after_the_silence_and_only_for_up_joints() {
    let p = plan(vec![], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Realtime, &p);
    c.arrival(0, &cmd(0, 0), 0, 1_000);
    assert!(!c.watchdog_realtime(0, 1_000 + 500_000_000, 500_000_000), "exactly the watchdog: not yet");
    assert!(c.watchdog_realtime(0, 1_001 + 500_000_000, 500_000_000));
    assert_eq!(c.presence(0), Presence::Down);
    let Some(RunEvent::JointDown { joint: 0, silent_ms }) = c.drain_events().next() else { panic!("no joint_down") };
    assert!((silent_ms - 500.000001).abs() < 1e-9, "silence in ms: {silent_ms}");
    assert!(!c.watchdog_realtime(0, u64::MAX, 1), "already down");
    assert!(!c.deterministic());
}

#[test]
fn faults_of_the_same_tick_are_scheduled_in_plan_order() {
    let p = plan(vec![fault(0, FaultKind::Drop, 1, 4, 8), fault(1, FaultKind::Stall, 0, 2, 4)], RestartPolicy::OnFailure);
    let mut c = started(RunMode::Realtime, &p);
    for k in 0..10 {
        c.begin_tick(k, 0);
    }
    let expected = [
        starts(1, 0, FaultKind::Stall, Some(AgentSignal::Stop)),
        starts(0, 1, FaultKind::Drop, None),
        ends(1, 0, FaultKind::Stall, Some(AgentSignal::Continue)),
        ends(0, 1, FaultKind::Drop, None),
    ]
    .concat();
    assert_eq!(events(&mut c), expected);
}

/// Two joints, joint 0 with a hot standby, started (the twin's READY is awaited too), no faults.
fn started_with_a_twin_on_joint_0(mode: RunMode) -> Coordinator {
    started_with_a_twin_on_joint_0_under(mode, plan(vec![], RestartPolicy::Never))
}

/// The same under plan `p`.
fn started_with_a_twin_on_joint_0_under(mode: RunMode, p: FaultPlan) -> Coordinator {
    let mut c = Coordinator::new(2, mode, PERIOD, 42, &p).with_standby(&[true, false]);
    c.ready_at_startup(0);
    c.ready_at_startup(1);
    assert!(!c.all_ready(), "the twin too");
    c.twin_ready_at_startup(0);
    assert!(c.all_ready());
    c.start(0);
    events(&mut c);
    c
}

/// Realtime, hot standby: a twin answer that differs from the active module's to the same
/// tick makes a resync due; once it is sent, twin answers older than it are not compared, an
/// equal answer ends the attempts, and three resyncs in a row without one end in a single
/// divergence report, after which the twin is no longer resynced.
#[test]
fn a_realtime_twin_that_parts_is_resynced_and_reported_diverged_only_after_three_tries() {
    let mut c = started_with_a_twin_on_joint_0(RunMode::Realtime);
    let parted = |k| JointCommand { torque_nm: -1.0, ..cmd(0, k) };
    let resynced = RunEvent::StandbyResynced { joint: 0, slot: mrm_protocol::ModuleSlot::B };
    c.active_answered(0, &cmd(0, 1));
    c.twin_arrival(0, &cmd(0, 1), 1, 0);
    assert!(!c.twin_resync_due(0), "equal answers");
    c.active_answered(0, &cmd(0, 2));
    c.twin_arrival(0, &parted(2), 2, 0);
    assert!(c.twin_resync_due(0));
    assert!(!c.twin_resync_due(1), "no standby there");
    c.twin_resynced(0, 3);
    assert_eq!(events(&mut c), vec![resynced.clone()]);
    c.twin_arrival(0, &parted(2), 3, 0);
    assert!(!c.twin_resync_due(0), "an answer from before the resync is not compared");
    c.active_answered(0, &cmd(0, 3));
    c.twin_arrival(0, &cmd(0, 3), 3, 0);
    assert!(!c.twin_resync_due(0), "in step again");
    // Three rounds of parting and resyncing with no equal answer between them, then a fourth.
    for k in 4..7 {
        c.active_answered(0, &cmd(0, k));
        c.twin_arrival(0, &parted(k), k, 0);
        assert!(c.twin_resync_due(0), "attempt at tick {k}");
        c.twin_resynced(0, k + 1);
        assert_eq!(events(&mut c), vec![resynced.clone()]);
    }
    c.active_answered(0, &cmd(0, 7));
    c.twin_arrival(0, &parted(7), 7, 0);
    assert!(!c.twin_resync_due(0), "no fourth attempt");
    assert_eq!(events(&mut c), vec![RunEvent::StandbyDiverged { joint: 0, slot: mrm_protocol::ModuleSlot::B }]);
    c.active_answered(0, &cmd(0, 8));
    c.twin_arrival(0, &parted(8), 8, 0);
    assert!(!c.twin_resync_due(0) && events(&mut c).is_empty(), "reported once, left so");
}

/// Lockstep, hot standby: a difference is reported at once and never resynced (lockstep
/// modules see the same measurements: a difference is a checkpoint that misses state).
#[test]
fn a_lockstep_twin_that_parts_is_reported_diverged_and_not_resynced() {
    let mut c = started_with_a_twin_on_joint_0(RunMode::Lockstep);
    c.begin_twin_tick();
    c.active_answered(0, &cmd(0, 0));
    c.twin_arrival(0, &JointCommand { torque_nm: -1.0, ..cmd(0, 0) }, 0, 0);
    assert!(!c.twin_resync_due(0));
    assert_eq!(events(&mut c), vec![RunEvent::StandbyDiverged { joint: 0, slot: mrm_protocol::ModuleSlot::B }]);
}

/// A fault on joint 0's twin, with `target = "standby"`.
fn on_the_twin(kind: FaultKind, start_tick: u64, end_tick: u64) -> FaultSpec {
    FaultSpec { target: mrm_protocol::faults::FaultTarget::Standby, ..fault(0, kind, 0, start_tick, end_tick) }
}

/// Lockstep, a drop on the twin's link: its answers are lost (the plant does not wait for
/// them, nothing is compared), the active module's are applied as they are, and a takeover at
/// a tick whose twin answer was lost gives the joint one missing answer instead of a down joint.
#[test]
fn a_drop_on_the_twins_link_loses_its_answers_and_a_silent_takeover_then_misses_one_tick() {
    let p = plan(vec![on_the_twin(FaultKind::Drop, 2, 6)], RestartPolicy::Never);
    let mut c = started_with_a_twin_on_joint_0_under(RunMode::Lockstep, p);
    let parted = |k| JointCommand { torque_nm: -1.0, ..cmd(0, k) };
    for k in 0..4 {
        c.begin_tick(k, 0);
        c.begin_lockstep_tick();
        // Inside the window a twin answer that differs is never seen, so never reported.
        c.twin_arrival(0, &if k < 2 { cmd(0, k) } else { parted(k) }, k, 0);
        c.answer_lockstep(0, k, Slot::Command(cmd(0, k)));
        c.answer_lockstep(1, k, Slot::Command(cmd(1, k)));
        assert!(c.all_answered(), "tick {k}: a lost twin answer is not waited for");
        assert_eq!(c.slots()[0], Slot::Command(cmd(0, k)), "the active module's command is untouched");
    }
    c.begin_tick(4, 0);
    c.begin_lockstep_tick();
    c.twin_arrival(0, &cmd(0, 4), 4, 0);
    c.answer_lockstep(1, 4, Slot::Command(cmd(1, 4)));
    assert!(!c.all_answered(), "the active module of joint 0 is silent");
    c.watchdog_lockstep(100.0);
    assert!(c.all_answered());
    assert_eq!(c.slots()[0], Slot::Missing, "the twin's answer to tick 4 was lost on its link");
    assert_eq!(c.presence(0), Presence::Up, "the twin took over: the joint is not down");
    let e = events(&mut c);
    assert!(e.contains(&RunEvent::StandbyTakeover { joint: 0, slot: mrm_protocol::ModuleSlot::B, cause: TakeoverCause::Silent }));
    assert!(!e.iter().any(|e| matches!(e, RunEvent::StandbyDiverged { .. } | RunEvent::JointDown { .. })), "{e:?}");
}

/// Realtime, a delay on the twin's link: a tick the active module misses is covered by the
/// twin only if the twin's answer to it has come through (3 ms later here), as without the
/// fault it is at once.
#[test]
fn a_delay_on_the_twins_link_holds_its_answers_back_so_they_cover_no_tick_until_due() {
    let ms = 1_000_000;
    for (faults, covered_at_once) in [(vec![], true), (vec![on_the_twin(FaultKind::Delay, 0, 100)], false)] {
        let mut c = started_with_a_twin_on_joint_0_under(RunMode::Realtime, plan(faults, RestartPolicy::Never));
        c.begin_tick(5, 5 * ms);
        c.twin_arrival(0, &cmd(0, 5), 5, 5 * ms);
        assert_eq!(c.pick_realtime(0, 5, 5 * ms + ms / 2).is_some(), covered_at_once);
        // Tick 6, the active module still silent: the delayed answer to tick 5 is due at 8 ms
        // and answers nothing now.
        c.twin_arrival(0, &cmd(0, 6), 6, 6 * ms);
        let late = c.pick_realtime(0, 6, 6 * ms + ms / 2);
        assert_eq!(late.map(|c| c.tick), covered_at_once.then_some(6));
        if !covered_at_once {
            // At 9 ms the newest due answer (tick 6, due at 9 ms) comes through.
            assert_eq!(c.pick_realtime(0, 6, 9 * ms).map(|c| c.tick), Some(6));
        }
    }
}
