//! Spatial (6-D) algebra in Featherstone's convention, angular part first, with 3-D blocks.
//!
//! Motion vectors `(omega, v)` and force vectors `(n, f)` are expressed in a link frame; `v` is
//! the velocity of the point at the frame origin and `n` the moment about the origin.

use crate::model::{Mat3, Vec3};

/// A spatial motion vector (twist or spatial acceleration).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// Angular part, rad/s (or rad/s^2).
    pub ang: Vec3,
    /// Linear part at the frame origin, m/s (or m/s^2).
    pub lin: Vec3,
}

/// A spatial force vector (wrench).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force {
    /// Moment about the frame origin, N m.
    pub ang: Vec3,
    /// Force, N.
    pub lin: Vec3,
}

impl Motion {
    /// The zero twist.
    pub const ZERO: Motion = Motion { ang: Vec3::new(0.0, 0.0, 0.0), lin: Vec3::new(0.0, 0.0, 0.0) };

    /// Motion cross product `self x m`.
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion { ang: self.ang.cross(&m.ang), lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang) }
    }

    /// Force cross product `self x* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force { ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin), lin: self.ang.cross(&f.lin) }
    }
}

impl Force {
    /// The zero wrench.
    pub const ZERO: Force = Force { ang: Vec3::new(0.0, 0.0, 0.0), lin: Vec3::new(0.0, 0.0, 0.0) };

    /// A force `force` applied at `point` (both in this frame).
    #[inline]
    pub fn at_point(force: Vec3, point: Vec3) -> Force {
        Force { ang: point.cross(&force), lin: force }
    }

    /// Power-pairing with a motion: `m . f`.
    #[inline]
    pub fn dot(&self, m: &Motion) -> f64 {
        self.ang.dot(&m.ang) + self.lin.dot(&m.lin)
    }
}

impl std::ops::Add for Force {
    type Output = Force;
    #[inline]
    fn add(self, o: Force) -> Force {
        Force { ang: self.ang + o.ang, lin: self.lin + o.lin }
    }
}

impl std::ops::Sub for Force {
    type Output = Force;
    #[inline]
    fn sub(self, o: Force) -> Force {
        Force { ang: self.ang - o.ang, lin: self.lin - o.lin }
    }
}

impl std::ops::AddAssign for Force {
    #[inline]
    fn add_assign(&mut self, o: Force) {
        self.ang += o.ang;
        self.lin += o.lin;
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    #[inline]
    fn add(self, o: Motion) -> Motion {
        Motion { ang: self.ang + o.ang, lin: self.lin + o.lin }
    }
}

/// The coordinate transform from a parent frame to a child frame: the child's orientation is
/// `E^T` and its origin is at `r` (parent coordinates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Rotation from parent to child coordinates (`E = R^T`).
    pub e: Mat3,
    /// Child origin in parent coordinates, m.
    pub r: Vec3,
}

impl Transform {
    /// The identity.
    pub const IDENTITY: Transform =
        Transform { e: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), r: Vec3::new(0.0, 0.0, 0.0) };

    /// Motion from parent to child coordinates.
    #[inline]
    pub fn motion_to_child(&self, m: &Motion) -> Motion {
        Motion { ang: self.e * m.ang, lin: self.e * (m.lin - self.r.cross(&m.ang)) }
    }

    /// Force from child to parent coordinates (the transpose transform).
    #[inline]
    pub fn force_to_parent(&self, f: &Force) -> Force {
        let lin = self.e.tr_mul(&f.lin);
        Force { ang: self.e.tr_mul(&f.ang) + self.r.cross(&lin), lin }
    }

    /// Force from parent to child coordinates.
    #[inline]
    pub fn force_to_child(&self, f: &Force) -> Force {
        Force { ang: self.e * (f.ang - self.r.cross(&f.lin)), lin: self.e * f.lin }
    }
}

/// The skew-symmetric matrix `[v]x` with `[v]x w = v x w`.
#[inline]
pub fn skew(v: &Vec3) -> Mat3 {
    Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rigid-body spatial inertia about a frame origin: mass `m`, first moment `h = m c`, and
/// rotational inertia `io` about the origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidInertia {
    /// Mass, kg.
    pub m: f64,
    /// First mass moment `m c`, kg m.
    pub h: Vec3,
    /// Rotational inertia about the frame origin, kg m^2.
    pub io: Mat3,
}

impl RigidInertia {
    /// Zero inertia.
    pub const ZERO: RigidInertia =
        RigidInertia { m: 0.0, h: Vec3::new(0.0, 0.0, 0.0), io: Mat3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) };

    /// From mass, centre of mass and inertia about the centre of mass.
    pub fn from_com(m: f64, com: &Vec3, inertia_com: &Mat3) -> RigidInertia {
        let sc = skew(com);
        RigidInertia { m, h: com * m, io: inertia_com - sc * sc * m }
    }

    /// A pure rotational inertia (a massless spinning rotor): `io` only.
    pub fn rotational(io: Mat3) -> RigidInertia {
        RigidInertia { m: 0.0, h: Vec3::zeros(), io }
    }

    /// Momentum `I v`.
    #[inline]
    pub fn mul(&self, v: &Motion) -> Force {
        Force { ang: self.io * v.ang + self.h.cross(&v.lin), lin: v.lin * self.m - self.h.cross(&v.ang) }
    }

    /// This inertia (in the child frame of `x`) expressed in the parent frame: `X^T I X`.
    #[inline]
    pub fn to_parent(&self, x: &Transform) -> RigidInertia {
        let rh = x.e.tr_mul(&self.h);
        let rio = x.e.tr_mul(&(self.io * x.e));
        // io' = R io R^T - [Rh]x[r]x - [r]x[Rh]x - m [r]x^2, with [a]x[b]x = b a^T - (a.b) I.
        let r = x.r;
        let cross_terms = r * rh.transpose() + rh * r.transpose() + (r * r.transpose()) * self.m;
        let diag = 2.0 * r.dot(&rh) + self.m * r.dot(&r);
        let mut io = rio - cross_terms;
        io[(0, 0)] += diag;
        io[(1, 1)] += diag;
        io[(2, 2)] += diag;
        RigidInertia { m: self.m, h: rh + r * self.m, io }
    }

    /// Sum of two inertias in the same frame.
    #[inline]
    pub fn add(&self, o: &RigidInertia) -> RigidInertia {
        RigidInertia { m: self.m + o.m, h: self.h + o.h, io: self.io + o.io }
    }
}

/// A general symmetric 6x6 spatial inertia (articulated-body inertia) in 3x3 blocks:
/// `[[a, b], [b^T, c]]`, mapping `(omega, v)` to `(a omega + b v, b^T omega + c v)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArticulatedInertia {
    /// Angular-angular block.
    pub a: Mat3,
    /// Angular-linear block.
    pub b: Mat3,
    /// Linear-linear block.
    pub c: Mat3,
}

impl ArticulatedInertia {
    /// From a rigid-body inertia.
    #[inline]
    pub fn from_rigid(i: &RigidInertia) -> ArticulatedInertia {
        ArticulatedInertia { a: i.io, b: skew(&i.h), c: Mat3::identity() * i.m }
    }

    /// `I v`.
    #[inline]
    pub fn mul(&self, v: &Motion) -> Force {
        Force { ang: self.a * v.ang + self.b * v.lin, lin: self.b.tr_mul(&v.ang) + self.c * v.lin }
    }

    /// `self - u u^T / d` for a force vector `u`.
    #[inline]
    pub fn sub_outer(&self, u: &Force, inv_d: f64) -> ArticulatedInertia {
        ArticulatedInertia {
            a: self.a - u.ang * u.ang.transpose() * inv_d,
            b: self.b - u.ang * u.lin.transpose() * inv_d,
            c: self.c - u.lin * u.lin.transpose() * inv_d,
        }
    }

    /// This inertia (child frame of `x`) in the parent frame: `X^T I X`.
    #[inline]
    pub fn to_parent(&self, x: &Transform) -> ArticulatedInertia {
        // Rotate the blocks to parent axes, then shift by r (see module docs for the algebra).
        let a = x.e.tr_mul(&(self.a * x.e));
        let b = x.e.tr_mul(&(self.b * x.e));
        let c = x.e.tr_mul(&(self.c * x.e));
        let sr = skew(&x.r);
        let src = sr * c;
        ArticulatedInertia { a: a - b * sr + sr * b.transpose() - src * sr, b: b + src, c }
    }

    /// In-place sum.
    #[inline]
    pub fn add_assign(&mut self, o: &ArticulatedInertia) {
        self.a += o.a;
        self.b += o.b;
        self.c += o.c;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{axis_angle, rpy_to_matrix};

    fn sample_transform() -> Transform {
        Transform { e: rpy_to_matrix([0.3, -0.2, 0.9]).transpose(), r: Vec3::new(0.1, -0.3, 0.25) }
    }

    #[test]
    fn force_transforms_preserve_power() {
        let x = sample_transform();
        let v_parent = Motion { ang: Vec3::new(0.3, -1.0, 0.2), lin: Vec3::new(0.5, 0.1, -0.7) };
        let f_child = Force { ang: Vec3::new(-0.2, 0.4, 1.1), lin: Vec3::new(2.0, -1.0, 0.3) };
        let p_child = f_child.dot(&x.motion_to_child(&v_parent));
        let p_parent = x.force_to_parent(&f_child).dot(&v_parent);
        assert!((p_child - p_parent).abs() < 1e-14);
        let back = x.force_to_child(&x.force_to_parent(&f_child));
        assert!((back.ang - f_child.ang).norm() < 1e-14 && (back.lin - f_child.lin).norm() < 1e-14);
    }

    #[test]
    fn inertia_transform_preserves_kinetic_energy() {
        let x = sample_transform();
        let i = RigidInertia::from_com(1.3, &Vec3::new(0.05, 0.02, -0.1), &(Mat3::from_diagonal(&Vec3::new(0.01, 0.02, 0.025))));
        let v_parent = Motion { ang: Vec3::new(0.3, -1.0, 0.2), lin: Vec3::new(0.5, 0.1, -0.7) };
        let v_child = x.motion_to_child(&v_parent);
        let ke_child = i.mul(&v_child).dot(&v_child);
        let ip = i.to_parent(&x);
        let ke_parent = ip.mul(&v_parent).dot(&v_parent);
        assert!((ke_child - ke_parent).abs() < 1e-14);
        let ap = ArticulatedInertia::from_rigid(&i).to_parent(&x);
        assert!((ap.mul(&v_parent).dot(&v_parent) - ke_parent).abs() < 1e-14);
        let direct = ArticulatedInertia::from_rigid(&ip);
        assert!((direct.a - ap.a).norm() < 1e-14 && (direct.b - ap.b).norm() < 1e-14 && (direct.c - ap.c).norm() < 1e-14);
    }

    #[test]
    fn rotation_about_the_axis_leaves_the_axis_fixed() {
        let axis = Vec3::new(0.0, 0.6, 0.8);
        let x = Transform { e: axis_angle(&axis, 0.7).transpose(), r: Vec3::zeros() };
        let m = x.motion_to_child(&Motion { ang: axis, lin: Vec3::zeros() });
        assert!((m.ang - axis).norm() < 1e-15);
    }
}
