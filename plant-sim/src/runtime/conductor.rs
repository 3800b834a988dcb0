//! The one lockstep driver: the order of calls on the [coordination core](super::coordination)
//! and the [tick core](super::tick_core), written once for every runner.
//!
//! A runner says how it reaches its joints' agents by implementing [`Peers`]: the plant process
//! over iceoryx2 (`runtime::process`), the supervisor's in-process runner with controller cores
//! in its own memory. [`Hub`] holds what both share (the coordinator, the tick core, the
//! restores, the command intake) and [`run_lockstep`] drives them tick by tick:
//!
//! ```text
//! every POLL_EVERY_TICKS ticks: peers.poll        (control, status, progress, termination)
//! begin_tick(k)    faults of tick k -> events; restores due (waiting for a planned restart)
//! publish          each joint that receives measurements gets its own
//! collect          commands -> coordinator (arrival, shims) until every up joint answered,
//!                  or the watchdog declares the silent ones down
//! step             the tick core consumes the slots; its events follow
//! ```
//!
//! The realtime loop of the plant process uses the same [`Hub`] for everything but the
//! collection, which follows the wall clock there, and polls every tick. Events go to [`Peers::event`] in the order
//! they happen, each with the tick it belongs to.

use std::time::{Duration, Instant};

use mrm_protocol::events::RunEvent;
use mrm_protocol::wait::WaitOutcome;
use mrm_protocol::{JointCommand, JointRestore, ModuleSlot, RESTORE_RESYNC, RESTORE_WARM};

use super::coordination::{Arrival, Coordinator, RestoreDue};
use super::tick_core::TickCore;

/// Lockstep: how often the driver lets the runner look at the world, in ticks.
pub const POLL_EVERY_TICKS: u64 = 64;

/// How a runner reaches its joints' agents. See the module documentation.
pub trait Peers {
    /// Why a run stops before its last tick.
    type Stop;

    /// Something happened at `tick`: log it, send it, carry out what it asks (the in-process
    /// runner ends a killed joint's controller core here and may start a new one, which
    /// announces itself to `coord`).
    fn event(&mut self, tick: u64, event: &RunEvent, coord: &mut Coordinator) -> Result<(), Self::Stop>;

    /// Every [`POLL_EVERY_TICKS`] ticks in lockstep, every tick in realtime, and while
    /// waiting: control messages, status, progress, termination. May report deaths to `coord`.
    fn poll(&mut self, progress: Progress, coord: &mut Coordinator) -> Result<(), Self::Stop>;

    /// Hands the agent in `slot` of joint `restore.joint` its restore (warm or cold) before
    /// its next measurement.
    fn restore(&mut self, slot: ModuleSlot, restore: &JointRestore);

    /// Joint `j`'s measurement of the current tick, stamped `publish_ns` (0 without stamps).
    fn publish(&mut self, j: usize, measurement: &mrm_protocol::JointMeasurement);

    /// The next command that arrived from the module in `slot` of joint `j`, if any (slot b
    /// exists only for a joint with a hot standby).
    fn receive(&mut self, j: usize, slot: ModuleSlot) -> Option<JointCommand>;

    /// CLOCK_MONOTONIC now, ns (0 for a runner without a clock).
    fn now_ns(&self) -> u64;

    /// A command of joint `j` the coordinator accepted, seen at `seen_ns` (latency stamps).
    fn accepted(&mut self, j: usize, cmd: &JointCommand, seen_ns: u64) {
        let _ = (j, cmd, seen_ns);
    }

    /// Waits until `ready(self)` is true (it drains what arrived), at most `timeout`.
    fn wait(&mut self, timeout: Duration, ready: &mut dyn FnMut(&mut Self) -> bool) -> WaitOutcome;

    /// Waits a little for an agent that is starting; false once `deadline` has passed (a
    /// runner whose agents never start late answers false at once).
    fn nap(&mut self, deadline: Instant) -> bool;
}

/// Where a run stands, for [`Peers::poll`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Progress {
    /// The tick about to run (ticks completed).
    pub tick: u64,
    /// Ticks in fallback so far, all joints.
    pub fallback_ticks: u64,
}

/// What a lockstep run asks of the driver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LockstepParams {
    /// Ticks to run.
    pub ticks: u64,
    /// A joint silent this long at a tick is declared down.
    pub watchdog: Duration,
    /// How long to wait for the restarted agent of a planned kill.
    pub restart_wait: Duration,
    /// Timestamp measurements and arrivals.
    pub timestamps: bool,
}

/// What every runner shares: see the module documentation.
pub struct Hub<C: TickCore> {
    /// The coordination core.
    pub coord: Coordinator,
    /// The tick core (physics and log, or the bare transport).
    pub core: C,
    /// Restarted agents resume from their joint's last checkpoint.
    pub warm_restart: bool,
    /// Events waiting for [`Peers::event`] (reused: no allocation per tick).
    pending: Vec<(u64, RunEvent)>,
}

impl<C: TickCore> Hub<C> {
    /// The hub of `coord` and `core`.
    pub fn new(coord: Coordinator, core: C, warm_restart: bool) -> Hub<C> {
        let capacity = 16 * coord.joints() + 64;
        Hub { coord, core, warm_restart, pending: Vec::with_capacity(capacity) }
    }

    /// Hands the coordinator's events (at the current tick) and the queued ones to `peers`.
    pub fn flush<P: Peers>(&mut self, peers: &mut P) -> Result<(), P::Stop> {
        let tick = self.core.tick();
        self.pending.extend(self.coord.drain_events().map(|e| (tick, e)));
        // Index loop: an event's handler may make the coordinator emit more (a respawned
        // agent's announcement), which the next flush hands on.
        for i in 0..self.pending.len() {
            let (tick, ref e) = self.pending[i];
            if let Err(stop) = peers.event(tick, e, &mut self.coord) {
                self.pending.clear();
                return Err(stop);
            }
        }
        self.pending.clear();
        Ok(())
    }

    /// Where the run stands.
    pub fn progress(&self) -> Progress {
        Progress { tick: self.core.tick(), fallback_ticks: self.core.fallback_ticks() }
    }

    /// Lets the runner look at the world ([`Peers::poll`]), then hands on what it reported.
    pub fn poll<P: Peers>(&mut self, peers: &mut P) -> Result<(), P::Stop> {
        peers.poll(self.progress(), &mut self.coord)?;
        // A death reported there may have handed a joint to its twin.
        let k = self.core.tick();
        let lockstep = self.coord.mode() == mrm_protocol::RunMode::Lockstep;
        self.hand_over(peers, k, lockstep);
        self.flush(peers)
    }

    /// An event of the driver's own at the current tick.
    pub fn emit<P: Peers>(&mut self, peers: &mut P, event: RunEvent) -> Result<(), P::Stop> {
        peers.event(self.core.tick(), &event, &mut self.coord)
    }

    /// The planned faults of tick `k`, then the restores due.
    pub fn begin_tick<P: Peers>(&mut self, peers: &mut P, k: u64, restart_wait: Duration) -> Result<(), P::Stop> {
        self.coord.begin_tick(k, peers.now_ns());
        self.flush(peers)?;
        self.serve_restores(peers, k, restart_wait)
    }

    /// Restarted agents: unplanned ones as soon as they report ready; planned kills (lockstep)
    /// exactly at their resume tick, waiting for the agent if it is not up yet.
    fn serve_restores<P: Peers>(&mut self, peers: &mut P, k: u64, restart_wait: Duration) -> Result<(), P::Stop> {
        for j in 0..self.coord.joints() {
            if self.coord.twin_resync_due(j) {
                self.send_twin_resync(peers, j, k)?;
            }
            match self.coord.twin_restore_due(j, k) {
                RestoreDue::No => {}
                RestoreDue::Now => self.send_twin_restore(peers, j, k)?,
                RestoreDue::AwaitAgent => {
                    if self.await_restarted_twin(peers, j, k, restart_wait)? {
                        self.send_twin_restore(peers, j, k)?;
                    } else {
                        self.coord.twin_restart_missed(j);
                    }
                }
            }
            match self.coord.restore_due(j, k) {
                RestoreDue::No => {}
                RestoreDue::Now => self.send_restore(peers, j)?,
                RestoreDue::AwaitAgent => {
                    if self.await_restarted_agent(peers, j, k, restart_wait)? {
                        self.send_restore(peers, j)?;
                    } else {
                        // The supervisor did not restart it (policy or failure): stay down.
                        self.coord.restart_missed(j);
                    }
                }
            }
        }
        Ok(())
    }

    /// A restore of joint `j` for the current tick: warm from its newest checkpoint (the last
    /// valid command, flagged `RESTORE_WARM | extra_flags`) when `warm` and there is one, else
    /// cold.
    fn restore_of(&self, j: usize, warm: bool, extra_flags: u32) -> JointRestore {
        let mut r = JointRestore { tick: self.core.tick(), joint: j as u32, ..Default::default() };
        if warm && let Some(c) = self.core.last_good(j) {
            r.flags = RESTORE_WARM | extra_flags;
            r.checkpoint = c.checkpoint;
            r.checkpoint_len = c.checkpoint_len;
            r.checkpoint_tick = c.tick;
        }
        r
    }

    fn send_restore<P: Peers>(&mut self, peers: &mut P, j: usize) -> Result<(), P::Stop> {
        let r = self.restore_of(j, self.warm_restart, 0);
        peers.restore(self.coord.active_slot(j), &r);
        self.coord.restored(j, r.flags & RESTORE_WARM != 0, peers.now_ns());
        self.flush(peers)
    }

    /// Joint `j`'s restarted twin resumes from the active module's newest checkpoint (the
    /// last valid command), always warm: it is in step from the measurement of tick `k`.
    fn send_twin_restore<P: Peers>(&mut self, peers: &mut P, j: usize, k: u64) -> Result<(), P::Stop> {
        let Some(slot) = self.coord.twin_slot(j) else { return Ok(()) };
        peers.restore(slot, &self.restore_of(j, true, 0));
        self.coord.twin_restored(j, k);
        self.flush(peers)
    }

    /// Realtime: joint `j`'s twin, whose answers parted from the active module's, continues
    /// from the active module's newest checkpoint (the last valid command), from tick `k`.
    fn send_twin_resync<P: Peers>(&mut self, peers: &mut P, j: usize, k: u64) -> Result<(), P::Stop> {
        let r = self.restore_of(j, true, RESTORE_RESYNC);
        let Some(slot) = self.coord.twin_slot(j).filter(|_| r.flags & RESTORE_WARM != 0) else { return Ok(()) };
        peers.restore(slot, &r);
        self.coord.twin_resynced(j, k);
        self.flush(peers)
    }

    /// Waits (bounded) for the READY of joint `j`'s restarted twin. Returns whether it came.
    fn await_restarted_twin<P: Peers>(&mut self, peers: &mut P, j: usize, k: u64, wait: Duration) -> Result<bool, P::Stop> {
        self.await_ready(peers, j, k, wait, Coordinator::twin_is_ready)
    }

    /// Drains and polls until `ready(coord, j)` or `wait` has passed. Returns whether it was.
    fn await_ready<P: Peers>(
        &mut self,
        peers: &mut P,
        j: usize,
        k: u64,
        wait: Duration,
        ready: fn(&Coordinator, usize) -> bool,
    ) -> Result<bool, P::Stop> {
        let deadline = Instant::now() + wait;
        loop {
            self.drain(peers, j, k, true)?;
            if ready(&self.coord, j) {
                return Ok(true);
            }
            self.poll(peers)?;
            if !peers.nap(deadline) {
                return Ok(ready(&self.coord, j));
            }
        }
    }

    /// After a takeover, the new active module's newest answer serves the tick it answers:
    /// in lockstep the tick being assembled (if the joint's answer is still awaited), in
    /// realtime through the delay line.
    pub fn hand_over<P: Peers>(&mut self, peers: &mut P, k: u64, lockstep: bool) {
        for j in 0..self.coord.joints() {
            let Some(cmd) = self.coord.take_handed_answer(j) else { continue };
            if !lockstep {
                self.coord.offer_realtime(j, cmd, peers.now_ns());
            } else if cmd.tick == k && self.coord.awaits_answer(j) {
                let slot = self.core.classify(j, &cmd);
                self.coord.answer_lockstep(j, k, slot);
            }
        }
    }

    /// Waits (bounded) for the READY of joint `j`'s restarted agent. Returns whether it came.
    fn await_restarted_agent<P: Peers>(&mut self, peers: &mut P, j: usize, k: u64, wait: Duration) -> Result<bool, P::Stop> {
        self.emit(peers, RunEvent::AwaitingRestart { joint: j })?;
        self.await_ready(peers, j, k, wait, Coordinator::is_ready)
    }

    /// Each joint that receives measurements gets its own, stamped now (when `stamp`) and
    /// `scheduled_ns`.
    pub fn publish_measurements<P: Peers>(&mut self, peers: &mut P, scheduled_ns: u64, stamp: bool) {
        for j in 0..self.coord.joints() {
            if !self.coord.receives_measurements(j) {
                continue;
            }
            let publish_ns = if stamp { peers.now_ns() } else { 0 };
            let m = self.core.measurement(j, publish_ns, scheduled_ns);
            peers.publish(j, &m);
        }
    }

    /// Drains joint `j`'s commands. Lockstep: the first accepted answer is the answer for
    /// tick `tick`. Realtime: every accepted command goes through the drop/delay shims into
    /// the delay line, from which [`Coordinator::pick_realtime`] chooses.
    pub fn drain<P: Peers>(&mut self, peers: &mut P, j: usize, tick: u64, lockstep: bool) -> Result<(), P::Stop> {
        if let Some(twin) = self.coord.twin_slot(j) {
            while let Some(cmd) = peers.receive(j, twin) {
                self.coord.twin_arrival(j, &cmd, tick, peers.now_ns());
            }
        }
        let active = self.coord.active_slot(j);
        while let Some(cmd) = peers.receive(j, active) {
            let seen_ns = peers.now_ns();
            if self.coord.arrival(j, &cmd, tick, seen_ns) != Arrival::Accepted {
                continue;
            }
            peers.accepted(j, &cmd, seen_ns);
            if !lockstep {
                self.coord.offer_realtime(j, cmd, seen_ns);
            } else if self.coord.awaits_answer(j) {
                let slot = self.core.classify(j, &cmd);
                self.coord.answer_lockstep(j, tick, slot);
            }
        }
        self.flush(peers)
    }

    /// Steps the tick core with the coordinator's slots; its events follow.
    pub fn step<P: Peers>(&mut self, peers: &mut P) -> Result<(), P::Stop> {
        let pending = &mut self.pending;
        self.core.step(self.coord.slots(), |tick, e| pending.push((tick, e.clone())));
        self.flush(peers)
    }

    /// Lockstep: waits until every up joint has answered tick `k`, or the watchdog declares
    /// the silent ones down.
    fn await_answers<P: Peers>(&mut self, peers: &mut P, k: u64, watchdog: Duration) -> Result<(), P::Stop> {
        let started = Instant::now();
        loop {
            let mut failed = None;
            let outcome = peers.wait(STATUS_SLICE, &mut |peers| {
                for j in 0..self.coord.joints() {
                    if (self.coord.needs_reading(j) || self.coord.twin_needs_reading(j))
                        && let Err(stop) = self.drain(peers, j, k, true)
                    {
                        failed = Some(stop);
                        return true;
                    }
                }
                self.coord.all_answered()
            });
            if let Some(stop) = failed {
                return Err(stop);
            }
            match outcome {
                WaitOutcome::Ready => return Ok(()),
                WaitOutcome::Terminated | WaitOutcome::Timeout => {
                    // The runner's poll sees a termination and stops the run.
                    self.poll(peers)?;
                    if started.elapsed() >= watchdog {
                        self.coord.watchdog_lockstep(started.elapsed().as_secs_f64() * 1e3);
                        self.hand_over(peers, k, true);
                        return self.flush(peers);
                    }
                }
            }
        }
    }
}

impl<C: TickCore> Hub<C> {
    /// What the run did, into `summary` (ticks, counters, physics, deadline misses, realtime
    /// collateral, determinism), then the run log closed: the same for every runner. A log
    /// that could not be completed marks the summary failed and comes back as the error.
    pub fn finish(
        self,
        mut summary: super::PlantSummary,
        mode: mrm_protocol::RunMode,
    ) -> (super::PlantSummary, std::io::Result<()>) {
        summary.ticks = self.core.tick();
        summary.joints = self.core.counters();
        summary.physics = self.core.physics_cost();
        summary.deadline_misses = self.coord.deadline_misses().collect();
        if mode == mrm_protocol::RunMode::Realtime && !self.coord.miss_ledgers().0.is_empty() {
            let (windows, outside) = self.coord.miss_ledgers();
            summary.collateral =
                Some(super::PlantCollateral { outside_faults: outside.clone(), fault_windows: windows.to_vec() });
        }
        summary.deterministic = self.coord.deterministic();
        match self.core.finish() {
            Ok(records) => {
                summary.records = records;
                (summary, Ok(()))
            }
            Err(e) => {
                summary.state = super::PlantState::Failed;
                summary.log_storage_full = e.kind() == std::io::ErrorKind::StorageFull;
                summary.error = Some(format!("run log: {e}"));
                (summary, Err(e))
            }
        }
    }
}

/// How long one wait for answers lasts before the runner polls (status, control).
const STATUS_SLICE: Duration = Duration::from_millis(50);

/// Runs ticks `hub.core.tick()..params.ticks` in lockstep. Returns early with the runner's
/// reason to stop.
pub fn run_lockstep<C: TickCore, P: Peers>(hub: &mut Hub<C>, peers: &mut P, params: &LockstepParams) -> Result<(), P::Stop> {
    while hub.core.tick() < params.ticks {
        let k = hub.core.tick();
        if k.is_multiple_of(POLL_EVERY_TICKS) {
            hub.poll(peers)?;
        }
        hub.begin_tick(peers, k, params.restart_wait)?;
        hub.coord.begin_lockstep_tick();
        let tick_start = if params.timestamps { peers.now_ns() } else { 0 };
        hub.publish_measurements(peers, tick_start, params.timestamps);
        hub.await_answers(peers, k, params.watchdog)?;
        hub.step(peers)?;
    }
    Ok(())
}
