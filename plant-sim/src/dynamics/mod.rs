//! Rigid-body dynamics of a serial chain: kinematics, RNEA, CRBA, ABA, energies.
//!
//! [`Dynamics`] pairs a [`RobotModel`] with preallocated scratch data (the Pinocchio
//! `Model`/`Data` split): after [`Dynamics::new`] no call allocates. All algorithms work in
//! link frames with the spatial algebra of [`spatial`].
//!
//! Equations of motion (link side, N m):
//!
//! `M(q) qdd + C(q, qd) qd + G(q) = tau + J^T F_ext`
//!
//! where `M` includes the rotors as selected by [`RotorModel`]:
//! - `Armature`: `M = M_links + diag(I_m gamma^2)`;
//! - `Exact`: rotor i is an axisymmetric body on link i-1 spinning at
//!   `omega_{i-1} + gamma_i qd_i z_i`; it adds `I_m gamma^2` on the diagonal, `I_m gamma_i D^i_j`
//!   couplings to the lower joints and `I_m` to the lower links' composite inertia (the
//!   paper's eq. 4), and its gyroscopic terms to `C qd`.
//!
//! The torque a joint torque sensor measures (gearbox output to link) is the link-side part of
//! the joint torque: [`Dynamics::rnea`] returns it separately from the generalized force.

mod forward;
pub mod spatial;

use nalgebra::{DMatrix, DVector};

use crate::model::{Mat3, Pose, RobotModel, RotorModel, Vec3, axis_angle};
pub use spatial::{ArticulatedInertia, Force, Motion, RigidInertia, Transform};

/// A model with its scratch data. See the module documentation.
#[derive(Clone, Debug)]
pub struct Dynamics {
    model: RobotModel,
    // Constant per joint.
    inertia: Vec<RigidInertia>,
    rotor_inertia: Vec<Mat3>,
    rotor_axis: Vec<Vec3>,
    // Per call.
    xform: Vec<Transform>,
    v: Vec<Motion>,
    a: Vec<Motion>,
    f: Vec<Force>,
    composite: Vec<RigidInertia>,
    art: Vec<ArticulatedInertia>,
    bias: Vec<Force>,
    u: Vec<Force>,
    d_inv: Vec<f64>,
    uu: Vec<f64>,
    c: Vec<Motion>,
    tau: Vec<f64>,
    tau_link: Vec<f64>,
    qdd: Vec<f64>,
    mass: DMatrix<f64>,
    /// [`RotorModel::Exact`]: row i holds rotor i's own part of row i of `M` (its spin, on the
    /// diagonal and towards the joints below it), the part of `M qdd` that the gearbox output
    /// does not transmit to link i. Filled by the CRBA.
    rotor_rows: DMatrix<f64>,
    applied_minus_bias: Vec<f64>,
    rhs: DVector<f64>,
    poses: Vec<Pose>,
    jacobian: DMatrix<f64>,
    zeros: Vec<f64>,
}

impl Dynamics {
    /// Prepares the scratch data for `model`.
    pub fn new(model: RobotModel) -> Dynamics {
        let n = model.dof();
        let inertia =
            model.joints.iter().map(|j| RigidInertia::from_com(j.body.mass, &j.body.com, &j.body.inertia_com)).collect();
        let rotor_axis: Vec<Vec3> = (0..n).map(|i| model.rotor_axis_in_parent(i)).collect();
        let rotor_inertia = (0..n)
            .map(|i| {
                let z = rotor_axis[i];
                z * z.transpose() * model.joints[i].rotor.inertia_kgm2
            })
            .collect();
        Dynamics {
            inertia,
            rotor_inertia,
            rotor_axis,
            xform: vec![Transform::IDENTITY; n],
            v: vec![Motion::ZERO; n],
            a: vec![Motion::ZERO; n],
            f: vec![Force::ZERO; n],
            composite: vec![RigidInertia::ZERO; n],
            art: vec![ArticulatedInertia::from_rigid(&RigidInertia::ZERO); n],
            bias: vec![Force::ZERO; n],
            u: vec![Force::ZERO; n],
            d_inv: vec![0.0; n],
            uu: vec![0.0; n],
            c: vec![Motion::ZERO; n],
            tau: vec![0.0; n],
            tau_link: vec![0.0; n],
            qdd: vec![0.0; n],
            mass: DMatrix::zeros(n, n),
            rotor_rows: DMatrix::zeros(n, n),
            applied_minus_bias: vec![0.0; n],
            rhs: DVector::zeros(n),
            poses: vec![Pose::IDENTITY; n],
            jacobian: DMatrix::zeros(6, n),
            zeros: vec![0.0; n],
            model,
        }
    }

    /// The model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.model.dof()
    }

    fn update_transforms(&mut self, q: &[f64]) {
        assert_eq!(q.len(), self.dof(), "q has {} entries for a {}-DOF model", q.len(), self.dof());
        for (i, j) in self.model.joints.iter().enumerate() {
            let r = j.placement.rotation * axis_angle(&j.axis, q[i]);
            self.xform[i] = Transform { e: r.transpose(), r: j.placement.translation };
        }
    }

    fn base_acceleration(&self, with_gravity: bool) -> Motion {
        // Gravity enters as a fictitious upward acceleration of the base (Featherstone).
        Motion { ang: Vec3::zeros(), lin: if with_gravity { -self.model.gravity } else { Vec3::zeros() } }
    }

    /// Recursive Newton-Euler: the joint torques for `(q, qd, qdd)`, with gravity when
    /// `with_gravity`, and external wrenches `f_ext[i]` acting on link i (link-i frame).
    ///
    /// Returns `(tau, tau_link)`: `tau` is the generalized force (link-side units, N m) that the
    /// actuators must supply, rotors included; `tau_link` the part transmitted from each
    /// gearbox output to its link, i.e. what an ideal joint torque sensor reads.
    pub fn rnea(&mut self, q: &[f64], qd: &[f64], qdd: &[f64], with_gravity: bool, f_ext: Option<&[Force]>) -> (&[f64], &[f64]) {
        self.update_transforms(q);
        self.rnea_with_transforms(qd, qdd, with_gravity, f_ext);
        (&self.tau, &self.tau_link)
    }

    fn rnea_with_transforms(&mut self, qd: &[f64], qdd: &[f64], with_gravity: bool, f_ext: Option<&[Force]>) {
        let n = self.dof();
        let exact = self.model.rotor_model == RotorModel::Exact;
        let base_a = self.base_acceleration(with_gravity);
        for i in 0..n {
            let x = self.xform[i];
            let axis = self.model.joints[i].axis;
            let (vp, ap) = if i == 0 { (Motion::ZERO, base_a) } else { (self.v[i - 1], self.a[i - 1]) };
            let s_qd = Motion { ang: axis * qd[i], lin: Vec3::zeros() };
            let v = x.motion_to_child(&vp) + s_qd;
            let a = x.motion_to_child(&ap) + Motion { ang: axis * qdd[i], lin: Vec3::zeros() } + v.cross_motion(&s_qd);
            let inertia = &self.inertia[i];
            let mut f = inertia.mul(&a) + v.cross_force(&inertia.mul(&v));
            if let Some(ext) = f_ext {
                f = f - ext[i];
            }
            self.v[i] = v;
            self.a[i] = a;
            self.f[i] = f;
            self.tau[i] = 0.0;
        }
        if exact {
            // Rotor i on link i-1 (the base for i = 0): omega_r = omega_{i-1} + gamma qd_i z.
            for i in 0..n {
                let gamma = self.model.joints[i].rotor.gear_ratio;
                let z = self.rotor_axis[i];
                let (wp, alp) = if i == 0 { (Vec3::zeros(), Vec3::zeros()) } else { (self.v[i - 1].ang, self.a[i - 1].ang) };
                let spin = z * (gamma * qd[i]);
                let w_r = wp + spin;
                let al_r = alp + z * (gamma * qdd[i]) + wp.cross(&spin);
                let ir = &self.rotor_inertia[i];
                let n_r = ir * al_r + w_r.cross(&(ir * w_r));
                self.tau[i] += gamma * z.dot(&n_r);
                if i > 0 {
                    self.f[i - 1].ang += n_r;
                }
            }
        }
        for i in (0..n).rev() {
            let t = self.model.joints[i].axis.dot(&self.f[i].ang);
            self.tau_link[i] = t;
            self.tau[i] += t;
            if self.model.rotor_model == RotorModel::Armature {
                self.tau[i] += self.model.joints[i].rotor.armature() * qdd[i];
            }
            if i > 0 {
                let fp = self.xform[i].force_to_parent(&self.f[i]);
                self.f[i - 1] += fp;
            }
        }
    }

    /// Gravity torques `G(q)`.
    pub fn gravity(&mut self, q: &[f64]) -> &[f64] {
        let z = std::mem::take(&mut self.zeros);
        self.rnea(q, &z, &z, true, None);
        self.zeros = z;
        &self.tau
    }

    /// Nonlinear effects `h = C(q, qd) qd + G(q)`.
    pub fn nonlinear_effects(&mut self, q: &[f64], qd: &[f64]) -> &[f64] {
        let z = std::mem::take(&mut self.zeros);
        self.rnea(q, qd, &z, true, None);
        self.zeros = z;
        &self.tau
    }

    /// Coriolis and centrifugal torques `C(q, qd) qd`.
    pub fn coriolis(&mut self, q: &[f64], qd: &[f64]) -> &[f64] {
        let z = std::mem::take(&mut self.zeros);
        self.rnea(q, qd, &z, false, None);
        self.zeros = z;
        &self.tau
    }

    /// Composite rigid-body algorithm: the joint-space mass matrix `M(q)` (rotors included as
    /// selected by the model's [`RotorModel`]).
    pub fn mass_matrix(&mut self, q: &[f64]) -> &DMatrix<f64> {
        self.update_transforms(q);
        self.crba_with_transforms();
        &self.mass
    }

    fn crba_with_transforms(&mut self) {
        let n = self.dof();
        let exact = self.model.rotor_model == RotorModel::Exact;
        for i in 0..n {
            self.composite[i] = self.inertia[i];
            if exact && i + 1 < n {
                // Rotor i+1 rides on link i.
                self.composite[i] = self.composite[i].add(&RigidInertia::rotational(self.rotor_inertia[i + 1]));
            }
        }
        for i in (1..n).rev() {
            let p = self.composite[i].to_parent(&self.xform[i]);
            self.composite[i - 1] = self.composite[i - 1].add(&p);
        }
        for i in 0..n {
            let axis = self.model.joints[i].axis;
            let s = Motion { ang: axis, lin: Vec3::zeros() };
            let mut f = self.composite[i].mul(&s);
            self.mass[(i, i)] = f.dot(&s);
            let mut j = i;
            while j > 0 {
                f = self.xform[j].force_to_parent(&f);
                j -= 1;
                let sj = self.model.joints[j].axis;
                let m = sj.dot(&f.ang);
                self.mass[(i, j)] = m;
                self.mass[(j, i)] = m;
            }
            match self.model.rotor_model {
                RotorModel::None => {}
                RotorModel::Armature => {
                    let armature = self.model.joints[i].rotor.armature();
                    self.mass[(i, i)] += armature;
                    self.rotor_rows[(i, i)] = armature;
                }
                RotorModel::Exact => {
                    // Rotor i's own column: S_r = gamma z (in link i-1), momentum I_r S_r.
                    let gamma = self.model.joints[i].rotor.gear_ratio;
                    let z = self.rotor_axis[i];
                    let n_r = self.rotor_inertia[i] * z * gamma;
                    let spin = gamma * z.dot(&n_r);
                    self.mass[(i, i)] += spin;
                    self.rotor_rows[(i, i)] = spin;
                    if i > 0 {
                        let mut fr = Force { ang: n_r, lin: Vec3::zeros() };
                        let mut j = i - 1;
                        loop {
                            let m = self.model.joints[j].axis.dot(&fr.ang);
                            self.mass[(i, j)] += m;
                            self.mass[(j, i)] += m;
                            self.rotor_rows[(i, j)] = m;
                            if j == 0 {
                                break;
                            }
                            fr = self.xform[j].force_to_parent(&fr);
                            j -= 1;
                        }
                    }
                }
            }
        }
    }

    /// World poses of every joint (= moving link) frame.
    pub fn joint_poses(&mut self, q: &[f64]) -> &[Pose] {
        assert_eq!(q.len(), self.dof());
        let mut parent = Pose::IDENTITY;
        for (i, j) in self.model.joints.iter().enumerate() {
            let local = Pose { rotation: j.placement.rotation * axis_angle(&j.axis, q[i]), translation: j.placement.translation };
            parent = parent.compose(&local);
            self.poses[i] = parent;
        }
        &self.poses
    }

    /// The world poses of the last [`Dynamics::joint_poses`] (or Jacobian) call.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// World pose of a frame rigidly attached to link `joint` (or the base for `None`) at
    /// `placement`. Uses the poses of the last [`Dynamics::joint_poses`] call.
    pub fn attached_pose(&self, joint: Option<usize>, placement: &Pose) -> Pose {
        match joint {
            Some(i) => self.poses[i].compose(placement),
            None => *placement,
        }
    }

    /// Geometric Jacobian of a frame on link `joint` at `placement`: 6 x n, rows 0-2 the linear
    /// velocity of the frame origin, rows 3-5 the angular velocity, both in world coordinates
    /// (Pinocchio's `LOCAL_WORLD_ALIGNED`). Computes the joint poses for `q`.
    pub fn frame_jacobian(&mut self, q: &[f64], joint: usize, placement: &Pose) -> &DMatrix<f64> {
        self.joint_poses(q);
        let p = self.attached_pose(Some(joint), placement).translation;
        self.jacobian.fill(0.0);
        for i in 0..=joint {
            let pose = &self.poses[i];
            let z = pose.rotation * self.model.joints[i].axis;
            let lin = z.cross(&(p - pose.translation));
            for k in 0..3 {
                self.jacobian[(k, i)] = lin[k];
                self.jacobian[(k + 3, i)] = z[k];
            }
        }
        &self.jacobian
    }

    /// The Coriolis matrix `C(q, qd)` with `C qd` the Coriolis/centrifugal torques and
    /// `Mdot - 2C` skew-symmetric: the Christoffel-consistent factorization (Echeandia and
    /// Wensing 2021), the same matrix Pinocchio's `computeCoriolisMatrix` returns.
    ///
    /// `C = sum_b J_b^T (I_b Jdot_b + B_b(v_b) J_b)` over every body b (links, and rotors
    /// for [`RotorModel::Exact`]), in world Pluecker coordinates, with
    /// `B(v) = 0.5 (v x* I - I v x + (I v) xbar)`. Allocates; not for the control loop.
    pub fn coriolis_matrix(&mut self, q: &[f64], qd: &[f64]) -> DMatrix<f64> {
        use nalgebra::{Matrix6, Vector6};
        let n = self.dof();
        self.joint_poses(q);
        let motion = |ang: Vec3, lin: Vec3| Vector6::new(ang.x, ang.y, ang.z, lin.x, lin.y, lin.z);
        let cross_m = |v: &Vector6<f64>| {
            let (w, u) = (Vec3::new(v[0], v[1], v[2]), Vec3::new(v[3], v[4], v[5]));
            let mut m = Matrix6::zeros();
            m.fixed_view_mut::<3, 3>(0, 0).copy_from(&spatial::skew(&w));
            m.fixed_view_mut::<3, 3>(3, 0).copy_from(&spatial::skew(&u));
            m.fixed_view_mut::<3, 3>(3, 3).copy_from(&spatial::skew(&w));
            m
        };
        let bar = |f: &Vector6<f64>| {
            let (nn, ff) = (Vec3::new(f[0], f[1], f[2]), Vec3::new(f[3], f[4], f[5]));
            let mut m = Matrix6::zeros();
            m.fixed_view_mut::<3, 3>(0, 0).copy_from(&-spatial::skew(&nn));
            m.fixed_view_mut::<3, 3>(0, 3).copy_from(&-spatial::skew(&ff));
            m.fixed_view_mut::<3, 3>(3, 0).copy_from(&-spatial::skew(&ff));
            m
        };
        let inertia6 = |i: &RigidInertia| {
            let mut m = Matrix6::zeros();
            m.fixed_view_mut::<3, 3>(0, 0).copy_from(&i.io);
            m.fixed_view_mut::<3, 3>(0, 3).copy_from(&spatial::skew(&i.h));
            m.fixed_view_mut::<3, 3>(3, 0).copy_from(&spatial::skew(&i.h).transpose());
            m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(Mat3::identity() * i.m));
            m
        };
        // World Pluecker joint axes S_j and link twists v_j.
        let mut s = Vec::with_capacity(n);
        let mut v = Vec::with_capacity(n);
        let mut vel = Vector6::zeros();
        for i in 0..n {
            let pose = self.poses[i];
            let z = pose.rotation * self.model.joints[i].axis;
            let si = motion(z, pose.translation.cross(&z));
            vel += si * qd[i];
            s.push(si);
            v.push(vel);
        }
        let mut c = DMatrix::zeros(n, n);
        let add_body =
            |c: &mut DMatrix<f64>, inertia: Matrix6<f64>, vb: &Vector6<f64>, cols: &[(usize, Vector6<f64>, Vector6<f64>)]| {
                // cols: (joint index, Jacobian column, its time derivative)
                let b = 0.5 * (-cross_m(vb).transpose() * inertia - inertia * cross_m(vb) + bar(&(inertia * vb)));
                for &(r, jr, _) in cols {
                    for &(k, jk, jdk) in cols {
                        c[(r, k)] += jr.dot(&(inertia * jdk + b * jk));
                    }
                }
            };
        let mut cols = Vec::with_capacity(n + 1);
        for i in 0..n {
            let pose = self.poses[i];
            let body = self.model.joints[i].body;
            let world = RigidInertia::from_com(
                body.mass,
                &pose.transform_point(&body.com),
                &(pose.rotation * body.inertia_com * pose.rotation.transpose()),
            );
            cols.clear();
            for j in 0..=i {
                cols.push((j, s[j], cross_m(&v[j]) * s[j]));
            }
            add_body(&mut c, inertia6(&world), &v[i], &cols);
            if self.model.rotor_model == RotorModel::Exact {
                // Rotor i: on link i-1, spinning gamma_i qd_i about joint i's axis.
                let gamma = self.model.joints[i].rotor.gear_ratio;
                let parent_rot = if i == 0 { Mat3::identity() } else { self.poses[i - 1].rotation };
                let ir = RigidInertia::rotational(parent_rot * self.rotor_inertia[i] * parent_rot.transpose());
                let v_parent = if i == 0 { Vector6::zeros() } else { v[i - 1] };
                let sr = s[i] * gamma;
                let v_rotor = v_parent + sr * qd[i];
                cols.clear();
                for j in 0..i {
                    cols.push((j, s[j], cross_m(&v[j]) * s[j]));
                }
                cols.push((i, sr, cross_m(&v_parent) * sr));
                add_body(&mut c, inertia6(&ir), &v_rotor, &cols);
            }
        }
        c
    }

    /// Kinetic energy `0.5 qd^T M qd` (rotors as the model says), J.
    pub fn kinetic_energy(&mut self, q: &[f64], qd: &[f64]) -> f64 {
        let n = self.dof();
        self.mass_matrix(q);
        let mut e = 0.0;
        for i in 0..n {
            for j in 0..n {
                e += qd[i] * self.mass[(i, j)] * qd[j];
            }
        }
        0.5 * e
    }

    /// Potential energy of gravity `-sum m_i g . c_i` (zero at the base origin), J.
    pub fn potential_energy(&mut self, q: &[f64]) -> f64 {
        self.joint_poses(q);
        let g = self.model.gravity;
        self.model.joints.iter().zip(&self.poses).map(|(j, pose)| -j.body.mass * g.dot(&pose.transform_point(&j.body.com))).sum()
    }
}

/// A joint-space mass matrix that cannot be inverted: forward dynamics is undefined.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "the joint-space mass matrix is singular at q = {q:?} rad (smallest eigenvalue {smallest:.3e}, largest \
     {largest:.3e} kg m^2): {}",
    if *no_inertia {
        format!("joint '{name}' carries no inertia about its axis (every link it moves is massless or has its mass on the axis)")
    } else {
        format!("the motion of joint '{name}' is not independent of the others")
    }
)]
pub struct SingularMassMatrix {
    /// Index of the joint to blame.
    pub joint: usize,
    /// Its name.
    pub name: String,
    /// True when the joint's own diagonal entry (its subtree's inertia about its axis) is zero.
    pub no_inertia: bool,
    /// Smallest eigenvalue of `M`.
    pub smallest: f64,
    /// Largest eigenvalue of `M`.
    pub largest: f64,
    /// The configuration.
    pub q: Vec<f64>,
}

/// Relative size below which an eigenvalue of the mass matrix counts as zero.
pub const SINGULAR_RELATIVE_EIGENVALUE: f64 = 1e-12;

impl Dynamics {
    /// Checks that `M(q)` is invertible (positive definite). If not, names the joint to blame:
    /// the tip-most joint whose subtree carries no inertia about its axis (its diagonal entry
    /// of `M` is zero), else the joint with the largest share of the null direction.
    pub fn check_mass_matrix(&mut self, q: &[f64]) -> Result<(), SingularMassMatrix> {
        let m = self.mass_matrix(q).clone();
        let eig = nalgebra::SymmetricEigen::new(m.clone());
        let (imin, smallest) = eig.eigenvalues.argmin();
        let largest = eig.eigenvalues.max();
        if largest > 0.0 && smallest > SINGULAR_RELATIVE_EIGENVALUE * largest {
            return Ok(());
        }
        let n = self.dof();
        let max_diag = (0..n).map(|i| m[(i, i)]).fold(0.0_f64, f64::max);
        let zero_diag = (0..n).rev().find(|&i| m[(i, i)] <= SINGULAR_RELATIVE_EIGENVALUE * max_diag);
        let (joint, no_inertia) = match zero_diag {
            Some(i) => (i, true),
            None => {
                let v = eig.eigenvectors.column(imin);
                ((0..n).max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs())).unwrap_or(0), false)
            }
        };
        Err(SingularMassMatrix {
            joint,
            name: self.model.joints[joint].name.clone(),
            no_inertia,
            smallest,
            largest,
            q: q.to_vec(),
        })
    }
}

/// Solves `A x = b` in place for a symmetric positive definite `A` (overwritten by its
/// Cholesky factor); `b` becomes `x`. No allocation.
pub fn cholesky_solve_in_place(a: &mut DMatrix<f64>, b: &mut DVector<f64>) {
    cholesky_factor_in_place(a);
    cholesky_substitute(a, b.as_mut_slice());
}

/// Overwrites the lower triangle of the symmetric `a` with its Cholesky factor `L`
/// (`a = L L^T`). Returns `false` if `a` is not positive definite (a pivot is not positive).
/// No allocation.
pub fn cholesky_factor_in_place(a: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    let mut definite = true;
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        definite &= d > 0.0;
        let d = d.sqrt();
        a[(j, j)] = d;
        for i in j + 1..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / d;
        }
    }
    definite
}

/// Solves `L L^T x = b` in place with the factor of [`cholesky_factor_in_place`].
pub fn cholesky_substitute(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[(k, i)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
}
