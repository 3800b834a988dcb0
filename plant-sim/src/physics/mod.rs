//! Plant physics beyond the rigid bodies: integrator, friction, sensors, contact.

pub mod integrator;
