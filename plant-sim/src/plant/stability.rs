//! The friction layer's stability over the whole run, not only at the initial pose.
//!
//! [`crate::Plant::new`] refuses an explicit integrator whose step `h = T / substeps` makes the
//! regularised friction unstable at the initial pose: the in-layer linearisation
//! `qdd = -M(q)^-1 D qd` has rate `lambda_max(D^1/2 M(q)^-1 D^1/2)`, and RK4 is stable for
//! `rate * h <= 2` (docs/physics.md). `M(q)` changes as the arm moves, so the rate does too: the
//! plant evaluates it again every [`CHECK_EVERY_TICKS`] ticks at the pose the run has reached,
//! with a [`Dynamics`] of its own (the integration's state and caches are not touched) and
//! without allocating, and reports the largest `rate * h` met and its tick in
//! `summary.json`'s `physics.friction_layer`.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::dynamics::{Dynamics, cholesky_factor_in_place, cholesky_substitute};

/// Ticks between two evaluations of the rate.
pub const CHECK_EVERY_TICKS: u64 = 100;
/// The largest `rate * h` at which RK4 is stable on the layer's linearisation.
pub const RK4_STABLE_RATE_STEP: f64 = 2.0;
/// Power iterations per evaluation (the matrix is symmetric positive definite).
const POWER_ITERATIONS: usize = 200;

/// What the run met (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FrictionLayerStability {
    /// Evaluations made (every [`CHECK_EVERY_TICKS`] ticks, and at the start).
    pub checks: u64,
    /// `rate * h` at the initial pose.
    pub initial_rate_step: f64,
    /// The largest `rate * h` met.
    pub max_rate_step: f64,
    /// The tick of the largest.
    pub max_at_tick: u64,
    /// Whether the explicit integrator (`rk4`, `rk4_adaptive`) stayed within
    /// [`RK4_STABLE_RATE_STEP`] at every evaluation (always true for `ros34pw2`, whose stiff
    /// part is implicit).
    pub stable: bool,
}

/// Evaluates the rate along the run (see the module docs).
#[derive(Clone, Debug)]
pub(crate) struct LayerStabilityMonitor {
    dynamics: Dynamics,
    /// `sqrt(gamma_i f_i'(0))` per joint.
    d_sqrt: Vec<f64>,
    step_s: f64,
    explicit: bool,
    factor: DMatrix<f64>,
    scaled: DMatrix<f64>,
    column: Vec<f64>,
    v: Vec<f64>,
    w: Vec<f64>,
    report: FrictionLayerStability,
}

impl LayerStabilityMonitor {
    /// A monitor for a plant with this dynamics, per-joint `sqrt(gamma_i f_i'(0))`, step `h`
    /// and integrator kind; evaluates the initial pose `q0`.
    pub(crate) fn new(dynamics: Dynamics, d_sqrt: Vec<f64>, step_s: f64, explicit: bool, q0: &[f64]) -> Self {
        let n = d_sqrt.len();
        let mut m = LayerStabilityMonitor {
            dynamics,
            d_sqrt,
            step_s,
            explicit,
            factor: DMatrix::zeros(n, n),
            scaled: DMatrix::zeros(n, n),
            column: vec![0.0; n],
            v: vec![0.0; n],
            w: vec![0.0; n],
            report: FrictionLayerStability { stable: true, ..Default::default() },
        };
        let rate_step = m.rate(q0) * step_s;
        m.report.initial_rate_step = rate_step;
        m.record(0, rate_step);
        m
    }

    /// Evaluates at `tick` if it is a check tick.
    #[inline]
    pub(crate) fn after_tick(&mut self, tick: u64, q: &[f64]) {
        if tick.is_multiple_of(CHECK_EVERY_TICKS) {
            let rate_step = self.rate(q) * self.step_s;
            self.record(tick, rate_step);
        }
    }

    fn record(&mut self, tick: u64, rate_step: f64) {
        let r = &mut self.report;
        r.checks += 1;
        if rate_step > r.max_rate_step || r.checks == 1 {
            r.max_rate_step = rate_step;
            r.max_at_tick = tick;
        }
        // A NaN rate (M(q) not positive definite) counts as unstable.
        if self.explicit && (rate_step.is_nan() || rate_step > RK4_STABLE_RATE_STEP) {
            r.stable = false;
        }
    }

    /// The report so far.
    pub(crate) fn report(&self) -> FrictionLayerStability {
        self.report
    }

    /// `lambda_max(D^1/2 M(q)^-1 D^1/2)`, 1/s (NaN when `M(q)` is not positive definite).
    fn rate(&mut self, q: &[f64]) -> f64 {
        let n = self.d_sqrt.len();
        self.factor.copy_from(self.dynamics.mass_matrix(q));
        if !cholesky_factor_in_place(&mut self.factor) {
            return f64::NAN;
        }
        // S = D^1/2 M^-1 D^1/2, column by column.
        for c in 0..n {
            self.column.fill(0.0);
            self.column[c] = self.d_sqrt[c];
            cholesky_substitute(&self.factor, &mut self.column);
            for r in 0..n {
                self.scaled[(r, c)] = self.d_sqrt[r] * self.column[r];
            }
        }
        // Power iteration from a fixed start: deterministic, allocation-free.
        self.v.fill(1.0 / (n as f64).sqrt());
        let mut lambda = 0.0;
        for _ in 0..POWER_ITERATIONS {
            for r in 0..n {
                self.w[r] = (0..n).map(|c| self.scaled[(r, c)] * self.v[c]).sum();
            }
            lambda = self.v.iter().zip(&self.w).map(|(a, b)| a * b).sum();
            let norm = self.w.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm == 0.0 || !norm.is_finite() {
                return if norm == 0.0 { 0.0 } else { f64::NAN };
            }
            for (v, w) in self.v.iter_mut().zip(&self.w) {
                *v = w / norm;
            }
        }
        lambda
    }
}
