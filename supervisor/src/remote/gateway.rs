//! The supervisor's side of a remote joint: the plant's iceoryx2 services on one side, zenoh on
//! the other, two threads per joint.
//!
//! - **down**: waits on the joint's wake event with the run's wait strategy (as a local agent
//!   does) and forwards each restore, measurement and control message for this joint as a
//!   [`wire`] frame on `mrm/run/<id>/joint/<i>/down`, in the order the plant sent them. A
//!   joint's hot standby twin on another host has a gateway of its own: its slot's restores
//!   and command service, on `mrm/run/<id>/joint/<i>b/...`.
//!   Each frame is sealed under the key of the joint's current incarnation ([`seal`]); while
//!   no incarnation is current (the agent exited, its host is lost) nothing is sent.
//! - **up**: receives command frames on `.../up` (waiting with the run's strategy too), accepts
//!   those sealed under the current incarnation's key with a new sequence number (anything
//!   else, from a stale incarnation, a second publisher or a replay, is refused and counted),
//!   publishes them on the joint's command service and notifies the plant, exactly as the
//!   local agent would.
//!
//! Timestamps: when the host shares this machine's CLOCK_MONOTONIC (same boot id) the
//! agent's receive and send stamps are kept as they are. Otherwise they are mapped onto the
//! plant's clock assuming a symmetric path: the agent received the measurement half the
//! network time (round trip minus compute) after it was published. Round trip and compute
//! time are exact either way.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use mrm_protocol::ipc as mipc;
use mrm_protocol::names::RunIdentity;
use mrm_protocol::ports::{JointInbox, JointOutbox};
use mrm_protocol::wait::{self, WaitStrategy};
use mrm_protocol::wire::{self, FrameBuffer, MAX_FRAME};
use mrm_protocol::{JointCommand, clock};
use zenoh::Session;
use zenoh::Wait;

use super::seal::{self, Direction, Key, Opener, Sealer};
use super::session::declare_error;
use super::{ModuleId, RemoteError, module_down_key, module_up_key};

/// What the supervisor shares with the gateway of one joint.
#[derive(Clone, Debug)]
pub struct JointGate {
    /// The joint module (a joint's, or its twin's).
    pub module: ModuleId,
    /// The current incarnation's token (0: accept nobody).
    pub token: Arc<AtomicU64>,
    /// The joint's secret for this run: each incarnation's key is derived from it and its
    /// token ([`seal::incarnation_key`]). Never sent, never printed.
    secret: Secret,
    /// Whether the agent's host shares this machine's monotonic clock.
    pub same_clock: Arc<AtomicBool>,
    /// Commands refused (wrong or missing token, bad frame).
    pub refused: Arc<AtomicU64>,
}

impl JointGate {
    /// A gate that accepts nobody yet.
    pub fn new(module: ModuleId) -> JointGate {
        JointGate {
            module,
            token: Arc::new(AtomicU64::new(0)),
            secret: Secret(seal::random_key()),
            same_clock: Arc::new(AtomicBool::new(true)),
            refused: Arc::new(AtomicU64::new(0)),
        }
    }
}

/// A joint's secret, whose `Debug` does not show it.
#[derive(Clone)]
struct Secret(Key);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Secret(..)")
    }
}

impl JointGate {
    /// The key of this joint's incarnation `token`.
    pub fn incarnation_key(&self, token: u64) -> Key {
        seal::incarnation_key(&self.secret.0, self.module.joint, token)
    }

    /// The sealer or opener of the current incarnation, made anew when the incarnation
    /// changed; `None` while there is none.
    fn current<'c, T>(&self, cached: &'c mut Option<(u64, T)>, make: impl FnOnce(&Key) -> T) -> Option<&'c mut T> {
        let token = self.token.load(Ordering::Acquire);
        if token == 0 {
            return None;
        }
        if cached.as_ref().is_none_or(|(t, _)| *t != token) {
            *cached = Some((token, make(&self.incarnation_key(token))));
        }
        cached.as_mut().map(|(_, x)| x)
    }
}

/// The running gateway of a run's remote joints.
pub struct Gateway {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

/// A gateway that could not start.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// The plant's services for the joint could not be opened.
    #[error("gateway of joint {joint}: {source}")]
    Ipc {
        /// The joint.
        joint: usize,
        /// The iceoryx2 failure.
        source: mipc::IpcError,
    },
    /// zenoh refused a declaration.
    #[error("gateway of joint {joint}: {source}")]
    Zenoh {
        /// The joint.
        joint: usize,
        /// The zenoh failure.
        source: RemoteError,
    },
}

/// The wait settings of the gateway threads (the run's own).
#[derive(Clone, Copy, Debug)]
pub struct GatewayWait {
    /// The strategy.
    pub strategy: WaitStrategy,
    /// Spin budget, us.
    pub spin_us: u64,
    /// How long to wait for the plant's services.
    pub startup: Duration,
}

impl Gateway {
    /// Opens the plant's services of every gate's joint and starts forwarding. Returns when
    /// every thread is ready (or the first failure).
    pub fn start(run: &RunIdentity, session: &Session, gates: &[JointGate], wait: GatewayWait) -> Result<Gateway, GatewayError> {
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), GatewayError>>();
        for gate in gates {
            for direction in [Direction::Down, Direction::Up] {
                let (run, session, gate, stop, ready) =
                    (run.clone(), session.clone(), gate.clone(), stop.clone(), ready_tx.clone());
                let name = format!("gateway-{}-{direction:?}", gate.module.chunk()).to_lowercase();
                let t = std::thread::Builder::new()
                    .name(name)
                    .spawn(move || match direction {
                        Direction::Down => down(&run, &session, &gate, &stop, wait, &ready),
                        Direction::Up => up(&run, &session, &gate, &stop, wait, &ready),
                    })
                    .expect("spawn a gateway thread");
                threads.push(t);
            }
        }
        drop(ready_tx);
        let gateway = Gateway { stop, threads };
        for _ in 0..2 * gates.len() {
            match ready_rx.recv() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return Err(e),
                Err(_) => break,
            }
        }
        Ok(gateway)
    }
}

impl Drop for Gateway {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

type Ready = std::sync::mpsc::Sender<Result<(), GatewayError>>;

fn down(run: &RunIdentity, session: &Session, gate: &JointGate, stop: &AtomicBool, wait: GatewayWait, ready: &Ready) {
    let (j, key) = (gate.module.joint, module_down_key(run.id(), gate.module));
    let ipc_err = |source| GatewayError::Ipc { joint: j, source };
    let open = || -> Result<_, GatewayError> {
        let node = mipc::node(run, &format!("gateway-{}-down", gate.module.chunk())).map_err(ipc_err)?;
        let inbox = JointInbox::open(&node, run, j, gate.module.slot, wait.startup).map_err(ipc_err)?;
        let publisher = session
            .declare_publisher(key.clone())
            .express(true)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| GatewayError::Zenoh { joint: j, source: declare_error(format!("{key} publisher"))(e) })?;
        Ok((node, inbox, publisher))
    };
    let (_node, inbox, publisher) = match open() {
        Ok(x) => x,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let _ = ready.send(Ok(()));
    let mut buffer: FrameBuffer = [0; MAX_FRAME];
    let mut sealer: Option<(u64, Sealer)> = None;
    let mut send = |frame: &[u8]| {
        if let Some(s) = gate.current(&mut sealer, |key| Sealer::new(key, Direction::Down)) {
            let _ = publisher.put(frame).attachment(&s.seal(frame)[..]).wait();
        }
    };
    let spin = Duration::from_micros(wait.spin_us);
    while !stop.load(Ordering::Relaxed) {
        let _ = wait::wait_until(wait.strategy, spin, &inbox.wake, Duration::from_millis(50), || {
            let mut sent = false;
            // Restores first: the plant sends one before the measurement it precedes.
            while let Ok(Some(r)) = inbox.restores.receive() {
                send(wire::encode(r.payload(), &mut buffer));
                sent = true;
            }
            while let Ok(Some(m)) = inbox.measurements.receive() {
                send(wire::encode(m.payload(), &mut buffer));
                sent = true;
            }
            sent
        });
        while let Ok(Some(c)) = inbox.controls.receive() {
            let c = *c.payload();
            if c.joint < 0 || c.joint as usize == j {
                send(wire::encode(&c, &mut buffer));
            }
        }
        if wait::termination_requested() {
            break;
        }
    }
}

fn up(run: &RunIdentity, session: &Session, gate: &JointGate, stop: &AtomicBool, wait: GatewayWait, ready: &Ready) {
    let (j, key) = (gate.module.joint, module_up_key(run.id(), gate.module));
    let ipc_err = |source| GatewayError::Ipc { joint: j, source };
    let open = || -> Result<_, GatewayError> {
        let node = mipc::node(run, &format!("gateway-{}-up", gate.module.chunk())).map_err(ipc_err)?;
        let outbox = JointOutbox::open(&node, run, j, gate.module.slot, wait.startup).map_err(ipc_err)?;
        let subscriber = session
            .declare_subscriber(key.clone())
            .wait()
            .map_err(|e| GatewayError::Zenoh { joint: j, source: declare_error(format!("{key} subscriber"))(e) })?;
        Ok((node, outbox, subscriber))
    };
    let (_node, outbox, subscriber) = match open() {
        Ok(x) => x,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let _ = ready.send(Ok(()));
    let spin = Duration::from_micros(wait.spin_us);
    let mut opener: Option<(u64, Opener)> = None;
    while !stop.load(Ordering::Relaxed) && !wait::termination_requested() {
        let Some(sample) = super::receive(&subscriber, wait.strategy, spin) else { continue };
        let arrived_ns = clock::monotonic_ns();
        // The lengths first: a frame or seal of another size is refused before anything is
        // copied.
        let payload = sample.payload();
        let attachment = sample.attachment().filter(|a| a.len() == seal::ATTACHMENT_LEN).map(|a| a.to_bytes());
        let command = (payload.len() == wire::frame_len::<JointCommand>() && attachment.is_some())
            .then(|| payload.to_bytes())
            .and_then(|frame| {
                let opener = gate.current(&mut opener, |key| Opener::new(key, Direction::Up))?;
                opener.open(&frame, attachment.as_deref()).ok()?;
                wire::decode::<JointCommand>(&frame)
            });
        let Some(mut command) = command else {
            gate.refused.fetch_add(1, Ordering::Relaxed);
            continue;
        };
        if !gate.same_clock.load(Ordering::Relaxed) {
            map_agent_stamps(&mut command, arrived_ns);
        }
        outbox.send(command);
    }
}

/// Maps a remote agent's receive and send stamps onto the plant's clock (symmetric path; see
/// the module docs). Commands without stamps are left alone.
pub fn map_agent_stamps(c: &mut JointCommand, arrived_ns: u64) {
    if c.plant_publish_ns == 0 || c.agent_receive_ns == 0 || c.agent_send_ns < c.agent_receive_ns {
        return;
    }
    let compute = c.agent_send_ns - c.agent_receive_ns;
    let network = arrived_ns.saturating_sub(c.plant_publish_ns).saturating_sub(compute);
    // Saturating: the stamps come from the network and may be anything.
    c.agent_receive_ns = c.plant_publish_ns.saturating_add(network / 2);
    c.agent_send_ns = c.agent_receive_ns.saturating_add(compute);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remote_stamps_keep_compute_time_and_split_the_network_time_evenly() {
        // Published at 1000 (plant clock); the agent's clock is far off; it computed 30 ns; the
        // answer arrived at 1230: 200 ns of network, 100 each way.
        let mut c =
            JointCommand { plant_publish_ns: 1000, agent_receive_ns: 5_000_000, agent_send_ns: 5_000_030, ..Default::default() };
        map_agent_stamps(&mut c, 1230);
        assert_eq!((c.agent_receive_ns, c.agent_send_ns), (1100, 1130));
        // Crafted stamps near u64::MAX saturate instead of overflowing.
        let mut crafted =
            JointCommand { plant_publish_ns: u64::MAX - 1, agent_receive_ns: 1, agent_send_ns: u64::MAX, ..Default::default() };
        map_agent_stamps(&mut crafted, u64::MAX);
        assert_eq!((crafted.agent_receive_ns, crafted.agent_send_ns), (u64::MAX - 1, u64::MAX));
        let mut unstamped = JointCommand { plant_publish_ns: 0, agent_receive_ns: 7, agent_send_ns: 9, ..Default::default() };
        map_agent_stamps(&mut unstamped, 1230);
        assert_eq!((unstamped.agent_receive_ns, unstamped.agent_send_ns), (7, 9));
    }
}
