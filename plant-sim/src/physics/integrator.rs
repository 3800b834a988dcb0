//! Classic fourth-order Runge-Kutta on the state `x = (q, qd)`.

/// RK4 with preallocated stage buffers: [`Rk4::step`] does not allocate.
#[derive(Clone, Debug)]
pub struct Rk4 {
    q_stage: Vec<f64>,
    qd_stage: Vec<f64>,
    k_q: [Vec<f64>; 4],
    k_qd: [Vec<f64>; 4],
}

impl Rk4 {
    /// Buffers for an `n`-DOF state.
    pub fn new(n: usize) -> Rk4 {
        Rk4 {
            q_stage: vec![0.0; n],
            qd_stage: vec![0.0; n],
            k_q: std::array::from_fn(|_| vec![0.0; n]),
            k_qd: std::array::from_fn(|_| vec![0.0; n]),
        }
    }

    /// Advances `(q, qd)` by `dt` with `qdd = accel(t, q, qd)`, written into the last argument:
    /// `x_{k+1} = x_k + dt/6 (k1 + 2 k2 + 2 k3 + k4)`. Revolute joints: q lives in R^n.
    pub fn step<F>(&mut self, t: f64, q: &mut [f64], qd: &mut [f64], dt: f64, mut accel: F)
    where
        F: FnMut(f64, &[f64], &[f64], &mut [f64]),
    {
        let n = q.len();
        const C: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
        for stage in 0..4 {
            if stage == 0 {
                self.q_stage.copy_from_slice(q);
                self.qd_stage.copy_from_slice(qd);
            } else {
                let h = C[stage] * dt;
                for i in 0..n {
                    self.q_stage[i] = q[i] + h * self.k_q[stage - 1][i];
                    self.qd_stage[i] = qd[i] + h * self.k_qd[stage - 1][i];
                }
            }
            self.k_q[stage].copy_from_slice(&self.qd_stage);
            accel(t + C[stage] * dt, &self.q_stage, &self.qd_stage, &mut self.k_qd[stage]);
        }
        for i in 0..n {
            q[i] += dt / 6.0 * (self.k_q[0][i] + 2.0 * self.k_q[1][i] + 2.0 * self.k_q[2][i] + self.k_q[3][i]);
            qd[i] += dt / 6.0 * (self.k_qd[0][i] + 2.0 * self.k_qd[1][i] + 2.0 * self.k_qd[2][i] + self.k_qd[3][i]);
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
}
