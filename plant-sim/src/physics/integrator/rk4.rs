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
        self.step_impl(t, q, qd, z, dt, None, f)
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
        self.step_impl(t, q, qd, z, dt, Some((qdd0, zdot0)), f)
    }

    fn step_impl<F>(
        &mut self,
        t: f64,
        q: &mut [f64],
        qd: &mut [f64],
        z: &mut [f64],
        dt: f64,
        first: Option<(&[f64], &[f64])>,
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
                for i in 0..m {
                    self.z_stage[i] = z[i] + h * self.k_z[stage - 1][i];
                }
            }
            self.k_q[stage].copy_from_slice(&self.qd_stage);
            f(t + NODES[stage] * dt, &self.q_stage, &self.qd_stage, &self.z_stage, &mut self.k_qd[stage], &mut self.k_z[stage]);
        }
        let w = dt / 6.0;
        for i in 0..n {
            q[i] += w * (self.k_q[0][i] + 2.0 * self.k_q[1][i] + 2.0 * self.k_q[2][i] + self.k_q[3][i]);
            qd[i] += w * (self.k_qd[0][i] + 2.0 * self.k_qd[1][i] + 2.0 * self.k_qd[2][i] + self.k_qd[3][i]);
        }
        for i in 0..m {
            z[i] += w * (self.k_z[0][i] + 2.0 * self.k_z[1][i] + 2.0 * self.k_z[2][i] + self.k_z[3][i]);
        }
    }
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
