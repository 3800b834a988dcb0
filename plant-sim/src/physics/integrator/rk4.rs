//! Classic fourth-order Runge-Kutta on the state `x = (q, qd, z)`, where `z` are auxiliary
//! first-order states integrated along with the mechanics (the torque-sensor filters). The
//! reference integrator (`[plant] integrator = "rk4"`).

/// RK4 with preallocated stage buffers: [`Rk4::step`] does not allocate.
#[derive(Clone, Debug)]
pub struct Rk4 {
    q_stage: Vec<f64>,
    qd_stage: Vec<f64>,
    z_stage: Vec<f64>,
    k_q: [Vec<f64>; 4],
    k_qd: [Vec<f64>; 4],
    k_z: [Vec<f64>; 4],
    /// Exponential quadrature of linearly relaxing auxiliary states
    /// ([`Rk4::step_with_relaxing_aux`]): the step length these weights are for, and per state
    /// `exp(-a h)` and the weights of the input at the start, the middle and the end.
    relax_h: f64,
    relax_decay: Vec<f64>,
    relax_weights: Vec<[f64; 3]>,
}

const NODES: [f64; 4] = [0.0, 0.5, 0.5, 1.0];

impl Rk4 {
    /// Buffers for an `n`-DOF state with `m` auxiliary states.
    pub fn with_aux(n: usize, m: usize) -> Rk4 {
        Rk4 {
            q_stage: vec![0.0; n],
            qd_stage: vec![0.0; n],
            z_stage: vec![0.0; m],
            k_q: std::array::from_fn(|_| vec![0.0; n]),
            k_qd: std::array::from_fn(|_| vec![0.0; n]),
            k_z: std::array::from_fn(|_| vec![0.0; m]),
            relax_h: f64::NAN,
            relax_decay: vec![1.0; m],
            relax_weights: vec![[0.0; 3]; m],
        }
    }

    /// Buffers for an `n`-DOF state.
    pub fn new(n: usize) -> Rk4 {
        Rk4::with_aux(n, 0)
    }

    /// Advances `(q, qd)` by `dt` with `qdd = accel(t, q, qd)` written into the last argument:
    /// `x_{k+1} = x_k + dt/6 (k1 + 2 k2 + 2 k3 + k4)`. Revolute joints: q lives in R^n.
    pub fn step<F>(&mut self, t: f64, q: &mut [f64], qd: &mut [f64], dt: f64, mut accel: F)
    where
        F: FnMut(f64, &[f64], &[f64], &mut [f64]),
    {
        self.step_with_aux(t, q, qd, &mut [], dt, |t, q, qd, _, qdd, _| accel(t, q, qd, qdd));
    }

    /// As [`Rk4::step`], with auxiliary states `z`: `f(t, q, qd, z, qdd_out, zdot_out)`.
    pub fn step_with_aux<F>(&mut self, t: f64, q: &mut [f64], qd: &mut [f64], z: &mut [f64], dt: f64, f: F)
    where
        F: FnMut(f64, &[f64], &[f64], &[f64], &mut [f64], &mut [f64]),
    {
        self.step_impl(t, q, qd, z, dt, None, None, f)
    }

    /// As [`Rk4::step_with_aux`] with the first stage's derivatives already evaluated at
    /// `(t, q, qd, z)` by the caller (who needed them anyway).
    pub fn step_with_aux_first_stage<F>(
        &mut self,
        t: f64,
        q: &mut [f64],
        qd: &mut [f64],
        z: &mut [f64],
        dt: f64,
        qdd0: &[f64],
        zdot0: &[f64],
        f: F,
    ) where
        F: FnMut(f64, &[f64], &[f64], &[f64], &mut [f64], &mut [f64]),
    {
        self.step_impl(t, q, qd, z, dt, Some((qdd0, zdot0)), None, f)
    }

    /// As [`Rk4::step_with_aux`] (or, with `first`, [`Rk4::step_with_aux_first_stage`]) for
    /// auxiliary states that relax linearly towards an input that does not depend on them,
    /// `z_j' = a_j (y_j(t, q, qd) - z_j)` with constant rates `a_j >= 0` (`aux_rate`; the
    /// torque-sensor filters). `(q, qd)` are advanced exactly as by classic RK4; the filters
    /// are integrated exactly for an input that is quadratic over the step,
    /// `z_{k+1} = e^{-a dt} z_k + int_0^dt a e^{-a (dt - s)} p(s) ds`, with `p` through RK4's
    /// stage inputs `y_1` (start), `(y_2 + y_3) / 2` (middle) and `y_4` (end). Unlike classic
    /// RK4 on `z`, the error does not grow with `a dt`, so the filters' rate does not limit
    /// the step. A state with `a_j = 0` is left unchanged.
    #[allow(clippy::too_many_arguments)]
    pub fn step_with_relaxing_aux<F>(
        &mut self,
        t: f64,
        q: &mut [f64],
        qd: &mut [f64],
        z: &mut [f64],
        dt: f64,
        first: Option<(&[f64], &[f64])>,
        aux_rate: &[f64],
        f: F,
    ) where
        F: FnMut(f64, &[f64], &[f64], &[f64], &mut [f64], &mut [f64]),
    {
        if self.relax_h != dt {
            self.relax_h = dt;
            for (j, &a) in aux_rate.iter().enumerate() {
                self.relax_decay[j] = (-a * dt).exp();
                self.relax_weights[j] = relaxation_weights(a * dt);
            }
        }
        self.step_impl(t, q, qd, z, dt, first, Some(aux_rate), f)
    }

    fn step_impl<F>(
        &mut self,
        t: f64,
        q: &mut [f64],
        qd: &mut [f64],
        z: &mut [f64],
        dt: f64,
        first: Option<(&[f64], &[f64])>,
        relaxing: Option<&[f64]>,
        mut f: F,
    ) where
        F: FnMut(f64, &[f64], &[f64], &[f64], &mut [f64], &mut [f64]),
    {
        let (n, m) = (q.len(), z.len());
        for stage in 0..4 {
            if stage == 0
                && let Some((qdd0, zdot0)) = first
            {
                self.k_q[0].copy_from_slice(qd);
                self.k_qd[0].copy_from_slice(qdd0);
                self.k_z[0].copy_from_slice(zdot0);
                if let Some(rate) = relaxing {
                    for i in 0..m {
                        if rate[i] > 0.0 {
                            self.k_z[0][i] = self.k_z[0][i] / rate[i] + z[i];
                        }
                    }
                }
                continue;
            }
            if stage == 0 {
                self.q_stage.copy_from_slice(q);
                self.qd_stage.copy_from_slice(qd);
                self.z_stage.copy_from_slice(z);
            } else {
                let h = NODES[stage] * dt;
                for i in 0..n {
                    self.q_stage[i] = q[i] + h * self.k_q[stage - 1][i];
                    self.qd_stage[i] = qd[i] + h * self.k_qd[stage - 1][i];
                }
                match relaxing {
                    None => {
                        for i in 0..m {
                            self.z_stage[i] = z[i] + h * self.k_z[stage - 1][i];
                        }
                    }
                    // The input does not depend on z: the stages evaluate it at z_k.
                    Some(_) => self.z_stage.copy_from_slice(z),
                }
            }
            self.k_q[stage].copy_from_slice(&self.qd_stage);
            f(t + NODES[stage] * dt, &self.q_stage, &self.qd_stage, &self.z_stage, &mut self.k_qd[stage], &mut self.k_z[stage]);
            if let Some(rate) = relaxing {
                // k_z = a (y - z_stage): keep the input y itself.
                for i in 0..m {
                    if rate[i] > 0.0 {
                        self.k_z[stage][i] = self.k_z[stage][i] / rate[i] + self.z_stage[i];
                    }
                }
            }
        }
        let w = dt / 6.0;
        for i in 0..n {
            q[i] += w * (self.k_q[0][i] + 2.0 * self.k_q[1][i] + 2.0 * self.k_q[2][i] + self.k_q[3][i]);
            qd[i] += w * (self.k_qd[0][i] + 2.0 * self.k_qd[1][i] + 2.0 * self.k_qd[2][i] + self.k_qd[3][i]);
        }
        match relaxing {
            None => {
                for i in 0..m {
                    z[i] += w * (self.k_z[0][i] + 2.0 * self.k_z[1][i] + 2.0 * self.k_z[2][i] + self.k_z[3][i]);
                }
            }
            Some(rate) => {
                for i in 0..m {
                    if rate[i] > 0.0 {
                        let [w0, w1, w2] = self.relax_weights[i];
                        let k = &self.k_z;
                        z[i] = self.relax_decay[i] * z[i] + w0 * k[0][i] + w1 * 0.5 * (k[1][i] + k[2][i]) + w2 * k[3][i];
                    }
                }
            }
        }
    }
}

/// `int_0^1 c e^{-c (1 - u)} L_j(u) du` for the quadratic Lagrange basis on `u = 0, 1/2, 1`:
/// the weights of the input at the start, the middle and the end of a step with `c = a dt`.
/// They sum to `1 - e^{-c}` (exact for a constant input).
fn relaxation_weights(c: f64) -> [f64; 3] {
    // Moments mu_k = int_0^1 c e^{-c (1 - u)} u^k du, k = 0, 1, 2.
    let mu = if c < 1.0 {
        // Series: mu_k = sum_j (-1)^j c^{j+1} k! / (k + j + 1)! (no cancellation for small c).
        let mut mu = [0.0; 3];
        for (k, m) in mu.iter_mut().enumerate() {
            let fact_k: f64 = (1..=k).map(|x| x as f64).product();
            let mut term = c * fact_k / (1..=k + 1).map(|x| x as f64).product::<f64>();
            for j in 0..30 {
                *m += term;
                term *= -c / (k + j + 2) as f64;
            }
        }
        mu
    } else {
        // mu_k = 1 - (k / c) mu_{k-1} (integration by parts), stable for c >= 1.
        let mu0 = -(-c).exp_m1();
        let mu1 = 1.0 - mu0 / c;
        let mu2 = 1.0 - 2.0 * mu1 / c;
        [mu0, mu1, mu2]
    };
    let [m0, m1, m2] = mu;
    [2.0 * m2 - 3.0 * m1 + m0, -4.0 * (m2 - m1), 2.0 * m2 - m1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harmonic_oscillator_has_fourth_order_error() {
        // qdd = -q, exact q = cos t.
        let run = |dt: f64| {
            let mut rk = Rk4::new(1);
            let (mut q, mut qd) = ([1.0], [0.0]);
            let steps = (1.0 / dt).round() as usize;
            for k in 0..steps {
                rk.step(k as f64 * dt, &mut q, &mut qd, dt, |_, q, _, a| a[0] = -q[0]);
            }
            (q[0] - 1f64.cos()).abs()
        };
        let (e1, e2) = (run(0.01), run(0.005));
        let order = (e1 / e2).log2();
        assert!((order - 4.0).abs() < 0.1, "observed order {order}");
    }

    #[test]
    fn auxiliary_low_pass_tracks_its_analytic_step_response() {
        // z' = w (1 - z), z(0) = 0: z(t) = 1 - exp(-w t).
        let w = std::f64::consts::TAU * 200.0;
        let mut rk = Rk4::with_aux(1, 1);
        let (mut q, mut qd, mut z) = ([0.0], [0.0], [0.0]);
        let dt = 1e-4;
        for k in 0..50 {
            rk.step_with_aux(k as f64 * dt, &mut q, &mut qd, &mut z, dt, |_, _, _, z, a, zd| {
                a[0] = 0.0;
                zd[0] = w * (1.0 - z[0]);
            });
        }
        let exact = 1.0 - (-w * 50.0 * dt).exp();
        assert!((z[0] - exact).abs() < 1e-6, "{} vs {exact}", z[0]);
    }
    #[test]
    fn relaxation_weights_integrate_quadratics_exactly_on_both_sides_of_the_series_switch() {
        // int_0^1 c e^{-c (1 - u)} p(u) du for p = 1, u, u^2 in closed form against the weights
        // applied to p(0), p(1/2), p(1).
        for c in [0.05, 0.3, 0.999, 1.0, 1.26, 7.0, 80.0] {
            let w = relaxation_weights(c);
            let decayed = -(-c).exp_m1();
            let exact = [decayed, 1.0 - decayed / c, 1.0 - 2.0 / c + 2.0 * decayed / (c * c)];
            for (k, want) in exact.iter().enumerate() {
                let p = |u: f64| u.powi(k as i32);
                let got = w[0] * p(0.0) + w[1] * p(0.5) + w[2] * p(1.0);
                assert!((got - want).abs() <= 1e-12 * want.abs().max(1e-6), "c {c}, u^{k}: {got} vs {want}");
            }
        }
        // A slow filter: Simpson's weights times c.
        let w = relaxation_weights(1e-6);
        for (got, simpson) in w.iter().zip([1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0]) {
            assert!((got / 1e-6 - simpson).abs() < 1e-5, "{w:?}");
        }
        assert_eq!(relaxation_weights(0.0), [0.0, 0.0, 0.0]);
    }

    #[test]
    fn a_relaxing_state_follows_a_moving_input_exactly_where_classic_rk4_cannot() {
        // z' = a (sin(w t) - z) with a dt = 1.26 (the 200 Hz sensor filter at 1 ms): closed
        // form z = A sin(w t - phi) + C e^{-a t}. Classic RK4 errs by about 1e-3 of the input
        // at this a dt; the exponential quadrature by the input's third derivative only.
        let (a, w, dt) = (std::f64::consts::TAU * 200.0, 9.0, 1e-3);
        let exact = |t: f64| {
            let (amp, phi) = (a / (a * a + w * w).sqrt(), (w / a).atan());
            amp * (w * t - phi).sin() - amp * (-phi).sin() * (-a * t).exp()
        };
        let run = |relaxing: bool| {
            let mut rk = Rk4::with_aux(1, 1);
            let (mut q, mut qd, mut z) = ([0.0], [0.0], [0.0]);
            let mut worst: f64 = 0.0;
            for k in 0..200 {
                let f = |t: f64, _: &[f64], _: &[f64], z: &[f64], qdd: &mut [f64], zd: &mut [f64]| {
                    qdd[0] = 0.0;
                    zd[0] = a * ((w * t).sin() - z[0]);
                };
                let t = k as f64 * dt;
                if relaxing {
                    rk.step_with_relaxing_aux(t, &mut q, &mut qd, &mut z, dt, None, &[a], f);
                } else {
                    rk.step_with_aux(t, &mut q, &mut qd, &mut z, dt, f);
                }
                worst = worst.max((z[0] - exact(t + dt)).abs());
            }
            worst
        };
        let (classic, relaxing) = (run(false), run(true));
        assert!(relaxing < 1e-7, "exponential quadrature: {relaxing:e}");
        assert!(classic > 100.0 * relaxing, "classic RK4 {classic:e} vs exponential quadrature {relaxing:e}");
    }

    #[test]
    fn a_relaxing_step_given_its_first_stage_equals_one_that_evaluates_it() {
        // The plant hands over the derivatives at the start (its logged truth); the step must
        // be the same as one that evaluates them itself, bit for bit, filtered or not.
        let f = |t: f64, q: &[f64], qd: &[f64], z: &[f64], qdd: &mut [f64], zd: &mut [f64]| {
            for i in 0..2 {
                qdd[i] = -q[i].sin() - 0.3 * qd[i] + t.cos();
                zd[i] = [900.0, 0.0][i] * (q[i] + qd[i] - z[i]);
            }
        };
        let rate = [900.0, 0.0];
        let start = ([0.4, -0.2], [1.0, 0.5], [0.1, 7.0]);
        let (mut qdd0, mut zdot0) = ([0.0; 2], [0.0; 2]);
        f(0.2, &start.0, &start.1, &start.2, &mut qdd0, &mut zdot0);
        let mut given = start;
        let mut own = start;
        let mut rk = Rk4::with_aux(2, 2);
        rk.step_with_relaxing_aux(0.2, &mut given.0, &mut given.1, &mut given.2, 1e-3, Some((&qdd0, &zdot0)), &rate, f);
        rk.step_with_relaxing_aux(0.2, &mut own.0, &mut own.1, &mut own.2, 1e-3, None, &rate, f);
        assert_eq!(given, own);
        // The unfiltered state (rate 0) is left as it was; the filtered one moved.
        assert_eq!(own.2[1], 7.0);
        assert!((own.2[0] - 0.1).abs() > 1e-3, "{:?}", own.2);
    }

    #[test]
    fn a_time_dependent_force_is_evaluated_at_each_stage_time() {
        // qdd = cos t from t0 = 0.3 with q(t0) = 1 - cos t0, qd(t0) = sin t0: q = 1 - cos t. A
        // stage evaluated at the wrong time (t0 + h instead of t0 + h/2, ...) breaks the order.
        let run = |dt: f64| {
            let mut rk = Rk4::new(1);
            let t0 = 0.3;
            let (mut q, mut qd) = ([1.0 - f64::cos(t0)], [f64::sin(t0)]);
            let steps = (1.0 / dt).round() as usize;
            for k in 0..steps {
                rk.step(t0 + k as f64 * dt, &mut q, &mut qd, dt, |t, _, _, a| a[0] = t.cos());
            }
            ((q[0] - (1.0 - f64::cos(t0 + 1.0))).abs(), (qd[0] - f64::sin(t0 + 1.0)).abs())
        };
        let (e1, e2) = (run(0.02), run(0.01));
        assert!(e1.0 < 1e-8 && e1.1 < 1e-8, "{e1:?}");
        let order = (e1.1 / e2.1).log2();
        assert!((order - 4.0).abs() < 0.3, "observed order {order} ({e1:?} {e2:?})");
    }
}
