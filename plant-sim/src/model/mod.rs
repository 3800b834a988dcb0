//! The robot model: a serial chain of revolute joint modules.
//!
//! A [`RobotModel`] is what both loaders produce: [`urdf`] reads a URDF description,
//! [`assembly`] builds a model from a catalogue of module types and an ordered list of module
//! instances. Everything downstream (dynamics, plant, `mrm dynamics`) sees only this type.
//!
//! Conventions (the same as URDF and Pinocchio):
//! - every moving link frame coincides with its joint frame; at `q = 0` the joint frame's pose
//!   in the parent joint frame is [`Joint::placement`], then the joint rotates by `q` about
//!   [`Joint::axis`] (a unit vector in the joint frame);
//! - the centre of mass and the inertia (about the COM, link-frame axes) are expressed in the
//!   link frame;
//! - SI units throughout: m, kg, kg m^2, rad.

pub mod assembly;
mod balance;
mod problem;
pub mod urdf;

pub use problem::{JointProblem, ModelProblem};

use nalgebra::{Matrix3, Rotation3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

/// 3-vector of f64.
pub type Vec3 = Vector3<f64>;
/// 3x3 matrix of f64.
pub type Mat3 = Matrix3<f64>;

/// A rigid transform: `p_parent = rotation * p_child + translation`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Orientation of the child frame in the parent frame (columns are the child axes).
    pub rotation: Mat3,
    /// Origin of the child frame in parent coordinates, m.
    pub translation: Vec3,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose =
        Pose { rotation: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), translation: Vector3::new(0.0, 0.0, 0.0) };

    /// The URDF `<origin xyz rpy>` convention: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
        Pose { rotation: rpy_to_matrix(rpy), translation: Vec3::from(xyz) }
    }

    /// `self * other`: the pose of `other`'s child in `self`'s parent frame.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose { rotation: self.rotation * other.rotation, translation: self.rotation * other.translation + self.translation }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose {
        let rt = self.rotation.transpose();
        Pose { rotation: rt, translation: -(rt * self.translation) }
    }

    /// Maps a point from child to parent coordinates.
    pub fn transform_point(&self, p: &Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }
}

/// `R = Rz(yaw) Ry(pitch) Rx(roll)` (URDF, ROS).
pub fn rpy_to_matrix([roll, pitch, yaw]: [f64; 3]) -> Mat3 {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    Mat3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// Rotation by `angle` about the unit vector `axis` (Rodrigues' formula).
#[inline]
pub fn axis_angle(axis: &Vec3, angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    let (x, y, z) = (axis.x, axis.y, axis.z);
    Mat3::new(
        t * x * x + c,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        t * y * y + c,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        t * z * z + c,
    )
}

/// Mass properties of a rigid body, expressed in its link frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyInertia {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: Vec3,
    /// Inertia tensor about the centre of mass, link-frame axes, kg m^2.
    pub inertia_com: Mat3,
}

/// Relative tolerance of the principal-moment checks of [`BodyInertia::validate`]: a negative
/// principal moment or a triangle-inequality violation smaller than this fraction of the
/// largest principal moment is rounding, not physics. Published descriptions print inertias
/// with 4 to 6 significant digits (rounding of each entry up to 5e-4 relative); the smallest
/// genuine slack seen in the corpus of real arms (`plant-sim/tests/fixtures/urdf_corpus`) is
/// +5.5e-5, the only violation -2.5e-2 (a real defect, refused).
pub const INERTIA_RELATIVE_TOLERANCE: f64 = 1e-3;

/// Why a set of mass properties is not physical.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InertiaProblem {
    /// Magnitudes beyond any manipulator link (see [`BodyInertia::check_plausible`]).
    #[error(
        "mass {mass} kg, centre of mass {com:?} m or inertia (largest entry {largest_inertia} kg m^2) beyond what a \
         manipulator link can be (<= {MAX_MASS_KG} kg, {MAX_LENGTH_M} m, {MAX_INERTIA_KGM2} kg m^2)"
    )]
    Implausible {
        /// Mass, kg.
        mass: f64,
        /// Centre of mass, m.
        com: [f64; 3],
        /// Largest inertia entry, kg m^2.
        largest_inertia: f64,
    },
    /// A value is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which quantity.
        what: &'static str,
    },
    /// Mass is negative.
    #[error("mass {mass} kg is negative")]
    NegativeMass {
        /// The offending mass.
        mass: f64,
    },
    /// Mass is zero or negative where a solid body is required (a link module of a catalogue).
    #[error("mass {mass} kg is not positive")]
    NonPositiveMass {
        /// The offending mass.
        mass: f64,
    },
    /// A principal moment is negative beyond [`INERTIA_RELATIVE_TOLERANCE`].
    #[error("inertia tensor has a negative principal moment (principal moments {moments:?} kg m^2)")]
    NegativeMoment {
        /// Principal moments, ascending.
        moments: [f64; 3],
    },
    /// The inertia tensor is not positive definite where a solid body is required.
    #[error("inertia tensor is not positive definite (principal moments {moments:?} kg m^2)")]
    NotPositiveDefinite {
        /// Principal moments, ascending.
        moments: [f64; 3],
    },
    /// Principal moments violate `I_a + I_b >= I_c` beyond [`INERTIA_RELATIVE_TOLERANCE`].
    #[error(
        "inertia tensor violates the triangle inequality: principal moments {moments:?} kg m^2, \
         I1 + I2 - I3 = {slack:.3e} of I3, beyond the rounding tolerance {tolerance:e} (no rigid body has I1 + I2 < I3)"
    )]
    TriangleInequality {
        /// Principal moments, ascending.
        moments: [f64; 3],
        /// `(I1 + I2 - I3) / I3`.
        slack: f64,
        /// The tolerance applied.
        tolerance: f64,
    },
}

impl BodyInertia {
    /// A body with no mass (used while merging fixed links).
    pub const ZERO: BodyInertia = BodyInertia {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        inertia_com: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// Principal moments of the (symmetrised) tensor about the COM, ascending.
    pub fn principal_moments(&self) -> [f64; 3] {
        let sym = 0.5 * (self.inertia_com + self.inertia_com.transpose());
        let mut m: Vec<f64> = SymmetricEigen::new(sym).eigenvalues.iter().copied().collect();
        m.sort_by(f64::total_cmp);
        [m[0], m[1], m[2]]
    }

    /// Checks the mass properties the way the URDF specification defines them (and Pinocchio
    /// reads them): finite, mass >= 0 (zero: a massless frame link), the tensor positive
    /// semi-definite (zero: a point mass) with principal moments obeying the triangle
    /// inequality, both within [`INERTIA_RELATIVE_TOLERANCE`] of the largest moment.
    pub fn validate(&self) -> Result<(), InertiaProblem> {
        if !self.mass.is_finite() {
            return Err(InertiaProblem::NotFinite { what: "mass" });
        }
        if self.com.iter().any(|v| !v.is_finite()) {
            return Err(InertiaProblem::NotFinite { what: "centre of mass" });
        }
        if self.inertia_com.iter().any(|v| !v.is_finite()) {
            return Err(InertiaProblem::NotFinite { what: "inertia tensor" });
        }
        if self.mass < 0.0 {
            return Err(InertiaProblem::NegativeMass { mass: self.mass });
        }
        let moments = self.principal_moments();
        let scale = moments[2].abs();
        if scale == 0.0 {
            return Ok(()); // a point mass or a massless frame
        }
        let tolerance = INERTIA_RELATIVE_TOLERANCE;
        if moments[0] < -tolerance * scale {
            return Err(InertiaProblem::NegativeMoment { moments });
        }
        let slack = (moments[0] + moments[1] - moments[2]) / scale;
        if slack < -tolerance {
            return Err(InertiaProblem::TriangleInequality { moments, slack, tolerance });
        }
        Ok(())
    }

    /// [`validate`](Self::validate), and a solid body: positive mass and a positive-definite
    /// tensor. For link modules of a catalogue, where a zero is a typo, not a frame.
    pub fn validate_solid(&self) -> Result<(), InertiaProblem> {
        self.validate()?;
        if self.mass <= 0.0 {
            return Err(InertiaProblem::NonPositiveMass { mass: self.mass });
        }
        let moments = self.principal_moments();
        if moments[0] <= 1e-12 * moments[2].abs().max(f64::MIN_POSITIVE) {
            return Err(InertiaProblem::NotPositiveDefinite { moments });
        }
        Ok(())
    }

    /// Checks that the magnitudes are those of a manipulator link (mass <= [`MAX_MASS_KG`],
    /// centre of mass within [`MAX_LENGTH_M`], inertia entries <= [`MAX_INERTIA_KGM2`]). Beyond
    /// these the dynamics lose every digit: found by `tests/urdf_fuzz.rs`, where a length of
    /// 9e28 m made the mass matrix singular in floating point.
    pub fn check_plausible(&self) -> Result<(), InertiaProblem> {
        if self.mass > MAX_MASS_KG || self.com.amax() > MAX_LENGTH_M || self.inertia_com.amax() > MAX_INERTIA_KGM2 {
            return Err(InertiaProblem::Implausible {
                mass: self.mass,
                com: [self.com.x, self.com.y, self.com.z],
                largest_inertia: self.inertia_com.amax(),
            });
        }
        Ok(())
    }

    /// The same body seen from a parent frame, with `pose` the body frame in that parent.
    pub fn transformed(&self, pose: &Pose) -> BodyInertia {
        BodyInertia {
            mass: self.mass,
            com: pose.transform_point(&self.com),
            inertia_com: pose.rotation * self.inertia_com * pose.rotation.transpose(),
        }
    }

    /// Combines two bodies expressed in the same frame into one rigid body. Massless bodies
    /// keep their tensor (a rotational inertia without mass, which URDF allows).
    pub fn merged(&self, other: &BodyInertia) -> BodyInertia {
        let mass = self.mass + other.mass;
        let com = if mass > 0.0 { (self.com * self.mass + other.com * other.mass) / mass } else { self.com };
        let shift = |b: &BodyInertia| {
            let d = b.com - com;
            b.inertia_com + b.mass * (Mat3::identity() * d.dot(&d) - d * d.transpose())
        };
        BodyInertia { mass, com, inertia_com: shift(self) + shift(other) }
    }
}

/// The rotor (motor) of a joint module: what the gearbox reflects into the joint.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rotor {
    /// Rotor moment of inertia about its spin axis, I_m (kg m^2).
    pub inertia_kgm2: f64,
    /// Gear ratio gamma (motor turns per joint turn), dimensionless, > 0.
    pub gear_ratio: f64,
}

impl Rotor {
    /// No rotor: zero inertia, gear ratio 1.
    pub const NONE: Rotor = Rotor { inertia_kgm2: 0.0, gear_ratio: 1.0 };

    /// The reflected inertia (armature) `I_m gamma^2`, kg m^2.
    pub fn armature(&self) -> f64 {
        self.inertia_kgm2 * self.gear_ratio * self.gear_ratio
    }
}

/// How the rotors enter the rigid-body dynamics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RotorModel {
    /// Rotors ignored: the bare link dynamics.
    None,
    /// The simple model (Pinocchio's `armature`): `I_m gamma^2` added to the diagonal of M,
    /// no gyroscopic rotor/link coupling.
    #[default]
    Armature,
    /// The physically consistent model of docs/physics.md, "Rotor models": rotor i is a body on link i-1 spinning at
    /// (angular velocity of link i-1) + gamma_i qd_i about the joint axis; its kinetic energy
    /// gives the armature plus the coupling terms z_i of the paper's eq. (4). Conserves energy.
    Exact,
}

/// Position, velocity and effort limits of a joint (URDF `<limit>`).
///
/// In JSON (which has no infinity) an absent limit is `null`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointLimits {
    /// Lower position limit, rad (`-inf` if none).
    #[serde(with = "unbounded::lower")]
    pub lower_rad: f64,
    /// Upper position limit, rad (`+inf` if none).
    #[serde(with = "unbounded::upper")]
    pub upper_rad: f64,
    /// Velocity limit, rad/s (`+inf` if none).
    #[serde(with = "unbounded::upper")]
    pub velocity_rad_s: f64,
    /// Link-side effort limit, N m (`+inf` if none).
    #[serde(with = "unbounded::upper")]
    pub effort_nm: f64,
}

/// `null` in JSON for an infinite (absent) limit.
mod unbounded {
    use serde::{Deserialize, Deserializer, Serializer};

    fn ser<S: Serializer>(v: f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() { s.serialize_some(&v) } else { s.serialize_none() }
    }

    pub mod upper {
        use super::*;
        pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
            ser(*v, s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
            Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
        }
    }

    pub mod lower {
        use super::*;
        pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
            ser(*v, s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
            Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NEG_INFINITY))
        }
    }
}

impl Default for JointLimits {
    fn default() -> Self {
        JointLimits {
            lower_rad: f64::NEG_INFINITY,
            upper_rad: f64::INFINITY,
            velocity_rad_s: f64::INFINITY,
            effort_nm: f64::INFINITY,
        }
    }
}

/// One revolute joint and the rigid body (link) it moves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    /// Joint name (URDF joint name or module instance name).
    pub name: String,
    /// Name of the link this joint moves (its child link).
    pub link_name: String,
    /// Pose of the joint frame in the parent joint frame (base frame for the first joint) at q = 0.
    pub placement: Pose,
    /// Unit rotation axis in the joint frame.
    pub axis: Vec3,
    /// Mass properties of the moved link (fixed links below it merged in), link frame.
    pub body: BodyInertia,
    /// The joint module's rotor.
    pub rotor: Rotor,
    /// Limits.
    pub limits: JointLimits,
}

/// A named frame rigidly attached to a link (or the base), e.g. a tool flange or `ee_link`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Frame (link) name.
    pub name: String,
    /// Index of the joint whose link carries the frame; `None` for the base.
    pub joint: Option<usize>,
    /// Pose of the frame in that link's frame.
    pub placement: Pose,
}

/// A fixed-base serial chain of revolute joints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotModel {
    /// Robot name.
    pub name: String,
    /// Name of the base (root) link.
    pub base_link: String,
    /// Moving joints in chain order, base to tip.
    pub joints: Vec<Joint>,
    /// Fixed frames (links merged into their parents), e.g. `ee_link`.
    pub frames: Vec<Frame>,
    /// Gravity in the base frame, m/s^2.
    pub gravity: Vec3,
    /// How rotors enter the dynamics.
    pub rotor_model: RotorModel,
    /// Links whose inertia was balanced on request (`[robot] balance_inertia`): what changed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub balanced_inertias: Vec<String>,
}

/// Largest link mass [`RobotModel::check_physical`] accepts, kg.
pub const MAX_MASS_KG: f64 = 1e5;
/// Largest distance of a joint origin, frame or centre of mass from its parent frame, m.
pub const MAX_LENGTH_M: f64 = 100.0;
/// Largest inertia tensor entry of a link or rotor, kg m^2.
pub const MAX_INERTIA_KGM2: f64 = 1e5;
/// Largest gear ratio.
pub const MAX_GEAR_RATIO: f64 = 1e5;

impl RobotModel {
    /// Number of moving joints (degrees of freedom).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Index of the joint with this name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Checks that the model is physical: every link's mass properties valid (positive mass,
    /// positive-definite inertia obeying the triangle inequality), unit finite axes, finite
    /// rigid placements (orthonormal rotations), non-negative rotor inertias, positive gear
    /// ratios, finite gravity. Returns the first problem, naming the joint. The loaders refuse
    /// anything this refuses; the fuzz tests (`tests/urdf_fuzz.rs`) hold them to it.
    pub fn check_physical(&self) -> Result<(), ModelProblem> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let rigid = |p: &Pose| {
            finite(p.rotation.as_slice())
                && finite(p.translation.as_slice())
                && (p.rotation.transpose() * p.rotation - Mat3::identity()).abs().max() < 1e-6
                && (p.rotation.determinant() - 1.0).abs() < 1e-6
        };
        if !finite(self.gravity.as_slice()) {
            return Err(ModelProblem::Gravity([self.gravity.x, self.gravity.y, self.gravity.z]));
        }
        let plausible = |p: &Pose| p.translation.amax() <= MAX_LENGTH_M;
        for j in &self.joints {
            let at = |problem: JointProblem| ModelProblem::Joint { joint: j.name.clone(), problem };
            let link = |source: InertiaProblem| at(JointProblem::Link { link: j.link_name.clone(), source });
            j.body.validate().map_err(link)?;
            j.body.check_plausible().map_err(link)?;
            if !plausible(&j.placement) {
                let t = j.placement.translation;
                return Err(at(JointProblem::FarOrigin([t.x, t.y, t.z])));
            }
            if j.rotor.inertia_kgm2 > MAX_INERTIA_KGM2 || j.rotor.gear_ratio > MAX_GEAR_RATIO {
                return Err(at(JointProblem::HugeRotor { inertia_kgm2: j.rotor.inertia_kgm2, gear_ratio: j.rotor.gear_ratio }));
            }
            if !finite(j.axis.as_slice()) || (j.axis.norm() - 1.0).abs() > 1e-9 {
                return Err(at(JointProblem::Axis(j.axis)));
            }
            if !rigid(&j.placement) {
                return Err(at(JointProblem::NotRigid));
            }
            if !(j.rotor.inertia_kgm2.is_finite() && j.rotor.inertia_kgm2 >= 0.0) {
                return Err(at(JointProblem::RotorInertia(j.rotor.inertia_kgm2)));
            }
            if !(j.rotor.gear_ratio.is_finite() && j.rotor.gear_ratio > 0.0) {
                return Err(at(JointProblem::GearRatio(j.rotor.gear_ratio)));
            }
        }
        for f in &self.frames {
            if !rigid(&f.placement) || !plausible(&f.placement) {
                return Err(ModelProblem::Frame(f.name.clone()));
            }
        }
        Ok(())
    }

    /// A named fixed frame.
    pub fn frame(&self, name: &str) -> Option<&Frame> {
        self.frames.iter().find(|f| f.name == name)
    }

    /// Sets every joint's rotor (the `--rotor-inertia/--gear-ratio` of `mrm dynamics`).
    pub fn with_uniform_rotor(mut self, rotor: Rotor) -> Self {
        for j in &mut self.joints {
            j.rotor = rotor;
        }
        self
    }

    /// The same model with another rotor model.
    pub fn with_rotor_model(mut self, rotor_model: RotorModel) -> Self {
        self.rotor_model = rotor_model;
        self
    }

    /// Rotor axis of joint `i` in the frame of link `i - 1` (the base for `i = 0`): the rotor's
    /// stator is fixed in the previous link and spins about the joint axis.
    pub fn rotor_axis_in_parent(&self, i: usize) -> Vec3 {
        let j = &self.joints[i];
        j.placement.rotation * j.axis
    }
}

/// Rotation matrix from a unit quaternion (x, y, z, w); used by tests and reports.
pub fn quaternion_to_matrix([x, y, z, w]: [f64; 4]) -> Mat3 {
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
    *Rotation3::from(q).matrix()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_matches_composition_of_elementary_rotations() {
        let rpy = [0.3, -0.7, 1.1];
        let r = rpy_to_matrix(rpy);
        let rx = axis_angle(&Vec3::x(), rpy[0]);
        let ry = axis_angle(&Vec3::y(), rpy[1]);
        let rz = axis_angle(&Vec3::z(), rpy[2]);
        assert!((r - rz * ry * rx).norm() < 1e-14);
    }

    #[test]
    fn axis_angle_is_a_rotation_about_the_axis() {
        let axis = Vec3::new(0.6, 0.0, 0.8);
        let r = axis_angle(&axis, 0.9);
        assert!((r * axis - axis).norm() < 1e-15);
        assert!((r.transpose() * r - Mat3::identity()).norm() < 1e-14);
        assert!((r.determinant() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn pose_inverse_composes_to_identity() {
        let p = Pose::from_xyz_rpy([0.1, -0.2, 0.3], [0.4, 0.5, -0.6]);
        let i = p.compose(&p.inverse());
        assert!((i.rotation - Mat3::identity()).norm() < 1e-14);
        assert!(i.translation.norm() < 1e-15);
    }

    #[test]
    fn absent_limits_round_trip_through_json() {
        let l = JointLimits { lower_rad: f64::NEG_INFINITY, upper_rad: 2.0, ..Default::default() };
        let text = serde_json::to_string(&l).unwrap();
        assert_eq!(text, r#"{"lower_rad":null,"upper_rad":2.0,"velocity_rad_s":null,"effort_nm":null}"#);
        assert_eq!(serde_json::from_str::<JointLimits>(&text).unwrap(), l);
    }

    fn diag(mass: f64, d: [f64; 3]) -> BodyInertia {
        BodyInertia { mass, com: Vec3::zeros(), inertia_com: Mat3::from_diagonal(&Vec3::from(d)) }
    }

    #[test]
    fn a_thin_rod_is_a_urdf_body_but_not_a_solid_catalogue_link() {
        let rod = diag(1.0, [0.0, 1.0, 1.0]);
        assert_eq!(rod.validate(), Ok(()), "positive semi-definite: accepted as URDF and Pinocchio do");
        assert!(matches!(rod.validate_solid(), Err(InertiaProblem::NotPositiveDefinite { .. })));
    }

    #[test]
    fn massless_frames_and_point_masses_are_accepted_negative_values_are_not() {
        assert_eq!(BodyInertia::ZERO.validate(), Ok(()));
        assert_eq!(diag(1e-9, [0.0; 3]).validate(), Ok(()), "SO-101's gripper_frame_link");
        assert_eq!(diag(0.1, [0.0; 3]).validate(), Ok(()), "Talos's wrist_left_ft_link: a point mass");
        assert!(matches!(diag(0.0, [0.0; 3]).validate_solid(), Err(InertiaProblem::NonPositiveMass { .. })));
        assert!(matches!(diag(-1.0, [1.0; 3]).validate(), Err(InertiaProblem::NegativeMass { .. })));
        assert!(matches!(diag(1.0, [-0.01, 1.0, 1.0]).validate(), Err(InertiaProblem::NegativeMoment { .. })));
        // Round-off of a rank-deficient tensor is not a negative moment.
        assert_eq!(diag(1.0, [-1e-9, 1.0, 1.0]).validate(), Ok(()));
    }

    #[test]
    fn triangle_inequality_is_checked_with_the_documented_rounding_tolerance() {
        let tol = INERTIA_RELATIVE_TOLERANCE;
        assert!(matches!(diag(1.0, [0.1, 0.1, 0.3]).validate(), Err(InertiaProblem::TriangleInequality { .. })));
        assert_eq!(diag(1.0, [0.1, 0.2, 0.3]).validate(), Ok(()), "a flat plate: I1 + I2 = I3");
        // Just inside and just outside the tolerance, relative to the largest moment.
        assert_eq!(diag(1.0, [0.1, 0.2 - 0.3 * tol * 0.99, 0.3]).validate(), Ok(()));
        let outside = diag(1.0, [0.1, 0.2 - 0.3 * tol * 1.01, 0.3]).validate();
        assert!(matches!(outside, Err(InertiaProblem::TriangleInequality { .. })), "{outside:?}");
        // Talos's gripper_left_motor_single_link (example-robot-data): 2.5 % violation.
        let talos = diag(0.14765, [7.86269902e-05, 1.47497311e-04, 2.31875699e-04]);
        assert!(matches!(talos.validate(), Err(InertiaProblem::TriangleInequality { .. })));
    }

    #[test]
    fn merging_keeps_the_tensor_of_a_massless_body() {
        let spinning = BodyInertia { mass: 0.0, com: Vec3::zeros(), inertia_com: Mat3::identity() * 1e-3 };
        let m = BodyInertia::ZERO.merged(&spinning);
        assert_eq!(m.mass, 0.0);
        assert!((m.inertia_com - Mat3::identity() * 1e-3).norm() < 1e-18);
    }

    #[test]
    fn merging_two_point_like_bodies_gives_the_parallel_axis_inertia() {
        let small = Mat3::identity() * 1e-6;
        let a = BodyInertia { mass: 1.0, com: Vec3::new(-1.0, 0.0, 0.0), inertia_com: small };
        let b = BodyInertia { mass: 1.0, com: Vec3::new(1.0, 0.0, 0.0), inertia_com: small };
        let m = a.merged(&b);
        assert_eq!(m.mass, 2.0);
        assert!(m.com.norm() < 1e-15);
        // Two unit masses at +-1 m on x: I_yy = I_zz = 2, I_xx = 0 (plus the small parts).
        assert!((m.inertia_com[(1, 1)] - (2.0 + 2e-6)).abs() < 1e-12);
        assert!((m.inertia_com[(0, 0)] - 2e-6).abs() < 1e-12);
    }
}
