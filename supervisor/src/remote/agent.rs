//! A joint agent whose plant is on another host: the loop of the local agent
//! (`joint_agent::agent::process`) with zenoh in place of shared memory. Started by the host
//! daemon as `mrm agent --spec FILE --zenoh-connect ENDPOINT`, its incarnation's key in
//! [`seal::KEY_ENV`](super::seal::KEY_ENV).
//!
//! It sends `COMMAND_READY`, then answers each measurement frame with a command frame, every
//! frame sealed under its incarnation's key ([`seal`](super::seal)). Down frames that are not
//! sealed under that key with a new sequence number, or are malformed, are refused and
//! counted (the first of each kind is logged, the counts at exit). A restore frame (before the
//! first measurement after a restart) resumes the controller warm; a shutdown control frame
//! for this joint or all, SIGINT or SIGTERM end it.
//! Waiting follows the run's strategy: `block` sleeps in the receive, `yield` and
//! `spin_then_block` poll first (for `spin_us`, or always).

use std::path::Path;
use std::process::ExitCode;
use std::time::Duration;

use joint_agent::agent::process::{Echo, Responder};
use joint_agent::agent::{AgentCore, AgentSpec};
use mrm_protocol::wait;
use mrm_protocol::wire::{self, FrameBuffer, MAX_FRAME, Wire};
use mrm_protocol::{COMMAND_READY, COMMAND_WARM_START, JointCommand, JointMeasurement, JointRestore, RunControl, clock, control};
use zenoh::Wait;

use super::seal::{Direction, Key, Opener, Refusal, Sealer};
use super::session::{self, Role, declare_error};
use super::{ModuleId, RemoteError, module_down_key, module_up_key};

/// How the remote agent reaches its gateway.
#[derive(Clone, Debug)]
pub struct RemoteLink<'a> {
    /// The supervisor's endpoint.
    pub connect: &'a str,
    /// What its session proves and trusts, as the daemon's.
    pub credentials: &'a session::Credentials,
    /// This incarnation's key.
    pub key: Key,
}

/// Down frames a remote agent refused, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RefusedFrames {
    /// Without a seal of the right length.
    pub unsealed: u64,
    /// With a seal that does not match (another key, or altered bytes).
    pub bad_seal: u64,
    /// A sequence number already seen.
    pub replayed: u64,
    /// Longer than any frame, or sealed but not a frame of this joint (unknown tag, wrong
    /// length, another joint's restore).
    pub malformed: u64,
}

impl RefusedFrames {
    /// All refusals.
    pub fn total(&self) -> u64 {
        self.unsealed + self.bad_seal + self.replayed + self.malformed
    }

    /// Counts a frame whose seal was refused.
    fn seal(&mut self, joint: usize, why: Refusal) {
        let (counter, what) = match why {
            Refusal::Unsealed => (&mut self.unsealed, "a frame without a seal"),
            Refusal::BadSeal => (&mut self.bad_seal, "a frame with a seal that does not match"),
            Refusal::Replayed => (&mut self.replayed, "a replayed frame"),
        };
        Self::bump(counter, joint, what);
    }

    /// Counts a frame that is not one of this joint's.
    fn malformed(&mut self, joint: usize) {
        Self::bump(&mut self.malformed, joint, "a malformed frame");
    }

    fn bump(counter: &mut u64, joint: usize, what: &str) {
        *counter += 1;
        if *counter == 1 {
            tracing::warn!(joint, "refused {what} on the down key (further ones are counted)");
        }
    }
}

impl std::fmt::Display for RefusedFrames {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "refused {} down frames (unsealed {}, bad seal {}, replayed {}, malformed {})",
            self.total(),
            self.unsealed,
            self.bad_seal,
            self.replayed,
            self.malformed
        )
    }
}

/// Runs the agent of `spec` over zenoh until shutdown; with `program` (an entry of the host's
/// allow list, checked by the daemon), relays to that program ([`super::bridge`]).
pub fn run(spec: &AgentSpec, link: &RemoteLink<'_>, bare: bool, program: Option<(&[String], &Path)>) -> Result<(), RemoteError> {
    let mut bridge = match program {
        Some((argv, dir)) => Some(super::bridge::ProgramBridge::start(spec, argv, dir)?),
        None => None,
    };
    let session = session::open(Role::Connect, link.connect, link.credentials, None)?;
    let j = spec.joint;
    let module = ModuleId { joint: j, slot: spec.module_slot };
    let down =
        session.declare_subscriber(module_down_key(&spec.run_id, module)).wait().map_err(declare_error("down subscriber"))?;
    let up = session
        .declare_publisher(module_up_key(&spec.run_id, module))
        .express(true)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(declare_error("up publisher"))?;
    let mut sealer = Sealer::new(&link.key, Direction::Up);
    let mut opener = Opener::new(&link.key, Direction::Down);
    let mut refused = RefusedFrames::default();
    let mut buffer: FrameBuffer = [0; MAX_FRAME];
    let mut send = |c: &JointCommand| {
        let frame = wire::encode(c, &mut buffer);
        let _ = up.put(frame).attachment(&sealer.seal(frame)[..]).wait();
    };
    let mut responder: Box<dyn Responder> =
        if bare { Box::new(Echo { joint: j as u32 }) } else { Box::new(AgentCore::new(spec)) };
    // The ready command is sent once (the plant takes a second one as a restart), so only
    // once the gateway's subscriber is known on this side: a first frame that overtakes the
    // routing of a new publisher can be lost.
    let deadline = std::time::Instant::now() + Duration::from_secs_f64(spec.startup_timeout_s);
    while !up.matching_status().wait().is_ok_and(|m| m.matching()) && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(1));
    }
    send(&JointCommand { tick: u64::MAX, joint: j as u32, flags: COMMAND_READY, ..Default::default() });
    tracing::info!(joint = j, endpoint = link.connect, "remote agent ready");
    let stamp = || if spec.timestamps { clock::monotonic_ns() } else { 0 };
    let spin = Duration::from_micros(spec.spin_us);
    let mut warm = false;
    // A hot standby joint's module waits for the plant's restore before its first step (as
    // the local agent does): a measurement that overtook it is not answered.
    let mut restored = !spec.await_restore;
    let outcome = loop {
        let Some(sample) = super::receive(&down, spec.wait, spin) else {
            if wait::termination_requested() {
                break Ok(());
            }
            if let Some(why) = bridge.as_mut().and_then(|b| b.exited()) {
                break Err(RemoteError::Module(format!("the module program exited ({why})")));
            }
            continue;
        };
        let receive_ns = stamp();
        let attachment = sample.attachment().map(|a| a.to_bytes());
        let payload = sample.payload();
        if payload.len() > MAX_FRAME {
            refused.malformed(j);
            continue;
        }
        let frame = payload.to_bytes();
        if let Err(why) = opener.open(&frame, attachment.as_deref()) {
            refused.seal(j, why);
            continue;
        }
        match wire::tag(&frame) {
            Some(JointRestore::TAG) => {
                match wire::decode::<JointRestore>(&frame).filter(|r| r.joint as usize == j) {
                    None => refused.malformed(j),
                    Some(r) => {
                        restored = true;
                        match &bridge {
                            // The program reports its own warm start in its commands.
                            Some(b) => b.restore(&r),
                            // Warm only if the controller took the checkpoint (a refused one, or
                            // one arriving after the first measurement, leaves it as it was).
                            None => warm |= responder.restore(&r),
                        }
                    }
                }
            }
            Some(JointMeasurement::TAG) => {
                let Some(m) = wire::decode::<JointMeasurement>(&frame) else {
                    refused.malformed(j);
                    continue;
                };
                if !restored {
                    continue;
                }
                let mut cmd = match bridge.as_mut() {
                    None => responder.respond(&m, receive_ns),
                    Some(b) => match b.respond(&m, Duration::from_millis(100)) {
                        Ok(mut c) => {
                            c.agent_receive_ns = receive_ns;
                            c
                        }
                        Err(super::bridge::NoCommand::Late) => continue,
                        Err(super::bridge::NoCommand::Exited(why)) => {
                            break Err(RemoteError::Module(format!("the module program exited ({why})")));
                        }
                    },
                };
                if warm {
                    cmd.flags |= COMMAND_WARM_START;
                }
                cmd.agent_send_ns = stamp();
                send(&cmd);
            }
            Some(RunControl::TAG) => match wire::decode::<RunControl>(&frame) {
                Some(c) if c.command == control::SHUTDOWN && (c.joint < 0 || c.joint as usize == j) => break Ok(()),
                Some(_) => {}
                None => refused.malformed(j),
            },
            _ => refused.malformed(j),
        }
    };
    // In the agent's log, which the daemon keeps (and reports the tail of when it exits).
    eprintln!("agent {j}: {refused}");
    outcome
}

/// Entry point of `mrm agent --zenoh-connect`: reads the spec and runs until shutdown
/// (`program`: the argv of the host's allow-list entry to relay to).
pub fn main_with_spec(spec_path: &Path, link: &RemoteLink<'_>, bare: bool, program: Option<&[String]>) -> ExitCode {
    wait::install_termination_handler();
    let spec: AgentSpec = match std::fs::read_to_string(spec_path)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: cannot read agent spec: {e}", spec_path.display());
            return ExitCode::from(2);
        }
    };
    let _span = tracing::info_span!("remote-agent", run = %spec.run_id, joint = spec.joint, name = %spec.name).entered();
    for r in mrm_protocol::rt::apply(&spec.rt, &spec.rt.agent_cpus) {
        eprintln!("warning: agent {}: real-time request refused: {r}", spec.joint);
    }
    let dir = spec_path.parent().unwrap_or(Path::new("."));
    match run(&spec, link, bare, program.map(|argv| (argv, dir))) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: agent {}: {e}", spec.joint);
            ExitCode::from(1)
        }
    }
}
