//! The plant's iceoryx2 ports: every service of a run is created here (the plant owns them),
//! with the quality of service each needs.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use mrm_protocol::ipc::{self as mipc, IpcError, PubSubQos};
use mrm_protocol::names::RunIdentity;
use mrm_protocol::{EventSample, JointCommand, JointMeasurement, JointRestore, PlantStatus, RunControl};

/// The plant side of every service.
pub(crate) struct Ports {
    pub measurements: Vec<Publisher<ipc::Service, JointMeasurement, ()>>,
    pub commands: Vec<Subscriber<ipc::Service, JointCommand, ()>>,
    pub restores: Vec<Publisher<ipc::Service, JointRestore, ()>>,
    pub agent_wake: Vec<Notifier<ipc::Service>>,
    pub plant_wake: Option<Listener<ipc::Service>>,
    pub status: Publisher<ipc::Service, PlantStatus, ()>,
    pub events: Publisher<ipc::Service, EventSample, ()>,
    pub control: Subscriber<ipc::Service, RunControl, ()>,
    // Keep the services alive for the whole run.
    _services: Vec<Box<dyn std::any::Any>>,
}

/// Creates the services of a run of `n` joints.
pub(crate) fn create_ports(node: &iceoryx2::node::Node<ipc::Service>, run: &RunIdentity, n: usize) -> Result<Ports, IpcError> {
    let mut services: Vec<Box<dyn std::any::Any>> = Vec::new();
    let mut measurements = Vec::new();
    let mut commands = Vec::new();
    let mut restores = Vec::new();
    let mut agent_wake = Vec::new();
    for j in 0..n {
        let m = RunIdentity::measurement_service(j);
        let s = mipc::create_pubsub::<JointMeasurement>(
            node,
            run,
            &m,
            PubSubQos { max_publishers: 1, max_subscribers: 4, buffer: 4, history: 0 },
        )?;
        measurements.push(mipc::publisher(&s, &m)?);
        services.push(Box::new(s));
        let c = RunIdentity::command_service(j);
        let s = mipc::create_pubsub::<JointCommand>(
            node,
            run,
            &c,
            PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 16, history: 0 },
        )?;
        commands.push(mipc::subscriber(&s, &c)?);
        services.push(Box::new(s));
        let r = RunIdentity::restore_service(j);
        let s = mipc::create_pubsub::<JointRestore>(
            node,
            run,
            &r,
            PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 2, history: 0 },
        )?;
        restores.push(mipc::publisher(&s, &r)?);
        services.push(Box::new(s));
        let w = RunIdentity::agent_wake_service(j);
        let s = mipc::create_event(node, run, &w, 2, 2)?;
        agent_wake.push(mipc::notifier(&s, &w)?);
        services.push(Box::new(s));
    }
    let s = mipc::create_event(node, run, RunIdentity::PLANT_WAKE_SERVICE, n + 2, 2)?;
    let plant_wake = mipc::listener(&s, RunIdentity::PLANT_WAKE_SERVICE)?;
    services.push(Box::new(s));
    let s = mipc::create_pubsub::<PlantStatus>(
        node,
        run,
        RunIdentity::STATUS_SERVICE,
        PubSubQos { max_publishers: 1, max_subscribers: 4, buffer: 16, history: 1 },
    )?;
    let status = mipc::publisher(&s, RunIdentity::STATUS_SERVICE)?;
    services.push(Box::new(s));
    let s = mipc::create_pubsub::<EventSample>(
        node,
        run,
        RunIdentity::EVENTS_SERVICE,
        PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 4096, history: 0 },
    )?;
    let events = mipc::publisher(&s, RunIdentity::EVENTS_SERVICE)?;
    services.push(Box::new(s));
    let s = mipc::create_pubsub::<RunControl>(
        node,
        run,
        RunIdentity::CONTROL_SERVICE,
        PubSubQos { max_publishers: 1, max_subscribers: n + 4, buffer: 8, history: 0 },
    )?;
    let control = mipc::subscriber(&s, RunIdentity::CONTROL_SERVICE)?;
    services.push(Box::new(s));
    Ok(Ports {
        measurements,
        commands,
        restores,
        agent_wake,
        plant_wake: Some(plant_wake),
        status,
        events,
        control,
        _services: services,
    })
}
