//! One joint module's controller: the paper's decentralized robust zero-sum neuro-optimal law
//! (eq. 46) and its baselines.
//!
//! [`JointController`] is a pure struct: [`JointController::step`] takes only this joint's
//! [`LocalInput`] (encoder position, velocity if the module gives one, torque-sensor reading,
//! its own reference sample) and returns the motor torque with every internal term. It never
//! sees another joint. Per step, at `t_k`:
//!
//! 1. velocity `x2` (measured, or estimated from the encoder) and the errors, `s` (eq. 10);
//! 2. `u1`, the JTF model compensation (eq. 18);
//! 3. `u2 = u2f + u2h` (eqs. 23-32) with the integral states at `t_k`;
//! 4. `u3` from the critic (eq. 43, as eq. 46 applies it) or the u-action NN (eq. 42);
//!    `p_hat` (eq. 43);
//! 5. the critic update (eq. 40) with `p_c = grad sigma(s) s_dot_hat`, then the action NNs
//!    (eqs. 44-45), and the integrals, each by forward Euler over `dt`;
//! 6. `tau = u1 + u2 + u3 (+ probing)` (eq. 46), or the variant's subset.
//!
//! No allocation, no locks, no logging.

pub mod critic;
pub mod jtf;
pub mod robust;

use serde::{Deserialize, Serialize};

use crate::estimator::VelocityEstimator;
pub use crate::interface::LocalInput;
use crate::interface::{Controller, RestoreError};
use crate::params::{BasisKind, ControllerParams, CostInput, FrictionSign, SDotSource, U3Source, Variant};
use critic::{Basis, NEURONS};
use jtf::FrictionEstimate;
use mrm_protocol::record::TermDeclaration;

/// The command and every internal term of one step (for the run log).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControlOutput {
    /// Motor torque command tau_i, N m (motor side).
    pub torque_nm: f64,
    /// Velocity used (measured or estimated), rad/s.
    pub velocity_rad_s: f64,
    /// Position error e, rad.
    pub e: f64,
    /// Velocity error e_dot, rad/s.
    pub e_dot: f64,
    /// Filtered error s (eq. 10), rad/s.
    pub s: f64,
    /// u_i1 (eq. 18), N m.
    pub u1: f64,
    /// u_i2f (eq. 23), N m.
    pub u2f: f64,
    /// u_i2h (eq. 29), N m.
    pub u2h: f64,
    /// u_i3 applied (eq. 43 or 42), N m; 0 when the variant has no ADP term.
    pub u3: f64,
    /// Probing signal added, N m.
    pub probe: f64,
    /// Worst-case disturbance p_hat (eq. 43), rad/s^2.
    pub p_hat: f64,
    /// s_dot used by the critic, rad/s^2.
    pub s_dot: f64,
    /// HJI residual e_c (eq. 38) before this step's update.
    pub hji_residual: f64,
    /// Critic weights w_c after the update.
    pub critic_weights: [f64; NEURONS],
    /// u-action NN weights w_a after the update.
    pub actor_weights: [f64; NEURONS],
    /// p-action NN weights w_p after the update.
    pub disturbance_weights: [f64; NEURONS],
}

/// Everything that evolves: enough to resume a controller exactly (checkpoint/restore).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerState {
    /// `int_0^t Y s dt` of eq. (25), per regressor component.
    pub friction_integral: [f64; 4],
    /// `int_0^t eps_Us s dt` of eq. (30).
    pub coupling_u_integral: f64,
    /// `int_0^t eps_Vs s dt` of eq. (31).
    pub coupling_v_integral: f64,
    /// Critic weights w_c.
    pub critic_weights: [f64; NEURONS],
    /// u-action NN weights w_a.
    pub actor_weights: [f64; NEURONS],
    /// p-action NN weights w_p.
    pub disturbance_weights: [f64; NEURONS],
    /// Velocity estimator.
    pub velocity_estimator: VelocityEstimator,
    /// Previous s (finite-difference s_dot), rad/s.
    pub previous_s: f64,
    /// Whether `previous_s` is valid.
    pub has_previous_s: bool,
    /// Steps taken.
    pub steps: u64,
}

/// The controller of one joint module. See the module documentation.
#[derive(Clone, Debug)]
pub struct JointController {
    params: ControllerParams,
    variant: Variant,
    basis: Basis,
    friction: FrictionEstimate,
    input_gain: f64,
    state: ControllerState,
}

impl JointController {
    /// A controller at rest with the parameters' initial weights.
    pub fn new(params: ControllerParams, variant: Variant) -> JointController {
        let basis = match params.basis {
            BasisKind::EvenPolynomial => Basis::even_polynomial(params.basis_scale_rad_s),
            BasisKind::GaussianRbf => Basis::gaussian_rbf(params.rbf_centers_rad_s, params.rbf_width_rad_s),
        };
        let friction = FrictionEstimate {
            viscous: params.friction_viscous_nm_s_per_rad,
            coulomb: params.friction_coulomb_nm,
            stribeck: params.friction_stribeck_nm,
            shape: params.friction_stribeck_shape_s2_per_rad2,
        };
        let state = ControllerState { critic_weights: params.critic_initial_weights, ..Default::default() };
        JointController { input_gain: params.input_gain(), params, variant, basis, friction, state }
    }

    /// The parameters.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// The variant.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// The complete evolving state (a checkpoint).
    pub fn checkpoint(&self) -> ControllerState {
        self.state
    }

    /// Resumes from a checkpoint: the next step continues exactly as the checkpointed
    /// controller would have.
    pub fn restore(&mut self, state: &ControllerState) {
        self.state = *state;
    }

    /// Probing signal at `t`: `A sum_j sin(2 pi f_j t)` inside the window, else 0.
    #[inline]
    fn probing(p: &ControllerParams, t: f64) -> f64 {
        if p.probing_amplitude_nm == 0.0 || t < p.probing_start_s || t >= p.probing_end_s {
            return 0.0;
        }
        // A frequency of 0 contributes sin(0) = 0.
        p.probing_frequencies_hz.iter().map(|f| (std::f64::consts::TAU * f * t).sin()).sum::<f64>() * p.probing_amplitude_nm
    }

    /// One control step over `dt` seconds. See the module documentation for the order.
    pub fn step(&mut self, input: &LocalInput, dt: f64) -> ControlOutput {
        let p = self.params;
        let b = self.input_gain;
        let st = &mut self.state;
        let r = &input.reference;

        // 1. Velocity and errors (eq. 10).
        let x2 = if input.velocity_rad_s.is_finite() {
            // Keep the estimator warm so that a switch to estimation does not start cold.
            st.velocity_estimator.previous_position_rad = input.encoder_position_rad;
            st.velocity_estimator.started = true;
            st.velocity_estimator.velocity_rad_s = input.velocity_rad_s;
            input.velocity_rad_s
        } else {
            st.velocity_estimator.update(input.encoder_position_rad, dt, p.velocity_filter_hz)
        };
        let err = jtf::filtered_error(input.encoder_position_rad, x2, r.position_rad, r.velocity_rad_s, p.alpha_e_per_s);
        let s = err.s;
        let sign = match p.friction_sign {
            FrictionSign::Measured => jtf::sgn(x2),
            FrictionSign::Reference => jtf::sgn(r.velocity_rad_s),
        };

        // 2. u1 (eq. 18).
        let tau_s = if self.variant.uses_torque_feedback() { input.torque_sensor_nm } else { 0.0 };
        let u1 = jtf::model_compensation(
            x2,
            sign,
            r.acceleration_rad_s2,
            err.e_dot,
            tau_s,
            &self.friction,
            p.alpha_e_per_s,
            b,
            p.gear_ratio,
        );

        // 3. u2 (eqs. 23-32).
        let y = robust::regressor(x2, sign, &self.friction);
        let (u2f, u2h) = if self.variant.uses_robust() {
            let u_fu = robust::position_friction_term(s, p.rho_fp_nm, p.eps_fu_rad_s);
            let u_fc = robust::constant_friction_term(&y, s, &st.friction_integral, &p.eps_fc, p.eq25_reading);
            let u_fv = robust::variable_friction_term(&y, s, &p.rho_fv, &p.eps_fv);
            let u2f = robust::friction_robust(u_fu, &y, &u_fc, &u_fv);
            let u_hu = robust::coupling_term(s, st.coupling_u_integral, p.eps_us_gain, p.eps_us_weight, p.rho_uv_nm, p.eps_ub);
            let u_hv = robust::coupling_term(s, st.coupling_v_integral, p.eps_vs_gain, p.eps_vs_weight, p.rho_vv_nm, p.eps_vb);
            (p.robust_gain_scale * u2f, p.robust_gain_scale * (u_hu + u_hv))
        } else if self.variant == Variant::PdTorqueFeedback {
            (0.0, -p.pd_gain_nm_s_per_rad * s)
        } else {
            (0.0, 0.0)
        };
        let u2 = u2f + u2h;

        // 4. u3 and p_hat (eqs. 42, 43).
        let mut out = ControlOutput { velocity_rad_s: x2, e: err.e, e_dot: err.e_dot, s, u1, u2f, u2h, ..Default::default() };
        if self.variant.uses_adp() {
            let (sigma, grad_sigma) = self.basis.eval(s);
            let grad_j = critic::value_gradient(&grad_sigma, &st.critic_weights);
            let u3_critic = critic::critic_control(grad_j, b, p.r_weight);
            let p_hat = critic::worst_disturbance(grad_j, p.gamma_p);
            let u3 = match p.u3_source {
                U3Source::Critic => u3_critic,
                U3Source::Actor => critic::dot(&st.actor_weights, &sigma),
            };
            // 5. Learning (eqs. 38-40, 44, 45). The probing torque is applied with u3, so the
            // model's s_dot includes it (without it a probe would excite nothing the critic sees).
            let probe = Self::probing(&p, input.time_s);
            let s_dot = match p.s_dot_source {
                SDotSource::Model => b * (u2 + u3 + probe) + p_hat,
                SDotSource::FiniteDifference => {
                    if st.has_previous_s {
                        (s - st.previous_s) / dt
                    } else {
                        0.0
                    }
                }
            };
            let cost_u = match p.cost_input {
                CostInput::U3 => u3,
                CostInput::Total => u1 + u2 + u3,
            };
            let omega = critic::utility(s, cost_u, p_hat, p.q_weight, p.r_weight, p.gamma_p);
            let p_c: [f64; NEURONS] = std::array::from_fn(|k| grad_sigma[k] * s_dot);
            out.hji_residual = critic::critic_step(&mut st.critic_weights, &p_c, omega, p.critic_rate, dt);
            critic::actor_step(&mut st.actor_weights, &sigma, u3_critic, p.actor_rate, dt);
            critic::actor_step(&mut st.disturbance_weights, &sigma, p_hat, p.disturbance_rate, dt);
            out.u3 = u3;
            out.p_hat = p_hat;
            out.s_dot = s_dot;
            out.probe = probe;
        }
        out.critic_weights = st.critic_weights;
        out.actor_weights = st.actor_weights;
        out.disturbance_weights = st.disturbance_weights;

        // Integral states (eqs. 25, 30, 31), forward Euler.
        if self.variant.uses_robust() {
            for n in 0..4 {
                st.friction_integral[n] += y[n] * s * dt;
            }
            st.coupling_u_integral += p.eps_us_weight * s * dt;
            st.coupling_v_integral += p.eps_vs_weight * s * dt;
        }
        st.previous_s = s;
        st.has_previous_s = true;
        st.steps += 1;

        // 6. Eq. (46).
        out.torque_nm = u1 + u2 + out.u3 + out.probe;
        out
    }
}

/// The terms the paper's law (and every baseline) logs, in record order: the instantaneous
/// terms of the step, then the critic, u-action and p-action weights after it (held through
/// fallback).
pub const TERM_NAMES: [&str; 26] = [
    "e",
    "e_dot",
    "s",
    "u1",
    "u2f",
    "u2h",
    "u3",
    "probe",
    "p_hat",
    "s_dot",
    "hji_residual",
    "wc1",
    "wc2",
    "wc3",
    "wc4",
    "wc5",
    "wa1",
    "wa2",
    "wa3",
    "wa4",
    "wa5",
    "wp1",
    "wp2",
    "wp3",
    "wp4",
    "wp5",
];

/// How many of [`TERM_NAMES`] are instantaneous (the rest are the held weights).
const INSTANTANEOUS_TERMS: usize = 11;

/// The values of a checkpoint of [`JointController`] ([`Controller::checkpoint_into`]): the
/// friction integral (4), the two coupling integrals, the three weight vectors (15), the
/// estimator's position and velocity, `previous_s`, the step count, and the flags (estimator
/// started, `previous_s` valid) as 0/1.
pub const CHECKPOINT_LEN: usize = 4 + 2 + 3 * NEURONS + 3 + 1 + 2;

impl JointController {
    /// The declarations of [`TERM_NAMES`].
    pub fn term_declarations() -> Vec<TermDeclaration> {
        TERM_NAMES
            .iter()
            .enumerate()
            .map(|(k, n)| if k < INSTANTANEOUS_TERMS { TermDeclaration::instantaneous(n) } else { TermDeclaration::held(n) })
            .collect()
    }

    /// `out`'s first [`TERM_NAMES`]`.len()` entries from a step's output.
    pub fn write_terms(out: &ControlOutput, terms: &mut [f64]) {
        let instantaneous =
            [out.e, out.e_dot, out.s, out.u1, out.u2f, out.u2h, out.u3, out.probe, out.p_hat, out.s_dot, out.hji_residual];
        let weights = out.critic_weights.iter().chain(&out.actor_weights).chain(&out.disturbance_weights);
        for (t, v) in terms.iter_mut().zip(instantaneous.iter().chain(weights)) {
            *t = *v;
        }
    }
}

impl Controller for JointController {
    fn terms(&self) -> Vec<TermDeclaration> {
        JointController::term_declarations()
    }

    /// The checkpoint holds every integral, weight and the velocity estimator: a restored
    /// controller steps bit for bit as the checkpointed one
    /// (`checkpoint_at_500_restored_into_a_fresh_controller_continues_bit_for_bit`, joint-agent/tests/properties.rs).
    fn checkpoint_is_complete(&self) -> bool {
        true
    }

    fn step(&mut self, input: &LocalInput, terms: &mut [f64]) -> f64 {
        let out = JointController::step(self, input, input.dt_s);
        JointController::write_terms(&out, terms);
        out.torque_nm
    }

    fn checkpoint_into(&self, out: &mut [f64]) -> usize {
        let s = &self.state;
        let e = &s.velocity_estimator;
        let couplings = [s.coupling_u_integral, s.coupling_v_integral];
        let tail = [
            e.previous_position_rad,
            e.velocity_rad_s,
            s.previous_s,
            s.steps as f64,
            f64::from(u8::from(e.started)),
            f64::from(u8::from(s.has_previous_s)),
        ];
        let values = s
            .friction_integral
            .iter()
            .chain(&couplings)
            .chain(&s.critic_weights)
            .chain(&s.actor_weights)
            .chain(&s.disturbance_weights)
            .chain(&tail);
        let mut n = 0;
        for (o, v) in out.iter_mut().zip(values) {
            *o = *v;
            n += 1;
        }
        n
    }

    fn restore_from(&mut self, c: &[f64]) -> Result<(), RestoreError> {
        if c.len() != CHECKPOINT_LEN {
            return Err(RestoreError::Length { got: c.len(), expected: CHECKPOINT_LEN });
        }
        if let Some((index, &value)) = c.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(RestoreError::BadValue { index, value });
        }
        let flag = |k: usize| -> Result<bool, RestoreError> {
            if c[k] == 0.0 || c[k] == 1.0 { Ok(c[k] == 1.0) } else { Err(RestoreError::BadValue { index: k, value: c[k] }) }
        };
        let steps = c[CHECKPOINT_LEN - 3];
        if steps < 0.0 || steps.fract() != 0.0 {
            return Err(RestoreError::BadValue { index: CHECKPOINT_LEN - 3, value: steps });
        }
        let w = |at: usize| -> [f64; NEURONS] { std::array::from_fn(|k| c[at + k]) };
        let state = ControllerState {
            friction_integral: [c[0], c[1], c[2], c[3]],
            coupling_u_integral: c[4],
            coupling_v_integral: c[5],
            critic_weights: w(6),
            actor_weights: w(6 + NEURONS),
            disturbance_weights: w(6 + 2 * NEURONS),
            velocity_estimator: VelocityEstimator {
                previous_position_rad: c[6 + 3 * NEURONS],
                velocity_rad_s: c[7 + 3 * NEURONS],
                started: flag(CHECKPOINT_LEN - 2)?,
            },
            previous_s: c[8 + 3 * NEURONS],
            has_previous_s: flag(CHECKPOINT_LEN - 1)?,
            steps: steps as u64,
        };
        self.restore(&state);
        Ok(())
    }
}
