//! The typed port bundle of each role, in iceoryx2's builder style: the plant creates every
//! service of a run ([`PlantPorts::create`]), a joint module opens its own joint's
//! ([`JointPorts::open`]: what comes in, [`JointInbox`], and what goes out, [`JointOutbox`];
//! the gateway of a remote joint opens each half in its own thread), the supervisor opens the
//! plant's status and events and the run's control ([`SupervisorPorts::open`]). Service names
//! and qualities of service are written here once; `docs/protocol.md` lists them.

use std::time::Duration;

use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{EventId, ipc};

use crate::ipc::{self as mipc, IpcError, PubSubQos};
use crate::names::RunIdentity;
use crate::{EventSample, JointCommand, JointMeasurement, JointRestore, ModuleSlot, PlantStatus, RunControl, control};

/// A publisher of `T` on shared memory.
pub type Pub<T> = Publisher<ipc::Service, T, ()>;
/// A subscriber of `T` on shared memory.
pub type Sub<T> = Subscriber<ipc::Service, T, ()>;

/// Keeps the service handles of a bundle alive as long as its ports.
type Services = Vec<Box<dyn std::any::Any>>;

// Subscribers: the module, its hot-standby twin, a restarted process before iceoryx2 has
// reclaimed a dead one's port, and an observer (`examples/python/subscribe_measurements.py`).
const MEASUREMENT_QOS: PubSubQos = PubSubQos { max_publishers: 1, max_subscribers: 6, buffer: 4, history: 0 };
const COMMAND_QOS: PubSubQos = PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 16, history: 0 };
const RESTORE_QOS: PubSubQos = PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 2, history: 0 };
const STATUS_QOS: PubSubQos = PubSubQos { max_publishers: 1, max_subscribers: 4, buffer: 16, history: 1 };
const EVENTS_QOS: PubSubQos = PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 4096, history: 0 };

/// What reaches joint `j`'s module: its measurements and restores, the plant's wake-up, the
/// run's control messages.
pub struct JointInbox {
    /// `mrm/joint/<j>/measurement` (shared by both module slots of a hot standby).
    pub measurements: Sub<JointMeasurement>,
    /// `mrm/joint/<j>/restore` (slot b: `mrm/joint/<j>/b/restore`).
    pub restores: Sub<JointRestore>,
    /// `mrm/joint/<j>/wake`: the plant notifies after each measurement.
    pub wake: Listener<ipc::Service>,
    /// `mrm/run/control`.
    pub controls: Sub<RunControl>,
    _services: Services,
}

impl JointInbox {
    /// Opens the incoming services of joint `j`'s module in `slot` (created by the plant),
    /// waiting up to `timeout` for them to exist.
    pub fn open(
        node: &Node<ipc::Service>,
        run: &RunIdentity,
        j: usize,
        slot: ModuleSlot,
        timeout: Duration,
    ) -> Result<JointInbox, IpcError> {
        let m_name = RunIdentity::measurement_service(j);
        let r_name = RunIdentity::slot_restore_service(j, slot);
        let w_name = RunIdentity::agent_wake_service(j);
        let m = mipc::open_pubsub::<JointMeasurement>(node, run, &m_name, timeout)?;
        let r = mipc::open_pubsub::<JointRestore>(node, run, &r_name, timeout)?;
        let w = mipc::open_event(node, run, &w_name, timeout)?;
        let c = mipc::open_pubsub::<RunControl>(node, run, RunIdentity::CONTROL_SERVICE, timeout)?;
        Ok(JointInbox {
            measurements: mipc::subscriber(&m, &m_name)?,
            restores: mipc::subscriber(&r, &r_name)?,
            wake: mipc::listener(&w, &w_name)?,
            controls: mipc::subscriber(&c, RunIdentity::CONTROL_SERVICE)?,
            _services: vec![Box::new(m), Box::new(r), Box::new(w), Box::new(c)],
        })
    }

    /// Whether a control message asks joint `j` to stop (a shutdown of the run or of `j`).
    /// Reads every queued control message.
    pub fn shutdown_requested(&self, j: usize) -> bool {
        let mut stop = false;
        while let Ok(Some(c)) = self.controls.receive() {
            if c.command == control::SHUTDOWN && (c.joint < 0 || c.joint as usize == j) {
                stop = true;
            }
        }
        stop
    }
}

/// What joint `j`'s module sends: its commands, with the wake-up of the plant.
pub struct JointOutbox {
    /// `mrm/joint/<j>/command` (one publisher: the joint's module; slot b:
    /// `mrm/joint/<j>/b/command`).
    pub commands: Pub<JointCommand>,
    plant_wake: Notifier<ipc::Service>,
    event_id: EventId,
    _services: Services,
}

impl JointOutbox {
    /// Opens the outgoing services of joint `j`'s module in `slot` (created by the plant),
    /// waiting up to `timeout`.
    pub fn open(
        node: &Node<ipc::Service>,
        run: &RunIdentity,
        j: usize,
        slot: ModuleSlot,
        timeout: Duration,
    ) -> Result<JointOutbox, IpcError> {
        let c_name = RunIdentity::slot_command_service(j, slot);
        let c = mipc::open_pubsub::<JointCommand>(node, run, &c_name, timeout)?;
        let w = mipc::open_event(node, run, RunIdentity::PLANT_WAKE_SERVICE, timeout)?;
        Ok(JointOutbox {
            commands: mipc::publisher(&c, &c_name)?,
            plant_wake: mipc::notifier(&w, RunIdentity::PLANT_WAKE_SERVICE)?,
            event_id: EventId::new(j),
            _services: vec![Box::new(c), Box::new(w)],
        })
    }

    /// Sends a command and wakes the plant.
    #[inline]
    pub fn send(&self, command: JointCommand) {
        mipc::send(&self.commands, command);
        let _ = self.plant_wake.notify_with_custom_event_id(self.event_id);
    }
}

/// Everything joint `j`'s module opens.
pub struct JointPorts {
    /// What comes in.
    pub inbox: JointInbox,
    /// What goes out.
    pub outbox: JointOutbox,
}

impl JointPorts {
    /// Opens the services of joint `j`'s module in `slot`, waiting up to `timeout` for the
    /// plant to create them.
    pub fn open(
        node: &Node<ipc::Service>,
        run: &RunIdentity,
        j: usize,
        slot: ModuleSlot,
        timeout: Duration,
    ) -> Result<JointPorts, IpcError> {
        Ok(JointPorts {
            inbox: JointInbox::open(node, run, j, slot, timeout)?,
            outbox: JointOutbox::open(node, run, j, slot, timeout)?,
        })
    }
}

/// The plant's side of every service of a run: it creates them all.
pub struct PlantPorts {
    /// Per joint: its measurements.
    pub measurements: Vec<Pub<JointMeasurement>>,
    /// Per joint: its commands.
    pub commands: Vec<Sub<JointCommand>>,
    /// Per joint: its restores.
    pub restores: Vec<Pub<JointRestore>>,
    /// Per joint: the wake-up of its module (both slots of a hot standby listen).
    pub agent_wake: Vec<Notifier<ipc::Service>>,
    /// Per joint with a hot standby: the commands and restores of its module slot b.
    pub slot_b: Vec<Option<SlotB>>,
    /// `mrm/plant/wake`: modules notify it (event id = joint). An `Option` so that a wait can
    /// take it out while its poll borrows the rest.
    pub plant_wake: Option<Listener<ipc::Service>>,
    /// `mrm/plant/status`.
    pub status: Pub<PlantStatus>,
    /// `mrm/plant/events`.
    pub events: Pub<EventSample>,
    /// `mrm/run/control`.
    pub control: Sub<RunControl>,
    _services: Services,
}

/// The plant's side of a joint's module slot b (hot standby).
pub struct SlotB {
    /// `mrm/joint/<j>/b/command`.
    pub commands: Sub<JointCommand>,
    /// `mrm/joint/<j>/b/restore`.
    pub restores: Pub<JointRestore>,
}

impl PlantPorts {
    /// Creates the services of a run of `n` joints (an existing one is an error: someone
    /// else owns it); `standby[j]` adds joint j's module slot b.
    pub fn create(node: &Node<ipc::Service>, run: &RunIdentity, n: usize, standby: &[bool]) -> Result<PlantPorts, IpcError> {
        let mut services: Services = Vec::new();
        let (mut measurements, mut commands, mut restores, mut agent_wake) = (vec![], vec![], vec![], vec![]);
        let mut slot_b = Vec::with_capacity(n);
        for j in 0..n {
            let m = RunIdentity::measurement_service(j);
            let s = mipc::create_pubsub::<JointMeasurement>(node, run, &m, MEASUREMENT_QOS)?;
            measurements.push(mipc::publisher(&s, &m)?);
            services.push(Box::new(s));
            let c = RunIdentity::command_service(j);
            let s = mipc::create_pubsub::<JointCommand>(node, run, &c, COMMAND_QOS)?;
            commands.push(mipc::subscriber(&s, &c)?);
            services.push(Box::new(s));
            let r = RunIdentity::restore_service(j);
            let s = mipc::create_pubsub::<JointRestore>(node, run, &r, RESTORE_QOS)?;
            restores.push(mipc::publisher(&s, &r)?);
            services.push(Box::new(s));
            let w = RunIdentity::agent_wake_service(j);
            let s = mipc::create_event(node, run, &w, 2, 4)?;
            agent_wake.push(mipc::notifier(&s, &w)?);
            services.push(Box::new(s));
            if standby.get(j).copied().unwrap_or(false) {
                let c = RunIdentity::slot_command_service(j, ModuleSlot::B);
                let cs = mipc::create_pubsub::<JointCommand>(node, run, &c, COMMAND_QOS)?;
                let r = RunIdentity::slot_restore_service(j, ModuleSlot::B);
                let rs = mipc::create_pubsub::<JointRestore>(node, run, &r, RESTORE_QOS)?;
                slot_b.push(Some(SlotB { commands: mipc::subscriber(&cs, &c)?, restores: mipc::publisher(&rs, &r)? }));
                services.push(Box::new(cs));
                services.push(Box::new(rs));
            } else {
                slot_b.push(None);
            }
        }
        let s = mipc::create_event(node, run, RunIdentity::PLANT_WAKE_SERVICE, 2 * n + 2, 2)?;
        let plant_wake = mipc::listener(&s, RunIdentity::PLANT_WAKE_SERVICE)?;
        services.push(Box::new(s));
        let s = mipc::create_pubsub::<PlantStatus>(node, run, RunIdentity::STATUS_SERVICE, STATUS_QOS)?;
        let status = mipc::publisher(&s, RunIdentity::STATUS_SERVICE)?;
        services.push(Box::new(s));
        let s = mipc::create_pubsub::<EventSample>(node, run, RunIdentity::EVENTS_SERVICE, EVENTS_QOS)?;
        let events = mipc::publisher(&s, RunIdentity::EVENTS_SERVICE)?;
        services.push(Box::new(s));
        // Subscribers: the plant, every module process (two per joint with a hot standby) and
        // restarted ones before iceoryx2 has reclaimed the dead ones' ports.
        let modules = n + standby.iter().filter(|s| **s).count();
        let control_qos = PubSubQos { max_publishers: 1, max_subscribers: 2 * modules + 4, buffer: 8, history: 0 };
        let s = mipc::create_pubsub::<RunControl>(node, run, RunIdentity::CONTROL_SERVICE, control_qos)?;
        let control = mipc::subscriber(&s, RunIdentity::CONTROL_SERVICE)?;
        services.push(Box::new(s));
        Ok(PlantPorts {
            measurements,
            commands,
            restores,
            agent_wake,
            slot_b,
            plant_wake: Some(plant_wake),
            status,
            events,
            control,
            _services: services,
        })
    }
}

/// The supervisor's ports: the plant's status and events, the run's control.
pub struct SupervisorPorts {
    /// `mrm/plant/status`.
    pub status: Sub<PlantStatus>,
    /// `mrm/plant/events`.
    pub events: Sub<EventSample>,
    control: Pub<RunControl>,
    seq: u64,
    _services: Services,
}

impl SupervisorPorts {
    /// Opens the plant's status and events and the run's control, waiting up to `timeout` for
    /// each to exist.
    pub fn open(node: &Node<ipc::Service>, run: &RunIdentity, timeout: Duration) -> Result<SupervisorPorts, IpcError> {
        let s = mipc::open_pubsub::<PlantStatus>(node, run, RunIdentity::STATUS_SERVICE, timeout)?;
        let e = mipc::open_pubsub::<EventSample>(node, run, RunIdentity::EVENTS_SERVICE, timeout)?;
        let c = mipc::open_pubsub::<RunControl>(node, run, RunIdentity::CONTROL_SERVICE, timeout)?;
        Ok(SupervisorPorts {
            status: mipc::subscriber(&s, RunIdentity::STATUS_SERVICE)?,
            events: mipc::subscriber(&e, RunIdentity::EVENTS_SERVICE)?,
            control: mipc::publisher(&c, RunIdentity::CONTROL_SERVICE)?,
            seq: 0,
            _services: vec![Box::new(s), Box::new(e), Box::new(c)],
        })
    }

    /// Sends a control message (`control::*`) about `joint` (-1: all).
    pub fn send(&mut self, command: u32, joint: i32) {
        self.seq += 1;
        mipc::send(&self.control, RunControl { seq: self.seq, command, joint });
    }

    /// Asks every process of the run to stop.
    pub fn shutdown(&mut self) {
        self.send(control::SHUTDOWN, -1);
    }
}
