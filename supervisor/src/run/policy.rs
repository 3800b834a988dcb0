//! The supervisor's policy, pure: an event or an agent's exit in, an action out. The
//! distributed supervisor carries the actions out with signals and spawns; the in-process
//! runner with its controller cores. No clock: time comes in as seconds (wall time for the
//! distributed run, simulated time in process), and a respawn comes out with the time it is
//! due at, which the shell keeps.

pub use mrm_protocol::events::AgentSignal;
use mrm_protocol::events::RunEvent;
use mrm_protocol::faults::{FaultPlan, RestartBudget, RestartDecision, RestartPolicy};
use mrm_protocol::{ModuleSlot, RunMode};

/// What an event asks of an agent process.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SignalRequest {
    /// The agent.
    pub joint: usize,
    /// Its module slot (b: a hot standby's second process).
    pub slot: ModuleSlot,
    /// The signal.
    pub signal: AgentSignal,
    /// The fault that asks for it.
    pub fault: usize,
    /// Continue the process first (a stopped process is killed only once continued).
    pub continue_first: bool,
}

/// What to do after an agent's exit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ExitAction {
    /// Start it again at `at_s` (the policy's clock); `restart` counts the restarts of the run.
    Respawn {
        /// When, s (the exit's time in lockstep: the plant holds the joint down in simulated
        /// time; later by the backed-off delay in realtime).
        at_s: f64,
        /// The restart's number over the run (1 = first).
        restart: u32,
    },
    /// The joint has no restart policy (it is not a supervised joint): the run fails.
    FailUnsupervised,
    /// Its policy does not restart this exit: the run fails.
    FailPolicy(RestartPolicy),
    /// `max_restarts` within `window_s` already: the run fails.
    FailLimit {
        /// The policy's limit.
        max_restarts: u32,
        /// Its window, s.
        window_s: f64,
    },
}

/// The verdict on one agent exit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExitVerdict {
    /// The plant asked for this death (a planned kill).
    pub planned: bool,
    /// The plant must be told (an unplanned death: its joint goes down now).
    pub notify_plant: bool,
    /// What to do.
    pub action: ExitAction,
}

#[derive(Clone, Debug)]
struct AgentWatch {
    planned_kill: bool,
    stopped: bool,
    budget: Option<RestartBudget>,
}

/// See the module documentation.
#[derive(Clone, Debug)]
pub struct SupervisorPolicy {
    /// Slot a of joint j at `j`, slot b (hot standby) at `n + j`.
    agents: Vec<AgentWatch>,
    n: usize,
    /// Per joint: it has a hot standby (whose death the plant hears of, planned or not).
    standby: Vec<bool>,
    lockstep: bool,
}

impl SupervisorPolicy {
    /// The policy of `n` agents under `plan` in time domain `mode`; `standby[j]` gives joint
    /// j a second module slot, with a restart budget of its own (the joint's policy).
    pub fn new(plan: &FaultPlan, n: usize, mode: RunMode, standby: &[bool]) -> SupervisorPolicy {
        let watch = |j: usize| AgentWatch {
            planned_kill: false,
            stopped: false,
            budget: plan.restart.get(j).copied().map(RestartBudget::new),
        };
        let agents = (0..2 * n).map(|m| watch(m % n.max(1))).collect();
        let standby = (0..n).map(|j| standby.get(j).copied().unwrap_or(false)).collect();
        SupervisorPolicy { agents, n, standby, lockstep: mode == RunMode::Lockstep }
    }

    fn index(&self, joint: usize, slot: ModuleSlot) -> usize {
        joint + slot.index() * self.n
    }

    /// An event of the run: the signal it asks for, if any.
    pub fn on_event(&mut self, event: &RunEvent) -> Option<SignalRequest> {
        let RunEvent::RequestSignal { joint, signal, fault, slot } = *event else { return None };
        if joint >= self.n || (slot == ModuleSlot::B && !self.standby[joint]) {
            return None;
        }
        let m = self.index(joint, slot);
        let a = self.agents.get_mut(m)?;
        let continue_first = match signal {
            AgentSignal::Kill => {
                a.planned_kill = true;
                std::mem::take(&mut a.stopped)
            }
            AgentSignal::Stop => {
                a.stopped = true;
                false
            }
            AgentSignal::Continue => {
                a.stopped = false;
                false
            }
        };
        Some(SignalRequest { joint, slot, signal, fault, continue_first })
    }

    /// Agent `j` (its module slot a) exited at `now_s`, `abnormally` (a signal or a non-zero
    /// status).
    pub fn on_agent_exit(&mut self, j: usize, abnormal: bool, now_s: f64) -> ExitVerdict {
        self.on_module_exit(j, ModuleSlot::A, abnormal, now_s)
    }

    /// The process in `slot` of joint `j` exited at `now_s`, `abnormally`. A joint with a hot
    /// standby tells the plant of every death, planned or not: a realtime plant swaps the
    /// roles on it.
    pub fn on_module_exit(&mut self, j: usize, slot: ModuleSlot, abnormal: bool, now_s: f64) -> ExitVerdict {
        let lockstep = self.lockstep;
        let standby = self.standby[j];
        let m = self.index(j, slot);
        let a = &mut self.agents[m];
        let planned = std::mem::take(&mut a.planned_kill);
        a.stopped = false;
        let action = match a.budget.as_mut() {
            None => ExitAction::FailUnsupervised,
            Some(b) => match b.request(now_s, abnormal) {
                RestartDecision::PolicyForbids => ExitAction::FailPolicy(b.spec().policy),
                RestartDecision::LimitExceeded => {
                    ExitAction::FailLimit { max_restarts: b.spec().max_restarts, window_s: b.spec().window_s }
                }
                RestartDecision::Restart { delay_s, .. } => {
                    // Lockstep: the plant holds the joint down for the restart delay in
                    // simulated time, so the agent may come back at once.
                    let delay_s = if lockstep { 0.0 } else { delay_s };
                    ExitAction::Respawn { at_s: now_s + delay_s, restart: b.total() }
                }
            },
        };
        ExitVerdict { planned, notify_plant: !planned || standby, action }
    }

    /// Agents stopped by a stall now (they must be continued before they can terminate), as
    /// (joint, slot).
    pub fn stopped(&self) -> impl Iterator<Item = (usize, ModuleSlot)> + '_ {
        let n = self.n;
        self.agents
            .iter()
            .enumerate()
            .filter(|(_, a)| a.stopped)
            .map(move |(m, _)| if m < n { (m, ModuleSlot::A) } else { (m - n, ModuleSlot::B) })
    }

    /// Restarts of each joint's module processes over the run (both slots).
    pub fn restarts(&self) -> Vec<u32> {
        let total = |a: &AgentWatch| a.budget.as_ref().map_or(0, RestartBudget::total);
        (0..self.n).map(|j| total(&self.agents[j]) + total(&self.agents[self.n + j])).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrm_protocol::faults::RestartSpec;

    fn policy(p: RestartPolicy, mode: RunMode) -> SupervisorPolicy {
        let spec = RestartSpec { policy: p, max_restarts: 2, window_s: 10.0, delay_s: 0.5, backoff: 2.0 };
        SupervisorPolicy::new(&FaultPlan { faults: vec![], restart: vec![spec; 2] }, 2, mode, &[])
    }

    fn request(joint: usize, signal: AgentSignal) -> RunEvent {
        RunEvent::RequestSignal { joint, signal, fault: 3, slot: mrm_protocol::ModuleSlot::A }
    }

    #[test]
    fn stall_and_kill_events_become_signals_and_a_stopped_agent_is_continued_before_its_kill() {
        let mut p = policy(RestartPolicy::OnFailure, RunMode::Realtime);
        let stop = p.on_event(&request(1, AgentSignal::Stop)).unwrap();
        assert_eq!((stop.joint, stop.signal, stop.fault, stop.continue_first), (1, AgentSignal::Stop, 3, false));
        assert_eq!(p.stopped().collect::<Vec<_>>(), vec![(1, ModuleSlot::A)]);
        let kill = p.on_event(&request(1, AgentSignal::Kill)).unwrap();
        assert_eq!((kill.signal, kill.continue_first), (AgentSignal::Kill, true));
        assert_eq!(p.stopped().count(), 0);
        p.on_event(&request(0, AgentSignal::Stop));
        assert_eq!(p.on_event(&request(0, AgentSignal::Continue)).unwrap().signal, AgentSignal::Continue);
        assert_eq!(p.stopped().count(), 0);
        assert_eq!(p.on_event(&RunEvent::JointDown { joint: 0, silent_ms: 1.0 }), None, "not an action");
        assert_eq!(p.on_event(&request(7, AgentSignal::Kill)), None, "no such agent");
        assert_eq!(AgentSignal::Kill.number(), libc::SIGKILL);
    }

    #[test]
    fn a_planned_kill_is_expected_and_an_unplanned_death_is_reported_to_the_plant() {
        let mut p = policy(RestartPolicy::OnFailure, RunMode::Realtime);
        p.on_event(&request(0, AgentSignal::Kill));
        let planned = p.on_agent_exit(0, true, 1.0);
        assert!(planned.planned && !planned.notify_plant);
        assert_eq!(planned.action, ExitAction::Respawn { at_s: 1.5, restart: 1 });
        let unplanned = p.on_agent_exit(1, true, 1.0);
        assert!(!unplanned.planned && unplanned.notify_plant, "the kill flag belongs to one agent and one exit");
    }

    #[test]
    fn realtime_respawns_are_due_after_the_backed_off_delay_and_lockstep_ones_at_once() {
        let mut p = policy(RestartPolicy::Always, RunMode::Realtime);
        assert_eq!(p.on_agent_exit(0, false, 1.0).action, ExitAction::Respawn { at_s: 1.5, restart: 1 });
        assert_eq!(p.on_agent_exit(0, false, 2.0).action, ExitAction::Respawn { at_s: 3.0, restart: 2 });
        assert_eq!(p.on_agent_exit(0, false, 3.0).action, ExitAction::FailLimit { max_restarts: 2, window_s: 10.0 });
        assert_eq!(p.restarts(), vec![2, 0]);
        let mut l = policy(RestartPolicy::Always, RunMode::Lockstep);
        assert_eq!(l.on_agent_exit(1, true, 4.0).action, ExitAction::Respawn { at_s: 4.0, restart: 1 });
    }

    #[test]
    fn the_restart_policy_decides_by_the_way_the_agent_exited() {
        let mut never = policy(RestartPolicy::Never, RunMode::Lockstep);
        assert_eq!(never.on_agent_exit(0, true, 0.0).action, ExitAction::FailPolicy(RestartPolicy::Never));
        let mut on_failure = policy(RestartPolicy::OnFailure, RunMode::Lockstep);
        assert_eq!(on_failure.on_agent_exit(0, false, 0.0).action, ExitAction::FailPolicy(RestartPolicy::OnFailure));
        assert!(matches!(on_failure.on_agent_exit(0, true, 0.0).action, ExitAction::Respawn { .. }));
        let mut unsupervised = SupervisorPolicy::new(&FaultPlan::default(), 1, RunMode::Lockstep, &[]);
        assert_eq!(unsupervised.on_agent_exit(0, true, 0.0).action, ExitAction::FailUnsupervised);
    }

    #[test]
    fn a_standby_joint_signals_the_slot_the_plant_names_and_reports_every_death() {
        let spec = RestartSpec { policy: RestartPolicy::OnFailure, max_restarts: 2, window_s: 10.0, delay_s: 0.5, backoff: 2.0 };
        let mut p =
            SupervisorPolicy::new(&FaultPlan { faults: vec![], restart: vec![spec; 2] }, 2, RunMode::Realtime, &[false, true]);
        let kill_b = RunEvent::RequestSignal { joint: 1, signal: AgentSignal::Kill, fault: 0, slot: ModuleSlot::B };
        assert_eq!(p.on_event(&kill_b).map(|r| (r.joint, r.slot)), Some((1, ModuleSlot::B)));
        let planned = p.on_module_exit(1, ModuleSlot::B, true, 1.0);
        assert!(planned.planned && planned.notify_plant, "the plant of a standby joint hears of a planned death too");
        let other = p.on_module_exit(1, ModuleSlot::A, true, 1.0);
        assert!(!other.planned, "the kill was slot b's");
        let no_twin = RunEvent::RequestSignal { joint: 0, signal: AgentSignal::Kill, fault: 1, slot: ModuleSlot::B };
        assert_eq!(p.on_event(&no_twin), None, "joint 0 has no slot b");
        let plain = p.on_agent_exit(0, true, 2.0);
        assert!(!plain.planned && plain.notify_plant);
        assert_eq!(p.restarts(), vec![1, 2], "both slots' restarts count for the joint");
    }
}
