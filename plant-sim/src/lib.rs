//! `plant-sim`: the simulated modular robot manipulator.
//!
//! - [`model`]: the robot model, from URDF ([`model::urdf`]) or a module assembly
//!   ([`model::assembly`]);
//! - [`dynamics`]: rigid-body dynamics (RNEA, CRBA, ABA, kinematics, energies), verified
//!   against Pinocchio 4.1.0 reference data in `tests/`;
//! - [`physics`]: friction, torque sensors and encoders, contact and collision pulses, the
//!   integrator;
//! - [`plant`]: the [`Plant`]: the coupled manipulator with its modules, one control period
//!   per step;
//! - [`runtime`]: the plant in a run: the tick engine, the pure coordination core (faults,
//!   presence, watchdog, restarts), the run log writer, and the iceoryx2 process shell.

#![forbid(unsafe_code)]

pub mod dynamics;
pub mod model;
pub mod physics;
pub mod plant;
pub mod runtime;

pub use plant::{JointPhysics, JointTruth, Plant, PlantError, PlantSpec, SensorReading};
