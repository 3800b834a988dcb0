//! The coordination core of a run: who is answering, which fault acts at which tick, what a
//! joint's command goes through on its way to the plant, when a silent joint is declared down
//! and when a restarted one is served again.
//!
//! Pure: no I/O, no clock, no process. Time comes in as arguments (`now_ns`, monotonic), and
//! what the shells must do goes out as [`RunEvent`]s (for the log, and
//! [`RunEvent::RequestSignal`] for the supervisor) and as return values. Three shells drive the same [`Coordinator`]: the plant's lockstep and
//! realtime loops over iceoryx2 (`runtime::process`) and the supervisor's in-process runner.
//!
//! Per joint, [`Presence`] is the state machine:
//!
//! ```text
//!            start()                 watchdog / agent died / unplanned READY
//!   Down ─────────────▶ Up ───────────────────────────────────────────────▶ Down
//!    ▲  READY + restore()│ ▲  stall ends (lockstep)          current answer │
//!    └───────────────────┘ │                        (hung agent recovered) ▼
//!                          └──────────── Stalled ◀── stall starts          Up
//!   Up ── kill (lockstep) ──▶ Killed { resume_at } ── resume tick + READY ──▶ Up
//! ```
//!
//! Allocation: everything is sized at construction ([`Coordinator::new`]); the per-tick calls
//! allocate nothing while the event queue stays within its capacity.

pub mod shims;
pub mod standby;

use mrm_protocol::events::{AgentSignal, Comeback, RunEvent, TakeoverCause};
use mrm_protocol::faults::{FaultKind, FaultPlan, FaultSpec, FaultTarget, RestartBudget, RestartDecision};
use mrm_protocol::{COMMAND_READY, JointCommand, ModuleSlot, RunMode};

use super::engine::Slot;
use shims::{DelayLine, Delayed, Transit};
pub use standby::TwinPresence;

/// Where a joint's agent stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Presence {
    /// Answering every tick.
    Up,
    /// Planned stall (lockstep): no measurements, fallback until the window ends.
    Stalled,
    /// Planned kill (lockstep): down; at `resume_at` the plant waits for the restarted agent
    /// (`None`: the restart policy does not bring it back).
    Killed {
        /// Tick at which the restarted agent is served again.
        resume_at: Option<u64>,
    },
    /// Unplanned: watchdog or death. Resumes on a READY (restart) or a current answer (recovery).
    Down,
}

/// What a command (or a READY) that arrived for a joint means.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arrival {
    /// A READY announcement: the agent (re)started.
    Ready,
    /// From an agent the plant does not listen to now (stalled, killed, or answering an old
    /// tick while down): ignored.
    Ignored,
    /// A command to use.
    Accepted,
}

/// Whether a joint's agent must be served a restore at this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RestoreDue {
    /// Nothing to do.
    No,
    /// Its restarted agent is ready: send the restore now.
    Now,
    /// A planned kill's resume tick, and the restarted agent is not ready yet: wait for it.
    AwaitAgent,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Edge {
    Start,
    End,
}

/// Per-joint state.
#[derive(Clone, Debug)]
struct JointState {
    presence: Presence,
    /// A READY arrived since the agent went away.
    ready: bool,
    /// Lockstep: nothing more is awaited from this joint at this tick.
    answered: bool,
    delay: DelayLine,
    /// Planned kills (lockstep), in simulated seconds.
    restarts: Option<RestartBudget>,
    /// Realtime: the tick of the last applied command.
    last_applied_tick: Option<u64>,
    /// Realtime: the newest tick a command was received for.
    received_tick: Option<u64>,
    /// When the agent was last heard of, ns.
    last_seen_ns: u64,
    deadline_misses: u64,
}

/// See the module documentation.
#[derive(Clone, Debug)]
pub struct Coordinator {
    mode: RunMode,
    period_s: f64,
    seed: u64,
    faults: Vec<FaultSpec>,
    /// (tick, fault index, edge), sorted: the schedule, consumed in order.
    edges: Vec<(u64, usize, Edge)>,
    next_edge: usize,
    joints: Vec<JointState>,
    /// What each joint contributes to the tick being assembled (lockstep), or to the tick
    /// being stepped (realtime); the engine consumes it as is.
    slots: Vec<Slot>,
    deterministic: bool,
    events: Vec<RunEvent>,
    /// The fault whose window the current tick is in (realtime collateral accounting).
    disturbing: Option<usize>,
    /// Whether the joint of that fault has been seen not up since it started (a kill's window
    /// lasts until the restarted agent is back).
    window_left_up: bool,
    /// Per fault, the ticks of its window and every joint's deadline misses in it.
    windows: Vec<MissLedger>,
    /// The same outside every fault window: the run's own fault-free baseline.
    baseline: MissLedger,
    /// Per joint, its hot standby ([`standby`]), if it has one.
    standby: Vec<Option<standby::Standby>>,
    /// The tick of the last [`Coordinator::begin_tick`].
    tick: u64,
}

/// Realtime deadline misses over a set of ticks (a fault's window, or the ticks outside every
/// window): the raw counts behind `summary.json`'s collateral damage.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct MissLedger {
    /// Ticks counted.
    pub ticks: u64,
    /// Deadline misses per joint over those ticks.
    pub misses: Vec<u64>,
}

impl Coordinator {
    /// The coordination of `n` joints under `plan`, every joint down until [`Coordinator::start`].
    pub fn new(n: usize, mode: RunMode, period_s: f64, seed: u64, plan: &FaultPlan) -> Coordinator {
        let mut edges: Vec<(u64, usize, Edge)> = plan
            .faults
            .iter()
            .enumerate()
            .flat_map(|(i, f)| [(f.start_tick, i, Edge::Start), (f.end_tick, i, Edge::End)])
            .collect();
        // At one tick, the faults on a hot standby's twin act first: "kill the active module
        // and its twin at 6 s" kills both processes that run at 6 s.
        let rank = |i: usize| u8::from(plan.faults[i].target != mrm_protocol::faults::FaultTarget::Standby);
        edges.sort_by_key(|&(tick, i, edge)| (tick, rank(i), i, edge));
        let joints = (0..n)
            .map(|j| JointState {
                presence: Presence::Down,
                ready: false,
                answered: false,
                delay: DelayLine::default(),
                restarts: plan.restart.get(j).copied().map(RestartBudget::new),
                last_applied_tick: None,
                received_tick: None,
                last_seen_ns: 0,
                deadline_misses: 0,
            })
            .collect();
        Coordinator {
            mode,
            period_s,
            seed,
            faults: plan.faults.clone(),
            edges,
            next_edge: 0,
            joints,
            slots: vec![Slot::Missing; n],
            deterministic: true,
            events: Vec::with_capacity(16 * n + 64),
            disturbing: None,
            window_left_up: false,
            windows: vec![MissLedger { ticks: 0, misses: vec![0; n] }; plan.faults.len()],
            baseline: MissLedger { ticks: 0, misses: vec![0; n] },
            standby: vec![None; n],
            tick: 0,
        }
    }

    /// The fault whose window tick being run is in: from its start until it has ended and its
    /// joint is up again (a killed agent's window lasts until its restart is restored), or until
    /// the next fault starts. `None` outside every window.
    pub fn disturbing(&self) -> Option<usize> {
        self.disturbing
    }

    /// The faulted joint of fault `i`.
    pub fn fault_joint(&self, i: usize) -> usize {
        self.faults[i].joint
    }

    /// Realtime deadline misses per fault window (plan order) and outside every window.
    pub fn miss_ledgers(&self) -> (&[MissLedger], &MissLedger) {
        (&self.windows, &self.baseline)
    }

    fn update_disturbing(&mut self, k: u64) {
        if let Some(i) = self.disturbing {
            let f = self.faults[i];
            let up = self.joints[f.joint].presence == Presence::Up;
            self.window_left_up |= !up;
            let back = up && (f.kind != FaultKind::Kill || self.window_left_up);
            if k >= f.end_tick && back {
                self.disturbing = None;
            }
        }
    }

    /// The run's time domain.
    pub fn mode(&self) -> RunMode {
        self.mode
    }

    /// Joints.
    pub fn joints(&self) -> usize {
        self.joints.len()
    }

    /// Where joint `j`'s agent stands.
    pub fn presence(&self, j: usize) -> Presence {
        self.joints[j].presence
    }

    /// Whether a READY arrived from joint `j` since its agent went away.
    pub fn is_ready(&self, j: usize) -> bool {
        self.joints[j].ready
    }

    /// Whether every joint has announced READY (both slots of a joint with a hot standby).
    pub fn all_ready(&self) -> bool {
        self.joints.iter().all(|s| s.ready) && self.twins_ready()
    }

    /// Whether nothing unplanned happened (no watchdog trip, no unexpected death or restart).
    pub fn deterministic(&self) -> bool {
        self.deterministic
    }

    /// Realtime deadline misses per joint so far.
    pub fn deadline_misses(&self) -> impl Iterator<Item = u64> + '_ {
        self.joints.iter().map(|s| s.deadline_misses)
    }

    /// Bit j set when joint j (< 64) is up.
    pub fn joints_up_mask(&self) -> u64 {
        self.joints.iter().enumerate().filter(|(j, s)| s.presence == Presence::Up && *j < 64).fold(0, |m, (j, _)| m | 1 << j)
    }

    /// The events since the last call, in order.
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, RunEvent> {
        self.events.drain(..)
    }

    fn emit(&mut self, event: RunEvent) {
        self.events.push(event);
    }

    /// Whether the plant publishes joint `j`'s measurements.
    pub fn receives_measurements(&self, j: usize) -> bool {
        matches!(self.joints[j].presence, Presence::Up | Presence::Down)
    }

    /// A READY from joint `j` during start-up.
    pub fn ready_at_startup(&mut self, j: usize) {
        self.joints[j].ready = true;
    }

    /// Every agent reported ready: all joints are up, heard of at `now_ns`.
    pub fn start(&mut self, now_ns: u64) {
        for s in &mut self.joints {
            s.presence = Presence::Up;
            s.ready = false;
            s.last_seen_ns = now_ns;
        }
        self.start_twins();
    }

    /// Starts and ends the planned faults of tick `k` (call once per tick, in order): events
    /// for the log, [`RunEvent::RequestSignal`]s for the supervisor, and (lockstep) the planned
    /// presence of the joint. A kill consults the joint's restart budget in simulated time.
    pub fn begin_tick(&mut self, k: u64, now_ns: u64) {
        let lockstep = self.mode == RunMode::Lockstep;
        self.tick = k;
        while let Some(&(tick, i, edge)) = self.edges.get(self.next_edge) {
            if tick > k {
                break;
            }
            self.next_edge += 1;
            let f = self.faults[i];
            let j = f.joint;
            let slot = self.fault_slot(&f);
            let signal = |signal| RunEvent::RequestSignal { joint: j, signal, fault: f.id, slot };
            match edge {
                Edge::Start => {
                    self.disturbing = Some(i);
                    self.window_left_up = false;
                    self.emit(RunEvent::FaultStarted { fault: f.id, joint: j, fault_kind: f.kind });
                    let handled = match f.kind {
                        FaultKind::Kill => self.standby_kill(&f, k),
                        FaultKind::Stall => self.standby_stall_start(&f),
                        _ => false,
                    };
                    match f.kind {
                        _ if handled => {}
                        FaultKind::Kill => {
                            self.emit(signal(AgentSignal::Kill));
                            if lockstep {
                                self.plan_restart(j, k);
                            }
                        }
                        FaultKind::Stall => {
                            self.emit(signal(AgentSignal::Stop));
                            if lockstep && self.joints[j].presence == Presence::Up {
                                self.joints[j].presence = Presence::Stalled;
                            }
                        }
                        _ => {}
                    }
                }
                Edge::End => {
                    self.emit(RunEvent::FaultEnded { fault: f.id, joint: j, fault_kind: f.kind });
                    if f.kind == FaultKind::Stall && !self.standby_stall_end(&f, k) {
                        self.emit(signal(AgentSignal::Continue));
                        let s = &mut self.joints[j];
                        if s.presence == Presence::Stalled {
                            s.presence = Presence::Up;
                            s.last_seen_ns = now_ns;
                        }
                    }
                }
            }
        }
        self.update_disturbing(k);
    }

    /// A planned kill at tick `k` (lockstep): the joint is down until the restart delay has
    /// passed in simulated time, if its budget grants a restart.
    fn plan_restart(&mut self, j: usize, k: u64) {
        let period = self.period_s;
        let slot = self.active_slot(j);
        let resume_at = self.budget_mut(j, slot).and_then(|b| match b.request(k as f64 * period, true) {
            RestartDecision::Restart { delay_s, .. } => Some(k + ((delay_s / period).round() as u64).max(1)),
            RestartDecision::PolicyForbids | RestartDecision::LimitExceeded => None,
        });
        let s = &mut self.joints[j];
        s.ready = false;
        s.presence = Presence::Killed { resume_at };
    }

    /// Whether joint `j` must be served a restore at tick `k`: an unplanned restart as soon as
    /// its agent is ready; a planned kill exactly at its resume tick.
    pub fn restore_due(&self, j: usize, k: u64) -> RestoreDue {
        let s = &self.joints[j];
        match s.presence {
            Presence::Down if s.ready => RestoreDue::Now,
            Presence::Killed { resume_at: Some(at) } if at == k => {
                if s.ready {
                    RestoreDue::Now
                } else {
                    RestoreDue::AwaitAgent
                }
            }
            _ => RestoreDue::No,
        }
    }

    /// The shell sent joint `j`'s restore (`warm`: with its checkpoint): the joint is up.
    pub fn restored(&mut self, j: usize, warm: bool, now_ns: u64) {
        let s = &mut self.joints[j];
        s.presence = Presence::Up;
        s.ready = false;
        s.last_seen_ns = now_ns;
        s.delay.clear();
        self.emit(RunEvent::JointUp { joint: j, how: if warm { Comeback::Warm } else { Comeback::Cold } });
        self.mark_back(j);
    }

    /// Joint `j` is back after being away. A realtime kill leaves the joint "up" until its new
    /// agent announces itself: coming back is what ends its fault window.
    fn mark_back(&mut self, j: usize) {
        if self.disturbing.is_some_and(|i| self.faults[i].joint == j) {
            self.window_left_up = true;
        }
    }

    /// The shell waited for the restarted agent of a planned kill and it did not come (the
    /// supervisor's policy or a failed start): the joint stays down for the rest of the run.
    pub fn restart_missed(&mut self, j: usize) {
        self.joints[j].presence = Presence::Killed { resume_at: None };
        self.deterministic = false;
    }

    /// The supervisor reports that the process in `slot` of joint `j` died (an unplanned
    /// exit): with a hot standby, the twin takes over (or the twin is down); else joint `j`
    /// is down.
    pub fn slot_died(&mut self, j: usize, slot: ModuleSlot) {
        match self.standby_died(j, slot) {
            standby::StandbyDeath::Handled => {
                self.deterministic = false;
                return;
            }
            standby::StandbyDeath::Expected => return,
            standby::StandbyDeath::NoStandby => {}
        }
        if slot != self.active_slot(j) {
            return;
        }
        let s = &mut self.joints[j];
        if !matches!(s.presence, Presence::Killed { .. }) {
            s.presence = Presence::Down;
            s.ready = false;
            self.deterministic = false;
            self.emit(RunEvent::JointDown { joint: j, silent_ms: 0.0 });
        }
    }

    /// Something arrived from joint `j` while the plant assembles tick `tick` (lockstep) or
    /// collects answers to it (realtime), at `now_ns`.
    pub fn arrival(&mut self, j: usize, cmd: &JointCommand, tick: u64, now_ns: u64) -> Arrival {
        let s = &mut self.joints[j];
        s.last_seen_ns = now_ns;
        if cmd.flags & COMMAND_READY != 0 {
            if s.presence == Presence::Up {
                // Restarted behind our back: it has not seen this tick's measurement.
                self.deterministic = false;
                if self.active_restarted(j) {
                    return Arrival::Ready;
                }
                let s = &mut self.joints[j];
                s.presence = Presence::Down;
            }
            self.joints[j].ready = true;
            return Arrival::Ready;
        }
        match s.presence {
            Presence::Up => Arrival::Accepted,
            Presence::Down if cmd.tick >= tick.saturating_sub(1) => {
                // A hung agent answering again: recovered.
                s.presence = Presence::Up;
                self.emit(RunEvent::JointUp { joint: j, how: Comeback::Recovered });
                self.mark_back(j);
                Arrival::Accepted
            }
            _ => Arrival::Ignored,
        }
    }

    // ---- lockstep ----

    /// Lockstep: tick `k` is being assembled. Joints not up contribute their fallback (missing,
    /// or down); up joints are awaited.
    pub fn begin_lockstep_tick(&mut self) {
        for (s, slot) in self.joints.iter_mut().zip(&mut self.slots) {
            *slot = if s.presence == Presence::Down { Slot::Down } else { Slot::Missing };
            s.answered = s.presence != Presence::Up;
        }
        self.begin_twin_tick();
    }

    /// Lockstep: whether joint `j`'s command queue must be read (an awaited answer, or a
    /// joint that is not up and may announce READY or recover).
    pub fn needs_reading(&self, j: usize) -> bool {
        let s = &self.joints[j];
        !s.answered || s.presence != Presence::Up
    }

    /// Lockstep: whether the first answer of joint `j` to this tick is still awaited.
    pub fn awaits_answer(&self, j: usize) -> bool {
        !self.joints[j].answered
    }

    /// Lockstep: joint `j`'s first accepted answer to tick `k`, validated by the engine into
    /// `slot`, goes through the drop and delay shims (deterministic in ticks).
    pub fn answer_lockstep(&mut self, j: usize, k: u64, slot: Slot) {
        if self.joints[j].answered {
            return;
        }
        if let Slot::Command(c) = &slot {
            self.active_answered(j, c);
        }
        let s = &mut self.joints[j];
        s.answered = true;
        self.slots[j] = match shims::transit(&self.faults, self.seed, j, FaultTarget::Active, k) {
            Transit::Dropped => Slot::Missing,
            transit => match slot {
                Slot::Command(cmd) => match transit {
                    Transit::Delayed(d) => {
                        s.delay.push(Delayed { due_tick: k + (d / self.period_s).round() as u64, due_ns: 0, cmd });
                        s.delay.take_newest(|e| e.due_tick <= k).map(Slot::Command).unwrap_or(Slot::Missing)
                    }
                    _ => {
                        // After a delay window the newest command (this one) supersedes the queue.
                        s.delay.clear();
                        slot
                    }
                },
                other => other,
            },
        };
    }

    /// Lockstep: whether every up joint has answered (and every twin that is up).
    pub fn all_answered(&self) -> bool {
        self.joints.iter().all(|s| s.answered || s.presence != Presence::Up) && self.twins_answered()
    }

    /// Lockstep: the watchdog fired after `silent_ms` without every answer: each up joint that
    /// has not answered is declared down (one [`RunEvent::JointDown`] each).
    pub fn watchdog_lockstep(&mut self, silent_ms: f64) {
        for j in 0..self.joints.len() {
            if self.twin_needs_reading(j) && self.twin_presence(j) == Some(TwinPresence::Up) {
                // The twin did not answer: it is down; the active module goes on alone.
                self.twin_down(j, TakeoverCause::Silent, None);
                self.deterministic = false;
            }
            let s = &self.joints[j];
            if s.presence == Presence::Up && !s.answered && self.take_over(j, TakeoverCause::Silent, None) {
                // The twin answered this tick: its answer is the joint's.
                self.deterministic = false;
                continue;
            }
            let s = &mut self.joints[j];
            if s.presence == Presence::Up && !s.answered {
                s.presence = Presence::Down;
                self.slots[j] = Slot::Down;
                self.deterministic = false;
                self.emit(RunEvent::JointDown { joint: j, silent_ms });
            }
        }
    }

    /// What each joint contributes to the tick (the engine's input).
    pub fn slots(&self) -> &[Slot] {
        &self.slots
    }

    // ---- realtime ----

    /// Realtime: whether the plant waits for joint `j`'s answer to tick `k`: the joint is up, has
    /// not answered `k` yet, and answered `k - 1` (or has not answered anything yet). A joint
    /// that missed the previous tick is already in fallback: waiting for it would hold every
    /// other joint's tick for a peer that is most likely stalled, dead or restarting (its
    /// answer is still taken whenever it arrives). The watchdog declares it down later.
    pub fn realtime_awaits(&self, j: usize, k: u64) -> bool {
        let s = &self.joints[j];
        s.presence == Presence::Up && s.received_tick.is_none_or(|t| t < k && t + 1 >= k)
    }

    /// Realtime: whether no joint is awaited for tick `k` ([`Coordinator::realtime_awaits`]).
    pub fn realtime_all_received(&self, k: u64) -> bool {
        (0..self.joints.len()).all(|j| !self.realtime_awaits(j, k))
    }

    /// Realtime: an accepted command of joint `j` arrived at `now_ns`; the shims decide when
    /// it becomes available (`delay + jitter` after its arrival) or whether it is lost.
    pub fn offer_realtime(&mut self, j: usize, cmd: JointCommand, now_ns: u64) {
        self.active_answered(j, &cmd);
        let s = &mut self.joints[j];
        s.received_tick = Some(s.received_tick.map_or(cmd.tick, |t| t.max(cmd.tick)));
        let due_ns = match shims::transit(&self.faults, self.seed, j, FaultTarget::Active, cmd.tick) {
            Transit::Dropped => return,
            Transit::Delayed(d) => now_ns + (d * 1e9) as u64,
            Transit::Pass => now_ns,
        };
        s.delay.push(Delayed { due_tick: cmd.tick, due_ns, cmd });
    }

    /// Realtime: the newest command of joint `j` available at `now_ns` and newer than the last
    /// applied one, to be applied over tick `prev`; counts a deadline miss unless it answers
    /// `prev` itself. The shell validates it against its own tick and calls
    /// [`Coordinator::set_realtime_slot`].
    pub fn pick_realtime(&mut self, j: usize, prev: u64, now_ns: u64) -> Option<JointCommand> {
        // A hot standby's twin fills a tick its active module missed.
        self.release_twin_link(j, prev, now_ns);
        let twin = self.twin_answer_to(j, prev);
        let s = &mut self.joints[j];
        let last = s.last_applied_tick;
        let mut newest = s.delay.take_newest(|e| e.due_ns <= now_ns && last.is_none_or(|l| e.cmd.tick > l));
        let mut by_twin = false;
        if newest.is_none_or(|c| c.tick != prev)
            && let Some(t) = twin.filter(|t| last.is_none_or(|l| t.tick > l))
        {
            newest = Some(t);
            by_twin = true;
        }
        if let Some(cmd) = newest {
            s.last_applied_tick = Some(cmd.tick);
        }
        let missed = newest.is_none_or(|c| c.tick != prev);
        if missed {
            s.deadline_misses += 1;
        }
        let ledger = match self.disturbing {
            Some(i) => &mut self.windows[i],
            None => &mut self.baseline,
        };
        if j == 0 {
            ledger.ticks += 1;
        }
        if missed {
            ledger.misses[j] += 1;
        }
        self.covered_by_twin(j, by_twin);
        newest
    }

    /// Realtime: the realtime watchdog for an up joint `j` at `now_ns`: silent longer than
    /// `watchdog_ns` means down (a [`RunEvent::JointDown`]). Returns whether it fired.
    pub fn watchdog_realtime(&mut self, j: usize, now_ns: u64, watchdog_ns: u64) -> bool {
        let s = &mut self.joints[j];
        let silent = now_ns.saturating_sub(s.last_seen_ns);
        if s.presence != Presence::Up || silent <= watchdog_ns {
            return false;
        }
        self.deterministic = false;
        if self.take_over(j, TakeoverCause::Silent, None) {
            // The twin's commands serve the joint from here; it is heard of now.
            self.joints[j].last_seen_ns = now_ns;
            return false;
        }
        let s = &mut self.joints[j];
        s.presence = Presence::Down;
        self.emit(RunEvent::JointDown { joint: j, silent_ms: silent as f64 / 1e6 });
        true
    }

    /// Realtime: what joint `j` contributes to the tick being stepped.
    pub fn set_realtime_slot(&mut self, j: usize, slot: Slot) {
        self.slots[j] = slot;
    }
}

#[cfg(test)]
mod tests;
