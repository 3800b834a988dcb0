//! A robot assembled from a catalogue of modules, the way a modular robot is really built.
//!
//! Two kinds of catalogue entries:
//! - an actuator (joint) module ([`ModuleType`], config `[modules.NAME]`): rotor, gearbox,
//!   encoder, torque sensor, friction, motor limit, and the geometry of its housing: the joint
//!   axis and where the joint frame sits relative to the module's input flange;
//! - a link module ([`LinkType`], config `[links.NAME]`): mass properties in the joint frame
//!   of the actuator it is mounted on, and the pose of its output flange, where the next
//!   actuator's input flange is bolted.
//!
//! An assembly is an ordered list of (actuator, link, mounting orientation). The joint frame of
//! module k in the frame of link k-1 is
//!
//! `T_k = T_output(k-1) * R(mount_rpy_k) * T_joint_origin(k)`,
//!
//! with `T_output(-1)` the base mounting pose. Every link's output flange becomes a named frame
//! `<joint name>_flange`; the last one is also `tool`.
//!
//! Config keys of `[modules.NAME]`:
//!
//! | key | default | unit |
//! |---|---|---|
//! | `rotor_inertia_kgm2` | required | kg m^2 |
//! | `gear_ratio` | required | - |
//! | `motor_torque_limit_nm` | required | N m (motor side) |
//! | `continuous_torque_nm` | none | N m (output side), data-sheet rating |
//! | `max_velocity_rad_s` | none | rad/s (output side), data-sheet rating |
//! | `axis` | `[0, 0, 1]` | joint axis in the joint frame |
//! | `joint_origin` | identity | `{ xyz_m, rpy_rad }`: joint frame in the input-flange frame |
//! | `friction` | see `physics::friction` | |
//! | `torque_sensor` | see `physics::sensors` | |
//! | `encoder` | see `physics::sensors` | |
//!
//! Config keys of `[links.NAME]`: `mass_kg`, `com_m` (joint frame), `inertia_kgm2 = { ixx, iyy,
//! izz, ixy, ixz, iyz }` (about the COM, joint-frame axes), `output = { xyz_m, rpy_rad }`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::{BodyInertia, Frame, Joint, JointLimits, Mat3, Pose, RobotModel, Rotor, RotorModel, Vec3, rpy_to_matrix};
use crate::physics::friction::FrictionParams;
use crate::physics::sensors::{EncoderParams, TorqueSensorParams};

fn z_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// A rigid placement `{ xyz_m, rpy_rad }` (URDF convention `R = Rz Ry Rx`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Placement {
    /// Translation, m.
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub rpy_rad: [f64; 3],
}

impl Placement {
    /// As a pose.
    pub fn pose(&self) -> Pose {
        Pose::from_xyz_rpy(self.xyz_m, self.rpy_rad)
    }

    fn is_finite(&self) -> bool {
        self.xyz_m.iter().chain(&self.rpy_rad).all(|v| v.is_finite())
    }
}

/// An actuator module type. See the module documentation for the keys.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ModuleType {
    /// Rotor inertia I_m, kg m^2.
    pub rotor_inertia_kgm2: f64,
    /// Gear ratio gamma.
    pub gear_ratio: f64,
    /// Motor torque limit, N m (motor side).
    pub motor_torque_limit_nm: f64,
    /// Continuous (thermal) torque rating at the output, N m (data sheet; `mrm init` sizes
    /// modules with it, `mrm validate` prints it). Not enforced by the plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub continuous_torque_nm: Option<f64>,
    /// Maximum output speed, rad/s (data sheet; printed beside the URDF's velocity limit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_velocity_rad_s: Option<f64>,
    /// Joint axis in the joint frame (normalised).
    #[serde(default = "z_axis")]
    pub axis: [f64; 3],
    /// Joint frame in the input-flange frame.
    #[serde(default)]
    pub joint_origin: Placement,
    /// True friction (motor side).
    #[serde(default)]
    pub friction: FrictionParams,
    /// Joint torque sensor.
    #[serde(default)]
    pub torque_sensor: TorqueSensorParams,
    /// Position encoder.
    #[serde(default)]
    pub encoder: EncoderParams,
}

/// Inertia tensor components about the COM, kg m^2.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InertiaTensor {
    /// kg m^2.
    pub ixx: f64,
    /// kg m^2.
    pub iyy: f64,
    /// kg m^2.
    pub izz: f64,
    /// kg m^2.
    #[serde(default)]
    pub ixy: f64,
    /// kg m^2.
    #[serde(default)]
    pub ixz: f64,
    /// kg m^2.
    #[serde(default)]
    pub iyz: f64,
}

impl InertiaTensor {
    /// As a symmetric matrix.
    pub fn matrix(&self) -> Mat3 {
        Mat3::new(self.ixx, self.ixy, self.ixz, self.ixy, self.iyy, self.iyz, self.ixz, self.iyz, self.izz)
    }
}

/// A link module type. See the module documentation for the keys.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LinkType {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass in the joint frame, m.
    pub com_m: [f64; 3],
    /// Inertia about the COM, joint-frame axes.
    pub inertia_kgm2: InertiaTensor,
    /// Output flange in the joint frame.
    #[serde(default)]
    pub output: Placement,
}

/// One module instance of an assembly.
#[derive(Clone, Debug)]
pub struct ModuleInstance<'a> {
    /// Joint name.
    pub name: String,
    /// The actuator.
    pub module: &'a ModuleType,
    /// The link mounted on it.
    pub link: &'a LinkType,
    /// Mounting orientation on the previous output flange, rad.
    pub mount_rpy_rad: [f64; 3],
}

/// Why an assembly cannot be built: `index` is the module instance, `key` the offending key
/// inside its module or link type (or instance).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("module {index} ('{name}'): {key}: {message}")]
pub struct AssemblyError {
    /// Position in the assembly.
    pub index: usize,
    /// Instance name.
    pub name: String,
    /// `module.<key>`, `link.<key>` or `mount_rpy_rad`.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

/// Builds the chain. `base` is the pose of the first input flange in the world.
pub fn assemble(
    robot_name: &str,
    base: &Placement,
    instances: &[ModuleInstance<'_>],
    gravity: Vec3,
    rotor_model: RotorModel,
) -> Result<RobotModel, AssemblyError> {
    let fail = |index: usize, key: &str, message: String| AssemblyError {
        index,
        name: instances[index].name.clone(),
        key: key.to_string(),
        message,
    };
    if instances.is_empty() {
        return Err(AssemblyError {
            index: 0,
            name: String::new(),
            key: "joint".into(),
            message: "an assembly needs at least one module".into(),
        });
    }
    if !base.is_finite() {
        return Err(fail(0, "base", "base placement must be finite".into()));
    }
    let mut joints = Vec::with_capacity(instances.len());
    let mut frames = Vec::new();
    let mut previous_output = base.pose();
    for (k, inst) in instances.iter().enumerate() {
        let m = inst.module;
        let l = inst.link;
        for (key, v) in [
            ("module.rotor_inertia_kgm2", m.rotor_inertia_kgm2),
            ("module.gear_ratio", m.gear_ratio),
            ("module.motor_torque_limit_nm", m.motor_torque_limit_nm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(fail(k, key, format!("must be a finite number > 0, got {v}")));
            }
        }
        let axis = Vec3::from(m.axis);
        if !axis.iter().all(|v| v.is_finite()) || axis.norm() < 1e-9 {
            return Err(fail(k, "module.axis", format!("must be a non-zero finite vector, got {:?}", m.axis)));
        }
        if !m.joint_origin.is_finite() {
            return Err(fail(k, "module.joint_origin", "must be finite".into()));
        }
        if !inst.mount_rpy_rad.iter().all(|v| v.is_finite()) {
            return Err(fail(k, "mount_rpy_rad", "must be finite".into()));
        }
        if !l.output.is_finite() {
            return Err(fail(k, "link.output", "must be finite".into()));
        }
        let body = BodyInertia { mass: l.mass_kg, com: Vec3::from(l.com_m), inertia_com: l.inertia_kgm2.matrix() };
        body.validate_solid().map_err(|p| {
            let key = match p {
                super::InertiaProblem::NonPositiveMass { .. } | super::InertiaProblem::NegativeMass { .. } => "link.mass_kg",
                super::InertiaProblem::NotFinite { what: "centre of mass" } => "link.com_m",
                super::InertiaProblem::NotFinite { what: "mass" } => "link.mass_kg",
                _ => "link.inertia_kgm2",
            };
            fail(k, key, p.to_string())
        })?;
        let mount = Pose { rotation: rpy_to_matrix(inst.mount_rpy_rad), translation: Vec3::zeros() };
        let placement = previous_output.compose(&mount).compose(&m.joint_origin.pose());
        let rotor = Rotor { inertia_kgm2: m.rotor_inertia_kgm2, gear_ratio: m.gear_ratio };
        joints.push(Joint {
            name: inst.name.clone(),
            link_name: format!("{}_link", inst.name),
            placement,
            axis: axis / axis.norm(),
            body,
            rotor,
            limits: JointLimits { effort_nm: m.motor_torque_limit_nm * m.gear_ratio, ..Default::default() },
        });
        let output = l.output.pose();
        frames.push(Frame { name: format!("{}_flange", inst.name), joint: Some(k), placement: output });
        previous_output = output;
    }
    frames.push(Frame { name: "tool".into(), joint: Some(instances.len() - 1), placement: previous_output });
    Ok(RobotModel {
        name: robot_name.to_string(),
        base_link: "base".into(),
        joints,
        frames,
        gravity,
        rotor_model,
        balanced_inertias: Vec::new(),
    })
}
