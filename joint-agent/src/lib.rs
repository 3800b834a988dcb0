//! `joint-agent`: the controller of one joint module of a modular robot manipulator.
//!
//! The library holds the paper's decentralized robust zero-sum neuro-optimal controller
//! ([`controller::JointController`]) and its baselines, the parameter profiles
//! ([`params`]), the joint's own reference trajectory ([`reference`]) and the encoder velocity
//! estimator ([`estimator`]). Everything here is local to one joint: no type in this crate can
//! carry another joint's state.
//!
//! - [`interface`]: the [`Controller`] trait every joint module's controller implements;
//! - [`controller`]: the paper's controller (eqs. 3-45) and its baselines;
//! - [`params`]: parameters, profiles, units and their validation;
//! - [`estimator`]: the encoder velocity estimator;
//! - [`reference`]: the joint's reference trajectory;
//! - [`agent`]: the agent core (measurement validation, checkpoint, corrupt faults) and the
//!   agent process over iceoryx2.
//!
//! `docs/controller.md` maps each equation of the paper to the function that implements it
//! and the test that checks it.

#![forbid(unsafe_code)]

pub mod agent;
pub mod controller;
pub mod estimator;
pub mod interface;
pub mod params;
pub mod reference;

pub use controller::{ControlOutput, ControllerState, JointController};
pub use interface::{Controller, LocalInput, RestoreError};
pub use params::{ControllerConfig, ControllerParams, ModuleRating, Profile, Variant};
pub use reference::{Reference, ReferenceSample};
