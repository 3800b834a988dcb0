//! A joint agent whose plant is on another host: the loop of the local agent
//! (`joint_agent::agent::process`) with zenoh in place of shared memory. Started by the host
//! daemon as `mrm agent --spec FILE --zenoh-connect ENDPOINT --token T`.
//!
//! It sends `COMMAND_READY`, then answers each measurement frame with a command frame that
//! carries its token as the attachment. A restore frame (before the first measurement after a
//! restart) resumes the controller warm; a shutdown control frame, SIGINT or SIGTERM end it.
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

use super::session::{self, Role, declare_error};
use super::{RemoteError, down_key, up_key};

/// The environment variable that carries the incarnation's token to a remote agent (set by the
/// daemon; the argv is readable by every user of the machine).
pub const TOKEN_ENV: &str = "MRM_AGENT_TOKEN";

/// How the remote agent reaches its gateway.
#[derive(Clone, Debug)]
pub struct RemoteLink<'a> {
    /// The supervisor's endpoint.
    pub connect: &'a str,
    /// What its session proves and trusts, as the daemon's.
    pub credentials: &'a session::Credentials,
    /// This incarnation's token.
    pub token: u64,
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
    let down = session.declare_subscriber(down_key(&spec.run_id, j)).wait().map_err(declare_error("down subscriber"))?;
    let up = session
        .declare_publisher(up_key(&spec.run_id, j))
        .express(true)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(declare_error("up publisher"))?;
    let token = link.token.to_le_bytes();
    let mut buffer: FrameBuffer = [0; MAX_FRAME];
    let mut send = |c: &JointCommand| {
        let _ = up.put(wire::encode(c, &mut buffer)).attachment(&token[..]).wait();
    };
    let mut responder: Box<dyn Responder> =
        if bare { Box::new(Echo { joint: j as u32 }) } else { Box::new(AgentCore::new(spec)) };
    send(&JointCommand { tick: u64::MAX, joint: j as u32, flags: COMMAND_READY, ..Default::default() });
    tracing::info!(joint = j, endpoint = link.connect, "remote agent ready");
    let stamp = || if spec.timestamps { clock::monotonic_ns() } else { 0 };
    let spin = Duration::from_micros(spec.spin_us);
    let mut warm = false;
    loop {
        let Some(sample) = super::receive(&down, spec.wait, spin) else {
            if wait::termination_requested() {
                return Ok(());
            }
            if let Some(why) = bridge.as_mut().and_then(|b| b.exited()) {
                return Err(RemoteError::Module(format!("the module program exited ({why})")));
            }
            continue;
        };
        let receive_ns = stamp();
        let frame = sample.payload().to_bytes();
        match wire::tag(&frame) {
            Some(JointRestore::TAG) => {
                if let Some(r) = wire::decode::<JointRestore>(&frame) {
                    match &bridge {
                        // The program reports its own warm start in its commands.
                        Some(b) => b.restore(&r),
                        // Warm only if the controller took the checkpoint (a refused one, or one
                        // arriving after the first measurement, leaves it as it was).
                        None => warm |= responder.restore(&r),
                    }
                }
            }
            Some(JointMeasurement::TAG) => {
                let Some(m) = wire::decode::<JointMeasurement>(&frame) else { continue };
                let mut cmd = match bridge.as_mut() {
                    None => responder.respond(&m, receive_ns),
                    Some(b) => match b.respond(&m, Duration::from_millis(100)) {
                        Ok(mut c) => {
                            c.agent_receive_ns = receive_ns;
                            c
                        }
                        Err(super::bridge::NoCommand::Late) => continue,
                        Err(super::bridge::NoCommand::Exited(why)) => {
                            return Err(RemoteError::Module(format!("the module program exited ({why})")));
                        }
                    },
                };
                if warm {
                    cmd.flags |= COMMAND_WARM_START;
                }
                cmd.agent_send_ns = stamp();
                send(&cmd);
            }
            Some(RunControl::TAG)
                if wire::decode::<RunControl>(&frame)
                    .is_some_and(|c| c.command == control::SHUTDOWN && (c.joint < 0 || c.joint as usize == j)) =>
            {
                return Ok(());
            }
            _ => {}
        }
    }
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
