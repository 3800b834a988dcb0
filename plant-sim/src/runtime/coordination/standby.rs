//! Hot standby in the coordination core: a joint with `standby = "hot"` has two module
//! processes, one per [`ModuleSlot`]. The plant applies the commands of the *active* slot;
//! the other slot's process, the *twin*, receives the same measurements, runs the same
//! controller and answers every tick, and its answers are kept, compared with the active
//! module's, and not applied.
//!
//! ```text
//!   twin Up ── active killed / stalled / died / silent ──▶ takeover: roles swap, the
//!      ▲                                                  old active's slot is the twin,
//!      │                                                  Down until its new process
//!      │  restore (warm, the active's checkpoint)         announces READY
//!      └──────────────────────────────────────── twin Down { resume_at }
//! ```
//!
//! - **Lockstep**: the plant waits for the twin's answer as for the active module's, so at a
//!   takeover the twin has already seen every measurement the active one saw: the command for
//!   the takeover tick comes from it, and no tick falls back. A planned kill or stall of the
//!   active module swaps at the fault's tick; the new twin is restored at the tick the
//!   joint's restart budget gives (the restart delay in simulated time), waiting for its
//!   process, so runs stay deterministic.
//! - **Realtime**: the takeover follows what is seen, never the fault plan: each tick the
//!   active module's command is applied if it answered the tick, else the twin's if it did
//!   (so a dead or silent active module costs no tick of fallback even before it is declared
//!   down); the roles swap when the supervisor reports the death or the watchdog fires.
//! - Every answer of either module to the same tick is compared (torque and checkpoint, bit
//!   for bit, through a 64-bit digest; not inside a corrupt fault's window on the joint, where
//!   a module rewrites its torque on purpose). In lockstep a difference is a
//!   [`RunEvent::StandbyDiverged`], once until the twin is replaced. In realtime, where a
//!   module that steps over a measurement its partner took parts from it, the twin is
//!   resynchronised instead: at the next tick it gets the active module's newest checkpoint
//!   ([`mrm_protocol::RESTORE_RESYNC`], a [`RunEvent::StandbyResynced`]), and its answers are
//!   compared again from that tick; after [`RESYNC_ATTEMPTS`] resyncs with no equal answer
//!   between them (a checkpoint that misses state) it is reported diverged and left so.
//!
//! A stalled module is not resynchronised in place (a module accepts a restore after its
//! first step only as a realtime resync, the answer to a skipped measurement): when the stall
//! of a module that lost its turn ends, the plant asks for it to be killed, and its restarted
//! process becomes the new twin.

use mrm_protocol::events::{AgentSignal, RunEvent, TakeoverCause};
use mrm_protocol::faults::{FaultSpec, FaultTarget, RestartBudget, RestartDecision};
use mrm_protocol::{COMMAND_READY, JointCommand, ModuleSlot, RunMode};

use super::shims::{self, DelayLine, Delayed, Transit};
use super::{Coordinator, Presence, RestoreDue, Slot};

/// Realtime: resyncs of a twin in a row, with no equal answer between them, before it is
/// reported diverged and no longer resynced (its module's checkpoint misses state).
pub const RESYNC_ATTEMPTS: u32 = 3;

/// Where a joint's twin stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TwinPresence {
    /// In step with the active module: answering every measurement.
    Up,
    /// Away (killed, stalled, died, silent, or replaced). `resume_at` (lockstep, planned): the
    /// tick at which its restarted process is restored; `None`: as soon as it is ready.
    Down {
        /// Lockstep: the tick of the planned restore.
        resume_at: Option<u64>,
    },
}

/// The hot standby of one joint.
#[derive(Clone, Debug)]
pub(super) struct Standby {
    active: ModuleSlot,
    twin: TwinPresence,
    /// A READY arrived from the twin's slot since its process went away.
    ready: bool,
    /// Lockstep: the twin's answer to the tick being assembled arrived (or none is awaited).
    answered: bool,
    /// The twin's newest answer.
    newest: Option<JointCommand>,
    /// (tick, digest) of the newest answer of each module, for the comparison.
    active_digest: Option<(u64, u64)>,
    twin_digest: Option<(u64, u64)>,
    /// A divergence was reported since the twin was last restored.
    diverged: bool,
    /// The slot whose process is stopped by a stall now.
    stalled: Option<ModuleSlot>,
    /// The tick from which the twin is up (its answers are due from there).
    up_since: u64,
    /// At a takeover: the new active module's newest answer, for the shell to use
    /// ([`Coordinator::take_handed_answer`]).
    handed: Option<JointCommand>,
    /// Per slot: deaths the plant already acted on (a planned kill it asked for, a restart
    /// seen through its READY) whose report from the supervisor is still to come.
    expected_deaths: [u32; 2],
    /// Per slot: its restart budget (the joint's policy, as the supervisor keeps one per slot).
    budgets: [Option<RestartBudget>; 2],
    /// Realtime: the previous tick was served by the twin's answer.
    covering: bool,
    /// Realtime: the twin's answers parted from the active module's; a resync is to be sent.
    resync_due: bool,
    /// Realtime: resyncs since the last equal answer of the two.
    resyncs_in_a_row: u32,
    /// The first tick whose twin answer is compared (the tick of its last restore or resync:
    /// older answers may predate it).
    compare_from: u64,
    /// The twin's link under a delay fault on the standby: its answers held back.
    link: DelayLine,
    /// The tick of the newest twin answer a drop or delay fault on the standby held back.
    swallowed: Option<u64>,
}

/// What a death the supervisor reports means for a joint with a hot standby.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum StandbyDeath {
    /// The joint has no standby: its own path applies.
    NoStandby,
    /// The twin took over, or the twin that was up is down: something unplanned.
    Handled,
    /// The process of a slot already known to be down (a planned kill): nothing new.
    Expected,
}

impl Standby {
    fn new(budget: Option<RestartBudget>) -> Standby {
        Standby {
            budgets: [budget.clone(), budget],
            covering: false,
            active: ModuleSlot::A,
            twin: TwinPresence::Down { resume_at: None },
            ready: false,
            answered: true,
            newest: None,
            active_digest: None,
            twin_digest: None,
            diverged: false,
            stalled: None,
            up_since: 0,
            handed: None,
            expected_deaths: [0; 2],
            resync_due: false,
            resyncs_in_a_row: 0,
            compare_from: 0,
            link: DelayLine::default(),
            swallowed: None,
        }
    }

    /// Forgets what the twin's link held (the twin is replaced, or the roles swapped).
    fn clear_link(&mut self) {
        self.link.clear();
        self.swallowed = None;
    }

    fn twin_slot(&self) -> ModuleSlot {
        self.active.other()
    }
}

/// The digest of a command's torque and checkpoint (the controller's state after the step),
/// bit for bit (FNV-1a over the bits).
fn digest(cmd: &JointCommand) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut mix = |v: u64| {
        for b in v.to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x100_0000_01b3);
        }
    };
    mix(cmd.torque_nm.to_bits());
    for v in cmd.checkpoint() {
        mix(v.to_bits());
    }
    h
}

impl Coordinator {
    /// Gives joint `j` a hot standby for each `standby[j]`: both slots must announce READY
    /// before the run starts, and both start cold, in step.
    pub fn with_standby(mut self, standby: &[bool]) -> Coordinator {
        for (j, s) in self.standby.iter_mut().enumerate() {
            let budget = self.joints[j].restarts.clone();
            *s = standby.get(j).copied().unwrap_or(false).then(|| Standby::new(budget));
        }
        self
    }

    /// The slot whose commands the plant applies for joint `j` (a, without a standby).
    pub fn active_slot(&self, j: usize) -> ModuleSlot {
        self.standby[j].as_ref().map_or(ModuleSlot::A, |s| s.active)
    }

    /// Joint `j`'s twin slot, if it has a standby.
    pub fn twin_slot(&self, j: usize) -> Option<ModuleSlot> {
        self.standby[j].as_ref().map(Standby::twin_slot)
    }

    /// Where joint `j`'s twin stands, if it has one.
    pub fn twin_presence(&self, j: usize) -> Option<TwinPresence> {
        self.standby[j].as_ref().map(|s| s.twin)
    }

    /// The module slot a fault acts on now.
    pub(super) fn fault_slot(&self, f: &FaultSpec) -> ModuleSlot {
        match f.target {
            FaultTarget::Active => self.active_slot(f.joint),
            FaultTarget::Standby => self.twin_slot(f.joint).unwrap_or(ModuleSlot::A),
        }
    }

    /// A READY from joint `j`'s twin slot during start-up.
    pub fn twin_ready_at_startup(&mut self, j: usize) {
        if let Some(s) = self.standby[j].as_mut() {
            s.ready = true;
        }
    }

    /// Whether every twin has announced READY (start-up).
    pub(super) fn twins_ready(&self) -> bool {
        self.standby.iter().flatten().all(|s| s.ready)
    }

    /// At the start: every twin is up, in step (both modules start cold).
    pub(super) fn start_twins(&mut self) {
        for s in self.standby.iter_mut().flatten() {
            s.twin = TwinPresence::Up;
            s.ready = false;
        }
    }

    /// Whether joint `j`'s twin slot must be read (an awaited answer, or a twin that is away
    /// and may announce READY).
    pub fn twin_needs_reading(&self, j: usize) -> bool {
        self.standby[j].as_ref().is_some_and(|s| !s.answered || s.twin != TwinPresence::Up)
    }

    /// Lockstep: every twin that is up has answered the tick being assembled.
    pub(super) fn twins_answered(&self) -> bool {
        self.standby.iter().flatten().all(|s| s.answered || s.twin != TwinPresence::Up)
    }

    /// Lockstep: a new tick is assembled; twins that are up are awaited.
    pub(super) fn begin_twin_tick(&mut self) {
        for s in self.standby.iter_mut().flatten() {
            s.answered = s.twin != TwinPresence::Up;
        }
    }

    /// Something arrived on joint `j`'s twin slot at `now_ns` while the plant assembles
    /// (lockstep) or collects (realtime) tick `tick`. A READY marks the slot's process ready
    /// (and, from a twin that was up, means it restarted behind the plant's back: it is down);
    /// an answer of a twin that is up passes the twin's link (drop and delay faults on the
    /// standby), then is kept and compared with the active module's.
    pub fn twin_arrival(&mut self, j: usize, cmd: &JointCommand, tick: u64, now_ns: u64) {
        let lockstep = self.mode == RunMode::Lockstep;
        let transit = shims::transit(&self.faults, self.seed, j, FaultTarget::Standby, cmd.tick);
        let period_s = self.period_s;
        let Some(s) = self.standby[j].as_mut() else { return };
        if cmd.flags & COMMAND_READY != 0 {
            s.ready = true;
            if s.twin == TwinPresence::Up {
                s.twin = TwinPresence::Down { resume_at: None };
                let slot = s.twin_slot();
                self.emit(RunEvent::StandbyDown { joint: j, slot, cause: TakeoverCause::Died });
            }
            return;
        }
        if s.twin != TwinPresence::Up {
            return;
        }
        if lockstep {
            if cmd.tick != tick || s.answered {
                return;
            }
            s.answered = true;
        }
        match transit {
            Transit::Pass => {
                // After a delay window the newest answer (this one) supersedes what was held.
                s.link.clear();
                self.twin_answer(j, cmd);
            }
            Transit::Dropped => s.swallowed = Some(cmd.tick),
            Transit::Delayed(d) => {
                let due_tick = cmd.tick + (d / period_s).round() as u64;
                s.link.push(Delayed { due_tick, due_ns: now_ns + (d * 1e9) as u64, cmd: *cmd });
                s.swallowed = Some(cmd.tick);
                self.release_twin_link(j, tick, now_ns);
            }
        }
    }

    /// Joint `j`'s twin's answers held back by a delay fault on the standby that are due at
    /// tick `tick` (lockstep) or `now_ns` (realtime): the newest of them reaches the plant.
    pub(super) fn release_twin_link(&mut self, j: usize, tick: u64, now_ns: u64) {
        let lockstep = self.mode == RunMode::Lockstep;
        let Some(s) = self.standby[j].as_mut().filter(|s| !s.link.is_empty()) else { return };
        let due = s.link.take_newest(|e| if lockstep { e.due_tick <= tick } else { e.due_ns <= now_ns });
        if let Some(cmd) = due {
            self.twin_answer(j, &cmd);
        }
    }

    /// An answer of joint `j`'s twin reached the plant: kept, and compared.
    fn twin_answer(&mut self, j: usize, cmd: &JointCommand) {
        let Some(s) = self.standby[j].as_mut() else { return };
        if s.newest.is_none_or(|n| cmd.tick >= n.tick) {
            s.newest = Some(*cmd);
        }
        if cmd.tick >= s.compare_from {
            s.twin_digest = Some((cmd.tick, digest(cmd)));
            self.compare(j);
        }
    }

    /// The active module of joint `j` answered: its digest, for the comparison.
    pub(super) fn active_answered(&mut self, j: usize, cmd: &JointCommand) {
        if let Some(s) = self.standby[j].as_mut() {
            s.active_digest = Some((cmd.tick, digest(cmd)));
            self.compare(j);
        }
    }

    fn compare(&mut self, j: usize) {
        let corrupting = |tick: u64| {
            self.faults.iter().any(|f| f.joint == j && f.kind == mrm_protocol::faults::FaultKind::Corrupt && f.active_at(tick))
        };
        let Some(s) = self.standby[j].as_ref() else { return };
        let (equal, differ) = match (s.active_digest, s.twin_digest) {
            (Some((ta, da)), Some((tt, dt))) if ta == tt && !corrupting(ta) => (da == dt, da != dt),
            _ => (false, false),
        };
        let realtime = self.mode == RunMode::Realtime;
        let Some(s) = self.standby[j].as_mut() else { return };
        if equal {
            s.resyncs_in_a_row = 0;
        }
        if !differ || s.diverged || s.twin != TwinPresence::Up {
            return;
        }
        if realtime && s.resyncs_in_a_row < RESYNC_ATTEMPTS {
            s.resync_due = true;
            return;
        }
        s.diverged = true;
        let slot = s.twin_slot();
        self.emit(RunEvent::StandbyDiverged { joint: j, slot });
    }

    /// Realtime: whether joint `j`'s twin is to be resynchronised with the active module's
    /// newest checkpoint now (its answers parted, and the active module served the last tick,
    /// so the newest valid command is the active module's).
    pub fn twin_resync_due(&self, j: usize) -> bool {
        self.standby[j].as_ref().is_some_and(|s| s.resync_due && s.twin == TwinPresence::Up && !s.covering)
            && self.joints[j].presence == Presence::Up
    }

    /// The shell sent joint `j`'s twin the active module's checkpoint at tick `k`: its answers
    /// are compared again from `k`.
    pub fn twin_resynced(&mut self, j: usize, k: u64) {
        let Some(s) = self.standby[j].as_mut() else { return };
        s.resync_due = false;
        s.resyncs_in_a_row += 1;
        s.compare_from = k;
        s.twin_digest = None;
        let slot = s.twin_slot();
        self.emit(RunEvent::StandbyResynced { joint: j, slot });
    }

    /// Joint `j`'s active module lost its turn (`cause`): if its twin is up, the roles swap
    /// (a [`RunEvent::StandbyTakeover`]) and the old active slot is the twin, down until its
    /// restarted process is restored at `resume_at` (or when ready). Returns whether the twin
    /// took over.
    pub(super) fn take_over(&mut self, j: usize, cause: TakeoverCause, resume_at: Option<u64>) -> bool {
        let Some(s) = self.standby[j].as_mut() else { return false };
        if s.twin != TwinPresence::Up {
            return false;
        }
        s.active = s.active.other();
        s.twin = TwinPresence::Down { resume_at };
        s.ready = false;
        s.handed = s.newest.take();
        s.active_digest = None;
        s.twin_digest = None;
        s.answered = true;
        // Lockstep: the twin's answer to this tick was lost on its link (a drop or delay fault
        // on the standby), so the joint has none for it: one tick of fallback.
        let lost = self.mode == RunMode::Lockstep && s.swallowed == Some(self.tick);
        s.clear_link();
        let slot = s.active;
        let js = &mut self.joints[j];
        js.presence = Presence::Up;
        if lost {
            js.answered = true;
            self.slots[j] = Slot::Missing;
        }
        self.emit(RunEvent::StandbyTakeover { joint: j, slot, cause });
        true
    }

    /// Joint `j`'s twin stopped (`cause`): down until its restarted process is restored at
    /// `resume_at` (or when ready).
    pub(super) fn twin_down(&mut self, j: usize, cause: TakeoverCause, resume_at: Option<u64>) {
        let Some(s) = self.standby[j].as_mut() else { return };
        let was_up = s.twin == TwinPresence::Up;
        s.twin = TwinPresence::Down { resume_at };
        s.ready = false;
        s.answered = true;
        s.newest = None;
        s.twin_digest = None;
        s.clear_link();
        if was_up {
            let slot = s.twin_slot();
            self.emit(RunEvent::StandbyDown { joint: j, slot, cause });
        }
    }

    /// The restart budget of joint `j`'s module in `slot`: the slot's own with a hot standby,
    /// else the joint's.
    pub(super) fn budget_mut(&mut self, j: usize, slot: ModuleSlot) -> Option<&mut RestartBudget> {
        match self.standby[j].as_mut() {
            Some(s) => s.budgets[slot.index()].as_mut(),
            None => self.joints[j].restarts.as_mut(),
        }
    }

    /// Lockstep, planned: the tick at which joint `j`'s module in `slot` killed at tick `k` is
    /// back, if its restart budget grants a restart (the restart delay in simulated time).
    pub(super) fn planned_resume(&mut self, j: usize, slot: ModuleSlot, k: u64) -> Option<u64> {
        if self.mode != RunMode::Lockstep {
            return None;
        }
        let period = self.period_s;
        self.budget_mut(j, slot).and_then(|b| match b.request(k as f64 * period, true) {
            RestartDecision::Restart { delay_s, .. } => Some(k + ((delay_s / period).round() as u64).max(1)),
            RestartDecision::PolicyForbids | RestartDecision::LimitExceeded => None,
        })
    }

    /// A planned kill of fault `f` at tick `k` on a joint with a standby. Returns whether the
    /// standby handled it (else the joint's own kill path applies).
    pub(super) fn standby_kill(&mut self, f: &FaultSpec, k: u64) -> bool {
        let j = f.joint;
        if self.standby[j].is_none() {
            return false;
        }
        let slot = self.fault_slot(f);
        let lockstep = self.mode == RunMode::Lockstep;
        let twin_up = self.twin_presence(j) == Some(TwinPresence::Up);
        if f.target == FaultTarget::Active && lockstep && !twin_up {
            // No twin to take over: the joint's own kill path (which asks for the signal).
            return false;
        }
        self.emit(RunEvent::RequestSignal { joint: j, signal: AgentSignal::Kill, fault: f.id, slot });
        if f.target == FaultTarget::Standby {
            let resume_at = self.planned_resume(j, slot, k);
            self.expect_death(j, slot);
            self.twin_down(j, TakeoverCause::Kill, resume_at);
            return true;
        }
        if lockstep {
            let resume_at = self.planned_resume(j, slot, k);
            self.expect_death(j, slot);
            self.take_over(j, TakeoverCause::Kill, resume_at);
        }
        // Realtime: what is seen decides (the death the supervisor reports).
        true
    }

    /// A planned stall of fault `f` starting at tick `k`. Returns whether the standby handled
    /// it.
    pub(super) fn standby_stall_start(&mut self, f: &FaultSpec) -> bool {
        let j = f.joint;
        let Some(s) = self.standby[j].as_ref() else { return false };
        let slot = self.fault_slot(f);
        let twin_up = s.twin == TwinPresence::Up;
        if f.target == FaultTarget::Active && !twin_up {
            return false;
        }
        self.emit(RunEvent::RequestSignal { joint: j, signal: AgentSignal::Stop, fault: f.id, slot });
        if let Some(s) = self.standby[j].as_mut() {
            s.stalled = Some(slot);
        }
        if f.target == FaultTarget::Standby {
            self.twin_down(j, TakeoverCause::Stall, None);
        } else if self.mode == RunMode::Lockstep {
            self.take_over(j, TakeoverCause::Stall, None);
        }
        true
    }

    /// A planned stall of fault `f` ends at tick `k`. Returns whether the standby handled it:
    /// the stopped process is continued, and if its slot is no longer the active one (it lost
    /// its turn, or it was the twin) it is killed so that a restarted process replaces it.
    pub(super) fn standby_stall_end(&mut self, f: &FaultSpec, k: u64) -> bool {
        let j = f.joint;
        let Some(stalled) = self.standby[j].as_mut().and_then(|s| s.stalled.take()) else { return false };
        self.emit(RunEvent::RequestSignal { joint: j, signal: AgentSignal::Continue, fault: f.id, slot: stalled });
        if stalled == self.active_slot(j) {
            // Realtime, and the twin did not take over (it was down): the joint's own path.
            let js = &mut self.joints[j];
            if js.presence == Presence::Stalled {
                js.presence = Presence::Up;
            }
            return true;
        }
        self.emit(RunEvent::RequestSignal { joint: j, signal: AgentSignal::Kill, fault: f.id, slot: stalled });
        let resume_at = self.planned_resume(j, stalled, k);
        self.expect_death(j, stalled);
        self.twin_down(j, TakeoverCause::Stall, resume_at);
        true
    }

    /// The supervisor's report of the death of joint `j`'s process in `slot` is due and
    /// already acted on.
    pub(super) fn expect_death(&mut self, j: usize, slot: ModuleSlot) {
        if let Some(s) = self.standby[j].as_mut() {
            s.expected_deaths[slot.index()] += 1;
        }
    }

    /// A READY on joint `j`'s active slot while it is up: its process restarted behind the
    /// plant's back (it died, and its restart announced itself before the supervisor's report
    /// came). With a twin up, the twin takes over and the new process is the twin, ready to
    /// be restored. Returns whether the standby handled it.
    pub(super) fn active_restarted(&mut self, j: usize) -> bool {
        let slot = self.active_slot(j);
        if !self.take_over(j, TakeoverCause::Died, None) {
            return false;
        }
        self.expect_death(j, slot);
        if let Some(s) = self.standby[j].as_mut() {
            s.ready = true;
        }
        true
    }

    /// The supervisor reports that the process in `slot` of joint `j` died.
    pub(super) fn standby_died(&mut self, j: usize, slot: ModuleSlot) -> StandbyDeath {
        let Some(s) = self.standby[j].as_mut() else { return StandbyDeath::NoStandby };
        if s.expected_deaths[slot.index()] > 0 {
            s.expected_deaths[slot.index()] -= 1;
            return StandbyDeath::Expected;
        }
        if slot != s.active {
            if s.twin != TwinPresence::Up {
                return StandbyDeath::Expected;
            }
            self.twin_down(j, TakeoverCause::Died, None);
            return StandbyDeath::Handled;
        }
        if self.take_over(j, TakeoverCause::Died, None) { StandbyDeath::Handled } else { StandbyDeath::NoStandby }
    }

    /// After a takeover: the new active module's newest answer (the shell classifies it and
    /// uses it for the tick it answers).
    pub fn take_handed_answer(&mut self, j: usize) -> Option<JointCommand> {
        self.standby[j].as_mut().and_then(|s| s.handed.take())
    }

    /// Whether joint `j`'s twin must be restored at tick `k`.
    pub fn twin_restore_due(&self, j: usize, k: u64) -> RestoreDue {
        // A twin is brought in step with an active module that is served: while the joint is
        // killed or stalled there is nothing to follow, and it waits.
        if self.joints[j].presence != Presence::Up {
            return RestoreDue::No;
        }
        match self.standby[j].as_ref() {
            Some(Standby { twin: TwinPresence::Down { resume_at: None }, ready: true, .. }) => RestoreDue::Now,
            Some(Standby { twin: TwinPresence::Down { resume_at: Some(at) }, ready, .. }) if *at <= k => {
                if *ready {
                    RestoreDue::Now
                } else {
                    RestoreDue::AwaitAgent
                }
            }
            _ => RestoreDue::No,
        }
    }

    /// Whether a READY arrived from joint `j`'s twin slot since its process went away.
    pub fn twin_is_ready(&self, j: usize) -> bool {
        self.standby[j].as_ref().is_some_and(|s| s.ready)
    }

    /// The shell sent joint `j`'s twin its restore at tick `k`: it is up, in step from the
    /// measurement of `k`.
    pub fn twin_restored(&mut self, j: usize, k: u64) {
        let Some(s) = self.standby[j].as_mut() else { return };
        s.twin = TwinPresence::Up;
        s.up_since = k;
        s.ready = false;
        s.diverged = false;
        s.resync_due = false;
        s.resyncs_in_a_row = 0;
        s.compare_from = k;
        s.newest = None;
        s.twin_digest = None;
        s.clear_link();
        let slot = s.twin_slot();
        self.emit(RunEvent::StandbyUp { joint: j, slot });
    }

    /// The shell waited for joint `j`'s restarted twin and it did not come: it stays down.
    pub fn twin_restart_missed(&mut self, j: usize) {
        if let Some(s) = self.standby[j].as_mut() {
            s.twin = TwinPresence::Down { resume_at: None };
        }
        self.deterministic = false;
    }

    /// Realtime: the twin's answer to `prev`, if it has one.
    pub(super) fn twin_answer_to(&self, j: usize, prev: u64) -> Option<JointCommand> {
        let s = self.standby[j].as_ref()?;
        (s.twin == TwinPresence::Up).then_some(s.newest).flatten().filter(|c| c.tick == prev)
    }

    /// Realtime: whether joint `j`'s tick was served by its twin's answer (a
    /// [`RunEvent::StandbyCovered`] at the first of a run of such ticks).
    pub(super) fn covered_by_twin(&mut self, j: usize, by_twin: bool) {
        let Some(s) = self.standby[j].as_mut() else { return };
        let start = by_twin && !s.covering;
        s.covering = by_twin;
        if start {
            let slot = s.twin_slot();
            self.emit(RunEvent::StandbyCovered { joint: j, slot });
        }
    }

    /// Realtime: the watchdog for joint `j`'s twin at `now_ns`: a twin whose newest answer is
    /// more than `watchdog_ticks` behind `tick` is down.
    pub fn twin_watchdog(&mut self, j: usize, tick: u64, watchdog_ticks: u64) {
        let Some(s) = self.standby[j].as_ref() else { return };
        if s.twin != TwinPresence::Up {
            return;
        }
        let behind = tick.saturating_sub(s.newest.map_or(s.up_since, |c| c.tick));
        if behind > watchdog_ticks {
            self.twin_down(j, TakeoverCause::Silent, None);
        }
    }
}
