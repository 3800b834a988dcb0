//! The plant's right-hand side: contact forces, friction and forward dynamics at a state, with
//! the torque-sensor filters' derivatives.

use crate::dynamics::{Dynamics, Force};
use crate::model::{RobotModel, Vec3};
use crate::physics::contact::{CollisionPulse, ContactLaw, DirectionFrame, Obstacle};
use crate::physics::friction::FrictionParams;

#[derive(Clone, Debug)]
pub(super) struct ResolvedPulse {
    pub(super) pulse: CollisionPulse,
    pub(super) joint: usize,
    pub(super) point: Vec3,
    pub(super) direction: Vec3,
}

#[derive(Clone, Debug)]
pub(super) struct ResolvedObstacle {
    pub(super) obstacle: Obstacle,
    pub(super) law: ContactLaw,
    pub(super) probes: Vec<(usize, Vec3)>,
}

/// Everything that evaluates the state derivative (separate from the integrator state so that
/// the RK4 closure can borrow it).
#[derive(Clone, Debug)]
pub(super) struct Physics {
    pub(super) dynamics: Dynamics,
    pub(super) friction: Vec<FrictionParams>,
    pub(super) gear: Vec<f64>,
    pub(super) filter_rate: Vec<f64>,
    pub(super) pulses: Vec<ResolvedPulse>,
    pub(super) obstacles: Vec<ResolvedObstacle>,
    pub(super) f_ext: Vec<Force>,
    pub(super) generalized: Vec<f64>,
    pub(super) contact_motor: Vec<f64>,
    pub(super) contact_total: Vec<f64>,
    pub(super) friction_now: Vec<f64>,
    pub(super) has_contact_now: bool,
    /// Right-hand-side (forward-dynamics) evaluations since the start.
    pub(super) evaluations: u64,
}

impl Physics {
    /// Contact forces at `(t, q, qd)` into `f_ext` (measured part, link frames), and the
    /// unmeasured generalized torques into `contact_motor`. Returns whether any force acts.
    fn contact(&mut self, t: f64, q: &[f64], qd: &[f64]) -> bool {
        let n = q.len();
        let active_pulse = self.pulses.iter().any(|p| p.pulse.magnitude_n(t) != 0.0);
        if !active_pulse && self.obstacles.is_empty() {
            return false;
        }
        for i in 0..n {
            self.f_ext[i] = Force::ZERO;
            self.contact_motor[i] = 0.0;
            self.contact_total[i] = 0.0;
        }
        self.dynamics.joint_poses(q);
        let mut any = false;
        let model = self.dynamics.model();
        let poses = self.dynamics.poses();
        for rp in &self.pulses {
            let mag = rp.pulse.magnitude_n(t);
            if mag == 0.0 {
                continue;
            }
            let pose = &poses[rp.joint];
            let f_world = match rp.pulse.direction_frame {
                DirectionFrame::Link => pose.rotation * rp.direction * mag,
                DirectionFrame::World => rp.direction * mag,
            };
            any = true;
            apply_force(
                model,
                poses,
                rp.joint,
                &rp.point,
                f_world,
                rp.pulse.measured_fraction,
                &mut self.f_ext,
                &mut self.contact_motor,
                &mut self.contact_total,
            );
        }
        for ob in &self.obstacles {
            for &(k, ref p_link) in &ob.probes {
                let pose = &poses[k];
                let p_world = pose.transform_point(p_link);
                let (depth, normal) = ob.obstacle.penetration(&p_world);
                if depth <= 0.0 {
                    continue;
                }
                let mut v = Vec3::zeros();
                for j in 0..=k {
                    let axis = poses[j].rotation * model.joints[j].axis;
                    v += axis.cross(&(p_world - poses[j].translation)) * qd[j];
                }
                let mag = ob.law.force_n(depth, -normal.dot(&v));
                if mag == 0.0 {
                    continue;
                }
                any = true;
                apply_force(
                    model,
                    poses,
                    k,
                    p_link,
                    normal * mag,
                    ob.law.measured_fraction,
                    &mut self.f_ext,
                    &mut self.contact_motor,
                    &mut self.contact_total,
                );
            }
        }
        any
    }

    /// Whether a probe of an obstacle touches it, or could within `horizon_s` (twice its
    /// distance covered at its current speed bound, plus 0.1 mm): the poses are those of the
    /// last evaluation, the tick's start. The speed bound is the sum over the joints below
    /// the probe of `|axis x r| |qd|`.
    pub(super) fn contact_possible(&self, qd: &[f64], horizon_s: f64) -> bool {
        if self.obstacles.is_empty() {
            return false;
        }
        let model = self.dynamics.model();
        let poses = self.dynamics.poses();
        self.obstacles.iter().any(|ob| {
            ob.probes.iter().any(|&(k, ref p_link)| {
                let p_world = poses[k].transform_point(p_link);
                let (depth, _) = ob.obstacle.penetration(&p_world);
                let speed: f64 = (0..=k)
                    .map(|j| {
                        let axis = poses[j].rotation * model.joints[j].axis;
                        axis.cross(&(p_world - poses[j].translation)).norm() * qd[j].abs()
                    })
                    .sum();
                depth > -(2.0 * speed * horizon_s + 1e-4)
            })
        })
    }

    /// `qdd` and the sensor-filter derivatives at `(t, q, qd, z)` under motor commands `cmd`.
    pub(super) fn derivatives(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        z: &[f64],
        cmd: &[f64],
        qdd: &mut [f64],
        zdot: &mut [f64],
    ) {
        let n = q.len();
        self.evaluations += 1;
        let contact = self.contact(t, q, qd);
        self.has_contact_now = contact;
        for i in 0..n {
            let f = self.friction[i].torque_nm(q[i], qd[i], t);
            self.friction_now[i] = f;
            self.generalized[i] = self.gear[i] * (cmd[i] - f) + if contact { self.contact_motor[i] } else { 0.0 };
        }
        let ext = if contact { Some(self.f_ext.as_slice()) } else { None };
        let acc = self.dynamics.forward_dynamics(q, qd, &self.generalized, ext);
        qdd.copy_from_slice(acc);
        let link = self.dynamics.transmitted_torques();
        // (An empty zdot: the caller integrates the filters itself.)
        for (i, zd) in zdot.iter_mut().enumerate() {
            *zd = self.filter_rate[i] * (link[i] - z[i]);
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn apply_force(
    model: &RobotModel,
    poses: &[crate::model::Pose],
    k: usize,
    p_link: &Vec3,
    f_world: Vec3,
    kappa: f64,
    f_ext: &mut [Force],
    motor: &mut [f64],
    total: &mut [f64],
) {
    let pose = &poses[k];
    let p_world = pose.transform_point(p_link);
    f_ext[k] += Force::at_point(pose.rotation.tr_mul(&(f_world * kappa)), *p_link);
    for j in 0..=k {
        let axis = poses[j].rotation * model.joints[j].axis;
        let t = axis.dot(&(p_world - poses[j].translation).cross(&f_world));
        motor[j] += (1.0 - kappa) * t;
        total[j] += t;
    }
}
