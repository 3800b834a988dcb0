//! The controller interface: what any joint module's controller is given and gives back.
//!
//! A [`Controller`] sees exactly what one module may know ([`LocalInput`]: its own encoder,
//! velocity if the module gives one, torque sensor, reference sample, time and period) and
//! returns the motor torque with the values of the terms it declares by name
//! ([`Controller::terms`]); the run log records them beside the common fields of every joint.
//! A checkpoint/restore pair lets a restarted module resume warm. The paper's law and its
//! baselines ([`crate::controller::JointController`]) implement it; so does any user's
//! controller, run as a module process through [`crate::agent::serve`].

use mrm_protocol::record::TermDeclaration;

use crate::reference::ReferenceSample;

/// Everything a joint controller may know at a tick: its own module's sensors and reference.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LocalInput {
    /// Time of the sample, s.
    pub time_s: f64,
    /// Time since this controller's previous step, s: one control period, several after a
    /// stall or a restart.
    pub dt_s: f64,
    /// The control period T, s.
    pub control_period_s: f64,
    /// Encoder position q_i, rad.
    pub encoder_position_rad: f64,
    /// Joint velocity from the module, rad/s; NaN if the module provides none.
    pub velocity_rad_s: f64,
    /// Joint torque-sensor reading tau_si, N m (link side).
    pub torque_sensor_nm: f64,
    /// This joint's reference (x_d, xd_dot, xd_ddot).
    pub reference: ReferenceSample,
}

/// Why a checkpoint cannot be restored.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RestoreError {
    /// Not as many values as this controller's checkpoints hold.
    #[error("a checkpoint of {got} values where this controller's hold {expected}")]
    Length {
        /// Values given.
        got: usize,
        /// Values a checkpoint of this controller holds.
        expected: usize,
    },
    /// The module has stepped (or resumed) already: a checkpoint is taken only before a
    /// (re)started module's first measurement.
    #[error("a checkpoint arrived after the module's first step")]
    AfterStart,
    /// A resynchronisation ([`mrm_protocol::RESTORE_RESYNC`]) for a module whose joint has no
    /// hot standby: only a twin (or its active partner) is brought in step after it stepped.
    #[error("a resynchronisation for a module without a hot standby")]
    NoStandby,
    /// A value that no checkpoint of this controller holds (NaN, infinite, out of range).
    #[error("checkpoint value {index} is {value}, which no checkpoint of this controller holds")]
    BadValue {
        /// Its index.
        index: usize,
        /// The value.
        value: f64,
    },
}

/// A decentralized joint controller: one joint's local input in, a motor torque out.
///
/// Implementations must not allocate, lock or log in [`Controller::step`]: it runs in the
/// module's control loop, once per period.
pub trait Controller {
    /// The terms [`Controller::step`] writes, in order (at most
    /// [`mrm_protocol::MAX_TERMS`], unique column names). Called once, before the first step.
    fn terms(&self) -> Vec<TermDeclaration>;

    /// One control step: returns the motor torque, N m (motor side), and writes the declared
    /// terms' values into `terms` (as many as [`Controller::terms`] declares).
    fn step(&mut self, input: &LocalInput, terms: &mut [f64]) -> f64;

    /// Writes the evolving state into `out` (at most [`mrm_protocol::MAX_CHECKPOINT`] values)
    /// and returns how many. The default holds nothing: a restart is cold.
    fn checkpoint_into(&self, out: &mut [f64]) -> usize {
        let _ = out;
        0
    }

    /// Resumes from values [`Controller::checkpoint_into`] wrote: the next step continues
    /// exactly as the checkpointed controller's would have. The default accepts only an empty
    /// checkpoint.
    fn restore_from(&mut self, state: &[f64]) -> Result<(), RestoreError> {
        if state.is_empty() { Ok(()) } else { Err(RestoreError::Length { got: state.len(), expected: 0 }) }
    }

    /// Whether [`Controller::checkpoint_into`] captures the whole state, so that a controller
    /// restored from it steps bit for bit as the checkpointed one would have. A hot standby
    /// twin (docs/faults.md) needs it; the default says no.
    fn checkpoint_is_complete(&self) -> bool {
        false
    }
}
