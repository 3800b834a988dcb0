//! The drop and delay shims: what the transport of a joint's commands does while a `drop` or
//! `delay` fault is active (docs/faults.md). Deterministic in (seed, fault, tick), so a
//! lockstep run with the same plan and seed drops and delays the same commands. A fault with
//! `target = "standby"` acts on the link of the joint's hot standby twin instead (its answers,
//! which the plant keeps and compares, reach it late or not at all).

use mrm_protocol::JointCommand;
use mrm_protocol::faults::{FaultKind, FaultSpec, FaultTarget, unit_random};

/// The most commands a joint's delay line holds (more are lost: at 1 kHz that is a delay of a
/// quarter second, far beyond any fallback hold).
pub const DELAY_LINE_CAPACITY: usize = 256;

/// A command held back by a delay fault.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Delayed {
    /// Lockstep: the tick from which it may be applied.
    pub due_tick: u64,
    /// Realtime: the instant from which it may be applied, ns.
    pub due_ns: u64,
    /// The command.
    pub cmd: JointCommand,
}

/// What the shims do with one command at tick `tick`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Transit {
    /// Passes untouched.
    Pass,
    /// Lost (a drop fault).
    Dropped,
    /// Held back this long, s (a delay fault: `delay + u jitter`, `u ~ U[-1, 1]` seeded).
    Delayed(f64),
}

/// Seed offset of the jitter draws, so that they are independent of the drop draws.
const JITTER_SEED: u64 = 0x5bd1_e995;

/// The delay of one command of a delay fault at `tick`, s (never negative).
pub fn delay_s(fault: &FaultSpec, seed: u64, tick: u64) -> f64 {
    let jitter = fault.jitter_s * (2.0 * unit_random(seed ^ JITTER_SEED, fault.id, tick) - 1.0);
    (fault.delay_s + jitter).max(0.0)
}

/// What the active drop and delay faults of `joint` on `target` among `faults` do to its
/// command of `tick` (`Active`: the commands the plant applies; `Standby`: the twin's answers).
/// A drop that fires wins over any delay; of several delays the last one listed applies.
pub fn transit(faults: &[FaultSpec], seed: u64, joint: usize, target: FaultTarget, tick: u64) -> Transit {
    let mut out = Transit::Pass;
    for f in faults.iter().filter(|f| f.joint == joint && f.target == target && f.active_at(tick)) {
        match f.kind {
            FaultKind::Drop if unit_random(seed, f.id, tick) < f.probability => return Transit::Dropped,
            FaultKind::Delay => out = Transit::Delayed(delay_s(f, seed, tick)),
            _ => {}
        }
    }
    out
}

/// A joint's queue of delayed commands (preallocated; pushing never allocates).
#[derive(Clone, Debug)]
pub struct DelayLine {
    queue: Vec<Delayed>,
}

impl Default for DelayLine {
    fn default() -> Self {
        DelayLine { queue: Vec::with_capacity(DELAY_LINE_CAPACITY) }
    }
}

impl DelayLine {
    /// Holds a command back; a full line loses it.
    pub fn push(&mut self, entry: Delayed) {
        if self.queue.len() < DELAY_LINE_CAPACITY {
            self.queue.push(entry);
        }
    }

    /// Whether nothing is held.
    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }

    /// Forgets everything held.
    pub fn clear(&mut self) {
        self.queue.clear();
    }

    /// Commands held.
    pub fn len(&self) -> usize {
        self.queue.len()
    }

    /// Removes every entry matching `ready` and returns the newest of them (by command tick);
    /// entries older than the chosen one are dropped too.
    pub fn take_newest(&mut self, ready: impl Fn(&Delayed) -> bool) -> Option<JointCommand> {
        let newest = self.queue.iter().filter(|e| ready(e)).map(|e| e.cmd).max_by_key(|c| c.tick)?;
        self.queue.retain(|e| e.cmd.tick > newest.tick);
        Some(newest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrm_protocol::faults::CorruptValue;

    fn fault(id: usize, kind: FaultKind, joint: usize, window: (u64, u64)) -> FaultSpec {
        FaultSpec {
            id,
            kind,
            joint,
            start_tick: window.0,
            end_tick: window.1,
            delay_s: 0.003,
            jitter_s: 0.001,
            probability: 0.5,
            value: CorruptValue::Nan,
            target: Default::default(),
        }
    }

    fn cmd(tick: u64) -> JointCommand {
        JointCommand { tick, ..Default::default() }
    }

    #[test]
    fn a_drop_fault_loses_the_seeded_share_of_commands_inside_its_window_only() {
        let plan = [fault(0, FaultKind::Drop, 1, (100, 10_100))];
        let dropped = (100..10_100).filter(|k| transit(&plan, 7, 1, FaultTarget::Active, *k) == Transit::Dropped).count();
        assert!((4_800..5_200).contains(&dropped), "{dropped} of 10000 at p = 0.5");
        assert!((0..100).chain(10_100..10_200).all(|k| transit(&plan, 7, 1, FaultTarget::Active, k) == Transit::Pass));
        assert!((100..10_100).all(|k| transit(&plan, 7, 0, FaultTarget::Active, k) == Transit::Pass), "other joints untouched");
        let again = (100..10_100).filter(|k| transit(&plan, 7, 1, FaultTarget::Active, *k) == Transit::Dropped).count();
        assert_eq!(dropped, again, "the same seed drops the same commands");
    }

    #[test]
    fn a_delay_fault_holds_each_command_for_its_delay_plus_bounded_seeded_jitter() {
        let plan = [fault(3, FaultKind::Delay, 0, (0, 1000))];
        let delays: Vec<f64> = (0..1000)
            .map(|k| match transit(&plan, 11, 0, FaultTarget::Active, k) {
                Transit::Delayed(d) => d,
                other => panic!("{other:?}"),
            })
            .collect();
        assert!(delays.iter().all(|d| (0.002..=0.004).contains(d)), "3 ms +- 1 ms");
        let mean = delays.iter().sum::<f64>() / 1000.0;
        assert!((mean - 0.003).abs() < 1e-4, "jitter centred: {mean}");
        assert!(delays.windows(2).any(|w| w[0] != w[1]), "jitter varies");
        let mut no_jitter = plan[0];
        no_jitter.jitter_s = 0.0;
        no_jitter.delay_s = -1.0;
        assert_eq!(delay_s(&no_jitter, 11, 5), 0.0, "never negative");
    }

    #[test]
    fn a_drop_that_fires_wins_over_a_delay() {
        let mut drop = fault(1, FaultKind::Drop, 0, (0, 100));
        drop.probability = 1.0;
        let plan = [fault(0, FaultKind::Delay, 0, (0, 100)), drop];
        assert!((0..100).all(|k| transit(&plan, 1, 0, FaultTarget::Active, k) == Transit::Dropped));
    }

    #[test]
    fn the_delay_line_gives_the_newest_due_command_and_forgets_older_ones() {
        let mut line = DelayLine::default();
        for (tick, due) in [(1, 5), (2, 4), (3, 9), (4, 6)] {
            line.push(Delayed { due_tick: due, due_ns: 0, cmd: cmd(tick) });
        }
        assert_eq!(line.take_newest(|e| e.due_tick <= 3), None);
        assert_eq!(line.take_newest(|e| e.due_tick <= 5).map(|c| c.tick), Some(2), "tick 2 is newer than tick 1");
        assert_eq!(line.len(), 2, "ticks 3 and 4 wait");
        assert_eq!(line.take_newest(|e| e.due_tick <= 6).map(|c| c.tick), Some(4));
        assert!(line.is_empty(), "tick 3 is older than the applied tick 4: gone");
        for k in 0..(DELAY_LINE_CAPACITY as u64 + 10) {
            line.push(Delayed { due_tick: 0, due_ns: 0, cmd: cmd(k) });
        }
        assert_eq!(line.len(), DELAY_LINE_CAPACITY, "a full line loses commands instead of growing");
    }
}
