//! ROS34PW2, a linearly implicit Rosenbrock-W method (Rang & Angermann, BIT 45, 2005): four
//! stages, order 3, L-stable, stiffly accurate, and of order 3 for *any* approximation of the
//! Jacobian (the "W" property). It is the plant's default integrator
//! (`[plant] integrator = "ros34pw2"`).
//!
//! The plant's state is `x = (q, qd, z)` with `q' = qd`, `qd' = qdd(t, q, qd, z)` from forward
//! dynamics and `z' = a (y(t, q, qd) - z)` for the torque-sensor filters. Its stiffness has two
//! known sources, and the method is built around exactly those, frozen at the start of the step:
//!
//! - the regularised friction layer: `d qdd / d qd ~ -M^-1 D` with `D = diag(gamma_i f_i'(qd_i))`
//!   (rates near 6700 1/s for the paper's module, docs/physics.md);
//! - the sensor filters: `d z' / d z = -a` (`a = 2 pi f_c`, 1257 1/s at 200 Hz).
//!
//! So the Jacobian it uses is `J = [[0, I, 0], [0, -M0^-1 D, 0], [0, 0, -diag(a)]]`. Every other
//! term (gravity, inertia and Coriolis changes with `q` and `qd`, contact, the filters' input)
//! is treated explicitly, which the W property allows without loss of order. `W = I - gamma h J`
//! is block triangular: each stage solves `(M0 + gamma h D) k_qd = h M0 qdd_i - h D g_qd`
//! with one Cholesky factor per step, then `k_q` and `k_z` in closed form. Time-dependent terms
//! (friction variation, collision pulses) need no `f_t` term: a W-method treats `t` as a state
//! whose Jacobian column is zero.
//!
//! Stage form (Hairer & Wanner, Solving ODEs II, IV.7): with `W = I - gamma h J`,
//! `W k_i = h f(t + alpha_i h, x + sum_j alpha_ij k_j) + h J sum_j gamma_ij k_j`,
//! `x_{k+1} = x + sum_i b_i k_i`.

use nalgebra::DMatrix;

use crate::dynamics::{cholesky_factor_in_place, cholesky_substitute};

/// Diagonal of the stage matrix, `gamma`.
const GAMMA: f64 = 0.435_866_521_508_459;
/// `alpha_ij` (strictly lower triangular).
const ALPHA: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [0.871_733_043_016_918, 0.0, 0.0],
    [0.844_570_600_153_694_2, -0.112_990_642_364_841_85, 0.0],
    [0.0, 0.0, 1.0],
];
/// `gamma_ij` below the diagonal.
const GAMMA_LOWER: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [-0.871_733_043_016_918, 0.0, 0.0],
    [-0.903_380_570_130_440_8, 0.054_180_672_388_095_326, 0.0],
    [0.242_123_807_060_953_46, -1.223_250_583_904_514_7, 0.545_260_255_335_102_1],
];
/// Weights of the solution (equal to the last row of `alpha + gamma`: stiffly accurate).
const WEIGHTS: [f64; 4] = [0.242_123_807_060_953_46, -1.223_250_583_904_514_7, 1.545_260_255_335_102, 0.435_866_521_508_459];
/// Weights of the embedded second-order solution, for the error estimate.
const EMBEDDED_WEIGHTS: [f64; 4] = [0.378_109_031_458_193_7, -0.096_042_292_212_423_18, 0.5, 0.217_933_260_754_229_5];
const STAGES: usize = 4;

/// The linear part of the plant that the method treats implicitly, evaluated at the start of
/// the step.
#[derive(Clone, Copy, Debug)]
pub struct StiffPart<'a> {
    /// Joint-space mass matrix `M(q_k)` (symmetric positive definite).
    pub mass: &'a DMatrix<f64>,
    /// `D_i >= 0`: the slope of joint i's generalized friction torque with respect to `qd_i`,
    /// N m s/rad (link side).
    pub damping: &'a [f64],
    /// `a_j >= 0`: the rate of auxiliary state j's relaxation, `z_j' = a_j (... - z_j)`, 1/s.
    pub aux_rate: &'a [f64],
    /// With one auxiliary state per joint that filters joint j's transmitted torque
    /// `y_j = gamma_j (u_j - f_j(qd_j)) - A_j qdd_j` (motor torque less the rotor's inertial
    /// torque, `A_j` its armature): the armatures `A`. The filters' input then moves with the
    /// stiff velocity transient, `dy/dqd = -(I - A M^-1) D`, and the method treats that coupling
    /// implicitly too. Empty: the inputs are treated explicitly.
    pub aux_armature: &'a [f64],
}

/// ROS34PW2 with preallocated buffers: [`RosenbrockW::step`] does not allocate.
#[derive(Clone, Debug)]
pub struct RosenbrockW {
    w: DMatrix<f64>,
    q_stage: Vec<f64>,
    qd_stage: Vec<f64>,
    z_stage: Vec<f64>,
    qdd: Vec<f64>,
    zdot: Vec<f64>,
    g_qd: Vec<f64>,
    rhs: Vec<f64>,
    mass_factor: DMatrix<f64>,
    coupled: Vec<f64>,
    coupled_k: Vec<f64>,
    /// The step of the last attempt, s.
    h: f64,
    k_q: [Vec<f64>; STAGES],
    k_qd: [Vec<f64>; STAGES],
    k_z: [Vec<f64>; STAGES],
}

impl RosenbrockW {
    /// Buffers for an `n`-DOF state with `m` auxiliary states.
    pub fn with_aux(n: usize, m: usize) -> RosenbrockW {
        RosenbrockW {
            w: DMatrix::zeros(n, n),
            q_stage: vec![0.0; n],
            qd_stage: vec![0.0; n],
            z_stage: vec![0.0; m],
            qdd: vec![0.0; n],
            zdot: vec![0.0; m],
            g_qd: vec![0.0; n],
            rhs: vec![0.0; n],
            mass_factor: DMatrix::zeros(n, n),
            coupled: vec![0.0; n],
            coupled_k: vec![0.0; n],
            h: 0.0,
            k_q: std::array::from_fn(|_| vec![0.0; n]),
            k_qd: std::array::from_fn(|_| vec![0.0; n]),
            k_z: std::array::from_fn(|_| vec![0.0; m]),
        }
    }

    /// Advances `(q, qd, z)` by `h`: [`RosenbrockW::attempt`], then [`RosenbrockW::commit`].
    /// Returns `false`, leaving the state untouched, if `M0 + gamma h D` is not positive
    /// definite.
    #[allow(clippy::too_many_arguments)]
    pub fn step<F>(
        &mut self,
        t: f64,
        q: &mut [f64],
        qd: &mut [f64],
        z: &mut [f64],
        h: f64,
        stiff: StiffPart<'_>,
        first: Option<(&[f64], &[f64])>,
        f: F,
    ) -> bool
    where
        F: FnMut(f64, &[f64], &[f64], &[f64], &mut [f64], &mut [f64]),
    {
        if !self.attempt(t, q, qd, z, h, stiff, first, f) {
            return false;
        }
        self.commit(q, qd, z);
        true
    }

    /// Computes the four stages of a step of `h` from `(t, q, qd, z)` without changing the
    /// state. `f(t, q, qd, z, qdd_out, zdot_out)` evaluates the full right-hand side; `stiff`
    /// is its stiff linear part at the start; `first`, if given, is `f` already evaluated there
    /// (the first stage). Returns `false` if `M0 + gamma h D` is not positive definite.
    #[allow(clippy::too_many_arguments)]
    pub fn attempt<F>(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        z: &[f64],
        h: f64,
        stiff: StiffPart<'_>,
        first: Option<(&[f64], &[f64])>,
        mut f: F,
    ) -> bool
    where
        F: FnMut(f64, &[f64], &[f64], &[f64], &mut [f64], &mut [f64]),
    {
        let (n, m) = (q.len(), z.len());
        let gh = GAMMA * h;
        self.h = h;
        self.w.copy_from(stiff.mass);
        for i in 0..n {
            self.w[(i, i)] += gh * stiff.damping[i];
        }
        if !cholesky_factor_in_place(&mut self.w) {
            return false;
        }
        let coupled = !stiff.aux_armature.is_empty();
        if coupled {
            self.mass_factor.copy_from(stiff.mass);
            if !cholesky_factor_in_place(&mut self.mass_factor) {
                return false;
            }
        }
        for s in 0..STAGES {
            let alpha_s: f64 = ALPHA[s].iter().sum();
            for i in 0..n {
                let (mut qs, mut vs, mut g) = (q[i], qd[i], 0.0);
                for j in 0..s {
                    qs += ALPHA[s][j] * self.k_q[j][i];
                    vs += ALPHA[s][j] * self.k_qd[j][i];
                    g += GAMMA_LOWER[s][j] * self.k_qd[j][i];
                }
                self.q_stage[i] = qs;
                self.qd_stage[i] = vs;
                self.g_qd[i] = g;
            }
            for i in 0..m {
                let mut zs = z[i];
                for j in 0..s {
                    zs += ALPHA[s][j] * self.k_z[j][i];
                }
                self.z_stage[i] = zs;
            }
            match first {
                Some((qdd0, zdot0)) if s == 0 => {
                    self.qdd.copy_from_slice(qdd0);
                    self.zdot.copy_from_slice(zdot0);
                }
                _ => f(t + alpha_s * h, &self.q_stage, &self.qd_stage, &self.z_stage, &mut self.qdd, &mut self.zdot),
            }
            // Velocities: (M0 + gamma h D) k_qd = h M0 qdd - h D g_qd.
            for r in 0..n {
                let mut mq = 0.0;
                for c in 0..n {
                    mq += stiff.mass[(r, c)] * self.qdd[c];
                }
                self.rhs[r] = h * (mq - stiff.damping[r] * self.g_qd[r]);
            }
            cholesky_substitute(&self.w, &mut self.rhs);
            self.k_qd[s].copy_from_slice(&self.rhs);
            // Positions: k_q = h (qd_stage + g_qd) + gamma h k_qd.
            for i in 0..n {
                self.k_q[s][i] = h * (self.qd_stage[i] + self.g_qd[i]) + gh * self.k_qd[s][i];
            }
            // Auxiliary states: (1 + gamma h a) k_z = h zdot - h a g_z (+ h a T g_qd + gamma h
            // a T k_qd with the coupling T = -(I - A M0^-1) D).
            if coupled {
                self.apply_coupling(stiff, s);
            }
            for i in 0..m {
                let mut g = 0.0;
                for j in 0..s {
                    g += GAMMA_LOWER[s][j] * self.k_z[j][i];
                }
                let a = stiff.aux_rate[i];
                let input = if coupled { a * (h * self.coupled[i] + gh * self.coupled_k[i]) } else { 0.0 };
                self.k_z[s][i] = (h * (self.zdot[i] - a * g) + input) / (1.0 + gh * a);
            }
        }
        true
    }

    /// `T g_qd` into `coupled` and `T k_qd[s]` into `coupled_k`, `T = -(I - A M0^-1) D`.
    fn apply_coupling(&mut self, stiff: StiffPart<'_>, s: usize) {
        let n = self.g_qd.len();
        for (out, x) in [(&mut self.coupled, &self.g_qd), (&mut self.coupled_k, &self.k_qd[s])] {
            for i in 0..n {
                out[i] = stiff.damping[i] * x[i];
            }
            self.rhs.copy_from_slice(out);
            cholesky_substitute(&self.mass_factor, &mut self.rhs);
            for i in 0..n {
                out[i] = -(out[i] - stiff.aux_armature[i] * self.rhs[i]);
            }
        }
    }

    /// The largest scaled local error of the last [`RosenbrockW::attempt`],
    /// `max |e| / tolerance` over the components (`<= 1`: within tolerance). `e` is the
    /// difference between the third-order solution and its embedded second-order one, filtered
    /// through `W^-1` (Shampine's filtered estimate, as RODAS and RADAU5 use it): the raw
    /// difference overstates the error of stiff components, whose transients the L-stable
    /// method damps, and would shorten the steps for nothing. The filtered difference still
    /// estimates the second-order solution's error, so it bounds the propagated third-order
    /// one's from above where the solution is smooth.
    pub fn scaled_error(&mut self, stiff: StiffPart<'_>, tolerance: Tolerance) -> f64 {
        let n = self.g_qd.len();
        let m = self.k_z[0].len();
        let difference =
            |k: &[Vec<f64>; STAGES], i: usize| (0..STAGES).map(|s| (WEIGHTS[s] - EMBEDDED_WEIGHTS[s]) * k[s][i]).sum::<f64>();
        let gh = GAMMA * self.h;
        // Velocities: (M0 + gamma h D) e_qd = M0 d_qd.
        for r in 0..n {
            self.g_qd[r] = difference(&self.k_qd, r);
        }
        for r in 0..n {
            self.rhs[r] = (0..n).map(|c| stiff.mass[(r, c)] * self.g_qd[c]).sum();
        }
        cholesky_substitute(&self.w, &mut self.rhs);
        let mut worst: f64 = 0.0;
        let mut take = |e: f64, tol: f64| {
            let scaled = (e / tol).abs();
            // NaN counts as the largest error.
            worst = if scaled.is_nan() { f64::INFINITY } else { worst.max(scaled) };
        };
        for i in 0..n {
            take(self.rhs[i], tolerance.qd_rad_s);
            take(difference(&self.k_q, i) + gh * self.rhs[i], tolerance.q_rad);
        }
        let coupled = !stiff.aux_armature.is_empty();
        if coupled {
            // T e_qd, T = -(I - A M0^-1) D.
            for i in 0..n {
                self.coupled[i] = stiff.damping[i] * self.rhs[i];
            }
            self.coupled_k.copy_from_slice(&self.coupled);
            cholesky_substitute(&self.mass_factor, &mut self.coupled_k);
            for i in 0..n {
                self.coupled[i] = -(self.coupled[i] - stiff.aux_armature[i] * self.coupled_k[i]);
            }
        }
        for i in 0..m {
            let a = stiff.aux_rate[i];
            let input = if coupled { gh * a * self.coupled[i] } else { 0.0 };
            take((difference(&self.k_z, i) + input) / (1.0 + gh * a), tolerance.aux);
        }
        worst
    }

    /// Applies the last [`RosenbrockW::attempt`] to the state it started from.
    pub fn commit(&self, q: &mut [f64], qd: &mut [f64], z: &mut [f64]) {
        for s in 0..STAGES {
            let b = WEIGHTS[s];
            for i in 0..q.len() {
                q[i] += b * self.k_q[s][i];
                qd[i] += b * self.k_qd[s][i];
            }
            for i in 0..z.len() {
                z[i] += b * self.k_z[s][i];
            }
        }
    }
}

/// Absolute local-error tolerances of one step, per kind of state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// Joint positions, rad.
    pub q_rad: f64,
    /// Joint velocities, rad/s.
    pub qd_rad_s: f64,
    /// Auxiliary states (sensor filters), their unit (N m).
    pub aux: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integrates `(q, qd, z)` over `[0, 1]` in `steps` steps of the pendulum
    /// `qdd = -sin q - c qd` with a first-order lag `z' = a (qd - z)`, using `damping` and
    /// `mass` as the method's stiff part (exact or not: the order must not care).
    fn pendulum(steps: usize, c: f64, a: f64, damping_used: f64, aux_used: f64) -> [f64; 3] {
        let mass = DMatrix::from_element(1, 1, 1.0);
        let mut rw = RosenbrockW::with_aux(1, 1);
        let (mut q, mut qd, mut z) = ([1.0], [0.0], [0.0]);
        let h = 1.0 / steps as f64;
        for k in 0..steps {
            let stiff = StiffPart { mass: &mass, damping: &[damping_used], aux_rate: &[aux_used], aux_armature: &[] };
            let ok = rw.step(k as f64 * h, &mut q, &mut qd, &mut z, h, stiff, None, |_, q, qd, z, qdd, zd| {
                qdd[0] = -q[0].sin() - c * qd[0];
                zd[0] = a * (qd[0] - z[0]);
            });
            assert!(ok);
        }
        [q[0], qd[0], z[0]]
    }

    fn error(a: [f64; 3], b: [f64; 3]) -> f64 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn third_order_with_the_exact_jacobian() {
        let exact = pendulum(4096, 0.5, 3.0, 0.5, 3.0);
        let (e1, e2) = (error(pendulum(32, 0.5, 3.0, 0.5, 3.0), exact), error(pendulum(64, 0.5, 3.0, 0.5, 3.0), exact));
        let order = (e1 / e2).log2();
        assert!((order - 3.0).abs() < 0.35, "observed order {order} ({e1:.2e}, {e2:.2e})");
    }

    #[test]
    fn third_order_with_a_wrong_jacobian_the_w_property() {
        // J = 0 (the explicit limit) and J ten times too stiff: still order 3.
        for (d, a) in [(0.0, 0.0), (5.0, 30.0)] {
            let exact = pendulum(4096, 0.5, 3.0, 0.5, 3.0);
            let (e1, e2) = (error(pendulum(128, 0.5, 3.0, d, a), exact), error(pendulum(256, 0.5, 3.0, d, a), exact));
            let order = (e1 / e2).log2();
            assert!((order - 3.0).abs() < 0.3, "J = ({d}, {a}): observed order {order} ({e1:.2e}, {e2:.2e})");
        }
    }

    #[test]
    fn a_stiff_damper_and_filter_are_stable_and_accurate_far_beyond_explicit_limits() {
        // qdd = -c (qd - 1) with c h = 100 (RK4 diverges beyond 2.8): qd relaxes to 1 and stays
        // there; z follows q with a h = 50. L-stability: the transient shrinks each step, with
        // no overshoot beyond 10 % on the first.
        let (c, a, h) = (1e5, 5e4, 1e-3);
        let mass = DMatrix::from_element(1, 1, 1.0);
        let mut rw = RosenbrockW::with_aux(1, 1);
        let (mut q, mut qd, mut z) = ([0.0], [0.0], [0.0]);
        for k in 0..20 {
            let stiff = StiffPart { mass: &mass, damping: &[c], aux_rate: &[a], aux_armature: &[] };
            rw.step(k as f64 * h, &mut q, &mut qd, &mut z, h, stiff, None, |_, q, qd, z, qdd, zd| {
                qdd[0] = -c * (qd[0] - 1.0);
                zd[0] = a * (q[0] - z[0]);
            });
            if k == 0 {
                assert!(qd[0] > 0.9 && qd[0] < 1.1, "step {k}: qd {}", qd[0]);
            }
        }
        // q = t - (1 - exp(-c t)) / c exactly; z lags the ramp q by 1 / a.
        let t = 20.0 * h;
        assert!((qd[0] - 1.0).abs() < 1e-12, "qd {}", qd[0]);
        assert!((q[0] - (t - 1.0 / c)).abs() < 1e-8, "q {} vs {}", q[0], t - 1.0 / c);
        assert!((z[0] - (q[0] - 1.0 / a)).abs() < 1e-8, "z {} vs {}", z[0], q[0] - 1.0 / a);
    }

    #[test]
    fn coupled_mass_matrix_is_solved_not_diagonalised() {
        // Two joints coupled through M, each with a stiff damper: M qdd = -D qd. The exact
        // solution decays; with D from the same matrix the step is exact for the linear
        // part up to the method's stability function, which for large h D/M is near 0.
        let mass = DMatrix::from_row_slice(2, 2, &[2.0, 0.9, 0.9, 1.0]);
        let damping = [4e6, 1e6];
        let mut rw = RosenbrockW::with_aux(2, 0);
        let (mut q, mut qd) = ([0.0, 0.0], [1.0, -1.0]);
        let m_inv = mass.clone().try_inverse().unwrap();
        for k in 0..5 {
            let stiff = StiffPart { mass: &mass, damping: &damping, aux_rate: &[], aux_armature: &[] };
            rw.step(k as f64 * 1e-3, &mut q, &mut qd, &mut [], 1e-3, stiff, None, |_, _, qd, _, qdd, _| {
                let v = nalgebra::DVector::from_row_slice(&[-damping[0] * qd[0], -damping[1] * qd[1]]);
                let a = &m_inv * v;
                qdd.copy_from_slice(a.as_slice());
            });
        }
        assert!(qd[0].abs() < 1e-6 && qd[1].abs() < 1e-6, "{qd:?}");
    }

    #[test]
    fn an_indefinite_stage_matrix_is_reported_and_the_state_kept() {
        let mass = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let mut rw = RosenbrockW::with_aux(2, 0);
        let (mut q, mut qd) = ([0.5, 0.25], [1.0, 2.0]);
        let stiff = StiffPart { mass: &mass, damping: &[0.0, 0.0], aux_rate: &[], aux_armature: &[] };
        assert!(!rw.step(0.0, &mut q, &mut qd, &mut [], 1e-3, stiff, None, |_, _, _, _, a, _| a.fill(0.0)));
        assert_eq!((q, qd), ([0.5, 0.25], [1.0, 2.0]));
    }
}
