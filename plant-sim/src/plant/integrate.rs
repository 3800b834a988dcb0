//! The plant's integration drivers over one control period: RK4 at fixed substeps, RK4 with
//! substeps where the friction layer needs them, and ROS34PW2 with its error control
//! (docs/physics.md, "Integrator").

use super::Plant;
use crate::physics::integrator::StiffPart;

/// rk4_adaptive's a-posteriori guard: a tick taken with fewer than all substeps is redone with
/// all of them when a joint's velocity, at the end of any substep, changed sign or came within
/// this many regularisation velocities of zero (the friction layer's steep part is within
/// about one).
pub const LAYER_GUARD_REGULARIZATIONS: f64 = 2.0;

impl Plant {
    /// `substeps` equal RK4 steps over the tick from `(t0, x_k)`, whose derivatives are in the
    /// scratch buffers; with `relaxing_filters` the sensor filters by exponential quadrature
    /// ([`Rk4::step_with_relaxing_aux`]) instead of as RK4 states.
    ///
    /// [`Rk4::step_with_relaxing_aux`]: crate::physics::integrator::Rk4::step_with_relaxing_aux
    pub(super) fn integrate_rk4(&mut self, t0: f64, substeps: u32, relaxing_filters: bool) {
        self.integrate_rk4_watching(t0, substeps, relaxing_filters, false);
    }

    /// [`Plant::integrate_rk4`]; with `watch`, returns whether every joint's velocity stayed
    /// clear of the friction layer at the end of every substep (same sign as at the tick's
    /// start, and beyond [`LAYER_GUARD_REGULARIZATIONS`] regularisation velocities of zero).
    fn integrate_rk4_watching(&mut self, t0: f64, substeps: u32, relaxing_filters: bool, watch: bool) -> bool {
        let h = self.period / substeps as f64;
        self.steps += substeps as u64;
        let mut clear = true;
        for s in 0..substeps {
            let t = t0 + s as f64 * h;
            let (physics, cmd) = (&mut self.physics, &self.cmd);
            let f = |t, q: &[f64], qd: &[f64], z: &[f64], qdd: &mut [f64], zdot: &mut [f64]| {
                physics.derivatives(t, q, qd, z, cmd, qdd, zdot)
            };
            let first = (s == 0).then_some((self.qdd_scratch.as_slice(), self.zdot_scratch.as_slice()));
            let (q, qd, z) = (&mut self.q, &mut self.qd, &mut self.filtered);
            match (relaxing_filters, first) {
                (true, _) => self.rk4.step_with_relaxing_aux(t, q, qd, z, h, first, &self.filter_rate, f),
                (false, Some((qdd0, zdot0))) => self.rk4.step_with_aux_first_stage(t, q, qd, z, h, qdd0, zdot0, f),
                (false, None) => self.rk4.step_with_aux(t, q, qd, z, h, f),
            }
            if watch {
                for i in 0..self.qd.len() {
                    // A joint without a friction layer has no layer to come near.
                    let friction = &self.physics.friction[i];
                    if friction.max_slope_nm_s_per_rad() <= 0.0 {
                        continue;
                    }
                    let guard = LAYER_GUARD_REGULARIZATIONS * friction.regularization_velocity_rad_s;
                    let v = self.qd[i];
                    if v.abs() < guard || v.signum() != self.start_qd[i].signum() {
                        clear = false;
                    }
                }
            }
        }
        clear
    }

    /// `rk4_adaptive` over the tick starting at `t0` (docs/physics.md, "Integrator"):
    /// `contact_substeps` (`[plant] contact_substeps`, default 80) while an obstacle
    /// is touched or within reach
    /// ([`Physics::contact_possible`](super::rhs::Physics::contact_possible)), else
    /// [`Plant::layer_substeps`]; a tick taken with fewer than all `substeps` is redone from
    /// its start with all of them when its own result shows a joint near the friction layer
    /// ([`LAYER_GUARD_REGULARIZATIONS`]). The redone attempt's steps count as rejected. Every
    /// decision depends on the tick's own computation: deterministic.
    pub(super) fn integrate_rk4_adaptive(&mut self, t0: f64) {
        if self.physics.contact_possible(&self.qd, self.period) {
            self.integrate_rk4(t0, self.contact_substeps, true);
            return;
        }
        let all = self.substeps;
        let n = self.layer_substeps(t0);
        if n == all {
            self.integrate_rk4(t0, all, true);
            return;
        }
        self.start_q.copy_from_slice(&self.q);
        self.start_qd.copy_from_slice(&self.qd);
        self.start_z.copy_from_slice(&self.filtered);
        if self.integrate_rk4_watching(t0, n, true, true) {
            return;
        }
        self.q.copy_from_slice(&self.start_q);
        self.qd.copy_from_slice(&self.start_qd);
        self.filtered.copy_from_slice(&self.start_z);
        self.steps -= n as u64;
        self.rejected_steps += n as u64;
        self.integrate_rk4(t0, all, true);
    }

    /// `rk4_adaptive`'s substeps for the tick starting at `t0`: `ceil(substeps * min(1, 2 s))`
    /// (at least one), `s` the largest fraction over the joints of the friction layer's peak
    /// slope that the joint's slope can reach during the tick (its bound over
    /// `qd_i +- 2 |qdd_i| h`, as for ROS34PW2). A substep's stiffness product
    /// `h_sub gamma_i f_i'` is therefore at most half the one RK4 at `substeps` has at the
    /// layer's peak (which the plant checked at the start); a tick that can reach half the
    /// peak slope takes all `substeps`. The sensor filters are integrated by exponential
    /// quadrature, so their rate does not limit the substep. The count depends on the state
    /// at the tick's start only: deterministic.
    pub(super) fn layer_substeps(&self, t0: f64) -> u32 {
        let mut fraction: f64 = 0.0;
        for i in 0..self.q.len() {
            let reach = 2.0 * self.qdd_scratch[i].abs() * self.period;
            let friction = &self.physics.friction[i];
            let peak = friction.max_slope_nm_s_per_rad();
            if peak > 0.0 {
                let slope = friction.slope_bound_nm_s_per_rad(self.qd[i] - reach, self.qd[i] + reach, t0);
                fraction = fraction.max(slope / peak);
            }
        }
        ((self.substeps as f64 * (2.0 * fraction).min(1.0)).ceil() as u32).clamp(1, self.substeps)
    }

    /// ROS34PW2 from `(t0, x_k)` to the next tick, whose derivatives at the start are in the
    /// scratch buffers: steps of at most `period / substeps`, each accepted when its embedded
    /// error estimate is within the plant's tolerance, else retried shorter (standard
    /// controller, factor `0.9 err^(-1/3)` within [0.2, 4]; a step at the shortest length,
    /// `period / 4096`, is accepted as it is).
    ///
    /// The stiff part of each step is frozen at its start: `M(q)`; per joint the largest
    /// friction slope `gamma_i f_i'` over the velocities the step can reach
    /// (`qd_i +- 2 |qdd_i| h`), so that a joint entering the friction layer during the step is
    /// already treated implicitly; the sensor filters' rates; and the filters' coupling to the
    /// velocity transient through the rotor armatures. Every decision depends on the state at
    /// the tick's start only: deterministic.
    pub(super) fn integrate_rosenbrock(&mut self, t0: f64) {
        let end = t0 + self.period;
        let h_max = self.period / self.substeps as f64;
        let h_min = self.period / 4096.0;
        let mut t = t0;
        let mut h = self.next_step_s.clamp(h_min, h_max);
        self.mass_start.copy_from(self.physics.dynamics.mass_matrix(&self.q));
        loop {
            let remaining = end - t;
            // Take the rest of the tick when it is within a hair of the step.
            let last = remaining <= h * (1.0 + 1e-9);
            let h_try = if last { remaining } else { h };
            for i in 0..self.q.len() {
                let reach = 2.0 * self.qdd_scratch[i].abs() * h_try;
                let slope = self.physics.friction[i].slope_bound_nm_s_per_rad(self.qd[i] - reach, self.qd[i] + reach, t);
                self.damping_start[i] = self.physics.gear[i] * slope;
            }
            let stiff = StiffPart {
                mass: &self.mass_start,
                damping: &self.damping_start,
                aux_rate: &self.filter_rate,
                aux_armature: &self.armature,
            };
            let (physics, cmd) = (&mut self.physics, &self.cmd);
            let definite = self.rosenbrock.attempt(
                t,
                &self.q,
                &self.qd,
                &self.filtered,
                h_try,
                stiff,
                Some((&self.qdd_scratch, &self.zdot_scratch)),
                |t, q: &[f64], qd: &[f64], z: &[f64], qdd: &mut [f64], zdot: &mut [f64]| {
                    physics.derivatives(t, q, qd, z, cmd, qdd, zdot)
                },
            );
            if !definite {
                // M(q) lost positive definiteness (check_mass_matrix holds it at the start):
                // the state has no dynamics, as an explicit solve would show with NaN.
                self.q.fill(f64::NAN);
                self.qd.fill(f64::NAN);
                return;
            }
            let err = self.rosenbrock.scaled_error(stiff, self.tolerance);
            let factor = |lo: f64, hi: f64| if err > 0.0 { (0.9 * err.powf(-1.0 / 3.0)).clamp(lo, hi) } else { hi };
            if err <= 1.0 || h_try <= h_min {
                self.rosenbrock.commit(&mut self.q, &mut self.qd, &mut self.filtered);
                self.steps += 1;
                // A last step cut short to end the tick keeps the proposal of the one before.
                let proposal = (h_try * factor(0.2, 4.0)).clamp(h_min, h_max);
                if last {
                    if h_try >= h * (1.0 - 1e-9) {
                        self.next_step_s = proposal;
                    } else {
                        self.next_step_s = h;
                    }
                    return;
                }
                t += h_try;
                h = proposal;
                let (physics, cmd) = (&mut self.physics, &self.cmd);
                physics.derivatives(t, &self.q, &self.qd, &self.filtered, cmd, &mut self.qdd_scratch, &mut self.zdot_scratch);
                self.mass_start.copy_from(self.physics.dynamics.mass_matrix(&self.q));
            } else {
                self.rejected_steps += 1;
                h = (h_try * factor(0.2, 0.9)).max(h_min);
            }
        }
    }
}
