//! Plant physics beyond the rigid bodies: integrator, friction, sensors, contact.

pub mod contact;
pub mod friction;
pub mod integrator;
pub mod sensors;
