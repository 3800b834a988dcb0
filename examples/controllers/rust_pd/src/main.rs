//! `rust_pd`: a PD controller as an mrm joint module, in Rust.
//!
//! `tau = -kp e - kd e_dot` with `e = q - q_des`, `e_dot = qd - qd_des` (motor-side torque,
//! N m); the velocity is the module's, or the encoder's finite difference when the module gives
//! none. `params = { kp = ..., kd = ... }` in the joint's `[joint.controller]` table, N m/rad
//! and N m s/rad. It logs `e` and `e_dot`; its checkpoint is the previous encoder sample.
//! `examples/controllers/pd.py` is the same arithmetic in Python (a test holds both to the same
//! `ticks.bin`).

#![forbid(unsafe_code)]

use joint_agent::interface::{Controller, LocalInput, RestoreError};
use mrm_protocol::record::TermDeclaration;

/// The PD law and the state its finite difference needs.
struct Pd {
    kp: f64,
    kd: f64,
    previous_position_rad: f64,
}

impl Controller for Pd {
    fn terms(&self) -> Vec<TermDeclaration> {
        vec![TermDeclaration::instantaneous("e"), TermDeclaration::instantaneous("e_dot")]
    }

    fn step(&mut self, x: &LocalInput, terms: &mut [f64]) -> f64 {
        let qd = if x.velocity_rad_s.is_nan() {
            if self.previous_position_rad.is_nan() { 0.0 } else { (x.encoder_position_rad - self.previous_position_rad) / x.dt_s }
        } else {
            x.velocity_rad_s
        };
        self.previous_position_rad = x.encoder_position_rad;
        let e = x.encoder_position_rad - x.reference.position_rad;
        let e_dot = qd - x.reference.velocity_rad_s;
        terms[0] = e;
        terms[1] = e_dot;
        -self.kp * e - self.kd * e_dot
    }

    fn checkpoint_into(&self, out: &mut [f64]) -> usize {
        out[0] = self.previous_position_rad;
        1
    }

    fn restore_from(&mut self, state: &[f64]) -> Result<(), RestoreError> {
        match state {
            [q] if !q.is_infinite() => {
                self.previous_position_rad = *q;
                Ok(())
            }
            [q] => Err(RestoreError::BadValue { index: 0, value: *q }),
            _ => Err(RestoreError::Length { got: state.len(), expected: 1 }),
        }
    }

    /// The previous position is all the state there is: a hot standby twin can run it.
    fn checkpoint_is_complete(&self) -> bool {
        true
    }
}

/// `params.NAME` as a finite number >= 0.
fn gain(params: &serde_json::Value, name: &str) -> Result<f64, String> {
    match params.get(name).and_then(serde_json::Value::as_f64) {
        Some(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Some(v) => Err(format!("{name} must be a finite number >= 0, got {v}")),
        None => Err(format!("{name}: a number is required (params = {{ kp = ..., kd = ... }})")),
    }
}

fn main() -> std::process::ExitCode {
    joint_agent::agent::serve(|params| -> Result<Pd, String> {
        Ok(Pd { kp: gain(params, "kp")?, kd: gain(params, "kd")?, previous_position_rad: f64::NAN })
    })
}
