//! `plant-sim`: the simulated modular robot manipulator.
//!
//! - [`model`]: the robot model, from URDF ([`model::urdf`]) or a module assembly
//!   ([`model::assembly`]);
//! - [`dynamics`]: rigid-body dynamics (RNEA, CRBA, ABA, kinematics, energies), verified
//!   against Pinocchio 4.1.0 reference data in `tests/`.

pub mod dynamics;
pub mod model;
pub mod physics;
pub mod plant;
pub mod runtime;

pub use plant::{JointPhysics, JointTruth, Plant, PlantError, PlantSpec, SensorReading};
