//! Forward dynamics: ABA for the link and armature rotor models, CRBA with a Cholesky solve
//! for any model (the only one for exact rotors), and the transmitted (torque-sensor) torques
//! each of them leaves behind.

use super::{ArticulatedInertia, Dynamics, Force, Motion, cholesky_solve_in_place};
use crate::model::{RotorModel, Vec3};

impl Dynamics {
    /// Forward dynamics `qdd = M^-1 (tau + J^T F_ext - C qd - G)`.
    ///
    /// Uses the articulated-body algorithm for [`RotorModel::None`] and
    /// [`RotorModel::Armature`], and CRBA with a Cholesky solve for [`RotorModel::Exact`]
    /// (whose rotor couplings ABA does not model).
    pub fn forward_dynamics(&mut self, q: &[f64], qd: &[f64], tau: &[f64], f_ext: Option<&[Force]>) -> &[f64] {
        match self.model.rotor_model {
            RotorModel::Exact => self.forward_dynamics_cholesky(q, qd, tau, f_ext),
            _ => self.aba(q, qd, tau, f_ext),
        }
    }

    /// Forward dynamics by CRBA and a Cholesky solve; valid for every rotor model.
    pub fn forward_dynamics_cholesky(&mut self, q: &[f64], qd: &[f64], tau: &[f64], f_ext: Option<&[Force]>) -> &[f64] {
        let n = self.dof();
        self.update_transforms(q);
        let z = std::mem::take(&mut self.zeros);
        self.rnea_with_transforms(qd, &z, true, f_ext);
        self.zeros = z;
        self.crba_with_transforms();
        for i in 0..n {
            self.applied_minus_bias[i] = tau[i] - self.tau[i];
            self.rhs[i] = self.applied_minus_bias[i];
        }
        cholesky_solve_in_place(&mut self.mass, &mut self.rhs);
        for i in 0..n {
            self.qdd[i] = self.rhs[i];
        }
        // Transmitted (sensor) torques for this acceleration without a second RNEA: RNEA is
        // affine in qdd, and the generalized force it returns, `bias + M qdd`, differs from the
        // transmitted one only by rotor i's own inertial torque on row i, whose qdd part is
        // rotor i's row of M. So `tau_link = tau_link(qdd = 0) + (M qdd) - R qdd` with
        // `M qdd = tau - bias` (the solve) and `R` the rotor rows (lower triangular).
        for i in 0..n {
            let mut own = 0.0;
            for j in 0..=i {
                own += self.rotor_rows[(i, j)] * self.qdd[j];
            }
            self.tau_link[i] += self.applied_minus_bias[i] - own;
            self.tau[i] = tau[i];
        }
        &self.qdd
    }

    /// The articulated-body algorithm (Featherstone), with the simple armature on the
    /// diagonal when the model uses [`RotorModel::Armature`].
    ///
    /// # Panics
    /// With [`RotorModel::Exact`] (use [`Dynamics::forward_dynamics`]).
    pub fn aba(&mut self, q: &[f64], qd: &[f64], tau: &[f64], f_ext: Option<&[Force]>) -> &[f64] {
        assert!(self.model.rotor_model != RotorModel::Exact, "ABA does not model the exact rotor coupling");
        let n = self.dof();
        self.update_transforms(q);
        let armature = self.model.rotor_model == RotorModel::Armature;
        for i in 0..n {
            let x = self.xform[i];
            let axis = self.model.joints[i].axis;
            let vp = if i == 0 { Motion::ZERO } else { self.v[i - 1] };
            let s_qd = Motion { ang: axis * qd[i], lin: Vec3::zeros() };
            let v = x.motion_to_child(&vp) + s_qd;
            self.v[i] = v;
            self.c[i] = v.cross_motion(&s_qd);
            let inertia = &self.inertia[i];
            self.art[i] = ArticulatedInertia::from_rigid(inertia);
            let mut p = v.cross_force(&inertia.mul(&v));
            if let Some(ext) = f_ext {
                p = p - ext[i];
            }
            self.bias[i] = p;
        }
        for i in (0..n).rev() {
            let axis = self.model.joints[i].axis;
            let ia = self.art[i];
            // U = IA S (S = (axis, 0)): first column block of IA times the axis.
            let u = Force { ang: ia.a * axis, lin: ia.b.tr_mul(&axis) };
            let mut d = axis.dot(&u.ang);
            if armature {
                d += self.model.joints[i].rotor.armature();
            }
            let d_inv = 1.0 / d;
            let uu = tau[i] - axis.dot(&self.bias[i].ang);
            self.u[i] = u;
            self.d_inv[i] = d_inv;
            self.uu[i] = uu;
            if i > 0 {
                let ia_reduced = ia.sub_outer(&u, d_inv);
                let mut pa = self.bias[i] + ia_reduced.mul(&self.c[i]);
                pa.ang += u.ang * (uu * d_inv);
                pa.lin += u.lin * (uu * d_inv);
                let x = self.xform[i];
                let ia_parent = ia_reduced.to_parent(&x);
                self.art[i - 1].add_assign(&ia_parent);
                let pa_parent = x.force_to_parent(&pa);
                self.bias[i - 1] += pa_parent;
            }
        }
        let base_a = self.base_acceleration(true);
        for i in 0..n {
            let ap = if i == 0 { base_a } else { self.a[i - 1] };
            let a_prime = self.xform[i].motion_to_child(&ap) + self.c[i];
            let qdd = (self.uu[i] - self.u[i].dot(&a_prime)) * self.d_inv[i];
            self.qdd[i] = qdd;
            let axis = self.model.joints[i].axis;
            let a = a_prime + Motion { ang: axis * qdd, lin: Vec3::zeros() };
            self.a[i] = a;
            // The force transmitted across joint i is IA_i a_i + pA_i (the full articulated
            // quantities of the subtree): its axial part is the torque-sensor torque.
            self.tau_link[i] = axis.dot(&(self.art[i].mul(&a) + self.bias[i]).ang);
        }
        &self.qdd
    }

    /// The link-side (torque-sensor) joint torques of the last [`Dynamics::forward_dynamics`]
    /// call, N m: the torque each gearbox output transmits to its link.
    pub fn transmitted_torques(&self) -> &[f64] {
        &self.tau_link
    }
}
