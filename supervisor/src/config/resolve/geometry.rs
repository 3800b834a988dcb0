//! `[robot]` and `[links]`: the robot model, from a URDF (its joints matched to the `[[joint]]`
//! entries, rotors from their modules) or from a module assembly.

use std::path::Path;

use plant_sim::model::assembly::{ModuleInstance, ModuleType, assemble};
use plant_sim::model::urdf::{UrdfError, UrdfOptions, load_urdf_with};
use plant_sim::model::{RobotModel, Rotor, Vec3};

use super::Ctx;
use crate::config::error::{self, ConfigError};
use crate::config::{AssemblyConfig, JointConfig};

/// The robot model of the configuration.
pub(super) fn model(cx: &Ctx<'_>) -> Result<RobotModel, ConfigError> {
    let robot = &cx.config.robot;
    match (&robot.urdf, &robot.assembly) {
        (Some(_), Some(_)) => Err(cx.at("robot", "give either `urdf` or `[robot.assembly]`, not both")),
        (None, None) => Err(cx.at("robot", "needs `urdf = \"FILE\"` or a `[robot.assembly]` table")),
        (Some(urdf), None) => from_urdf(cx, urdf),
        (None, Some(asm)) => from_assembly(cx, asm),
    }
}

/// Joint `i`'s module type.
fn module_of<'c>(cx: &Ctx<'c>, i: usize, j: &JointConfig) -> Result<&'c ModuleType, ConfigError> {
    cx.config.modules.get(&j.module).ok_or_else(|| {
        let names: Vec<&str> = cx.config.modules.keys().map(String::as_str).collect();
        cx.hinted(
            &format!("joint[{i}].module"),
            format!(
                "no module type `{}` in [modules] (defined: {})",
                j.module,
                if names.is_empty() { "none".into() } else { names.join(", ") }
            ),
            error::did_you_mean(&j.module, names.iter().copied()),
        )
    })
}

fn from_urdf(cx: &Ctx<'_>, urdf: &str) -> Result<RobotModel, ConfigError> {
    let c = cx.config;
    let file = cx.path.parent().unwrap_or(Path::new(".")).join(urdf);
    let options = UrdfOptions { locked_joints: c.robot.locked_joints.clone(), balance_inertia: c.robot.balance_inertia };
    let mut model = load_urdf_with(&file, &options).map_err(|source| match source {
        UrdfError::UnknownLockedJoint { joint, joints, .. } => cx.hinted(
            &format!("robot.locked_joints.{joint}"),
            format!("{urdf} has no joint `{joint}` (joints: {})", joints.join(", ")),
            error::did_you_mean(&joint, joints.iter().map(String::as_str)),
        ),
        source => ConfigError::Urdf { config: cx.path.to_path_buf(), key: "robot.urdf".into(), source },
    })?;
    if model.dof() != c.joints.len() {
        let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
        return Err(cx.at(
            "joint",
            format!("{} [[joint]] entries, but {urdf} has {} moving joints ({})", c.joints.len(), model.dof(), names.join(", ")),
        ));
    }
    for (i, j) in c.joints.iter().enumerate() {
        if let Some(name) = &j.name
            && *name != model.joints[i].name
        {
            return Err(cx.at(
                &format!("joint[{i}].name"),
                format!("`{name}` does not match moving joint {i} of the URDF, `{}`", model.joints[i].name),
            ));
        }
        if j.link.is_some() || j.mount_rpy_rad.is_some() {
            return Err(
                cx.at(&format!("joint[{i}]"), "`link` and `mount_rpy_rad` are for assemblies; the URDF gives the geometry")
            );
        }
        let m = module_of(cx, i, j)?;
        model.joints[i].rotor = Rotor { inertia_kgm2: m.rotor_inertia_kgm2, gear_ratio: m.gear_ratio };
    }
    model.name = c.robot.name.clone().unwrap_or_else(|| c.name.clone());
    model.gravity = Vec3::from(c.plant.gravity_m_s2);
    model.rotor_model = c.plant.rotor_model;
    Ok(model)
}

fn from_assembly(cx: &Ctx<'_>, asm: &AssemblyConfig) -> Result<RobotModel, ConfigError> {
    let c = cx.config;
    if !c.robot.locked_joints.is_empty() {
        return Err(cx.at("robot.locked_joints", "locks joints of a URDF; an assembly has only the joints it lists"));
    }
    let mut instances = Vec::with_capacity(c.joints.len());
    let mut seen = std::collections::HashSet::new();
    for (i, j) in c.joints.iter().enumerate() {
        let name = j.name.clone().ok_or_else(|| cx.at(&format!("joint[{i}]"), "assembly joints need a `name`"))?;
        if !seen.insert(name.clone()) {
            return Err(cx.at(&format!("joint[{i}].name"), format!("a joint named `{name}` already exists")));
        }
        let module = module_of(cx, i, j)?;
        let link_name =
            j.link.as_ref().ok_or_else(|| cx.at(&format!("joint[{i}]"), "assembly joints need a `link` (a key of [links])"))?;
        let link = c.links.get(link_name).ok_or_else(|| {
            let names: Vec<&str> = c.links.keys().map(String::as_str).collect();
            cx.hinted(
                &format!("joint[{i}].link"),
                format!("no link type `{link_name}` in [links]"),
                error::did_you_mean(link_name, names.iter().copied()),
            )
        })?;
        instances.push(ModuleInstance { name, module, link, mount_rpy_rad: j.mount_rpy_rad.unwrap_or([0.0; 3]) });
    }
    let robot_name = c.robot.name.clone().unwrap_or_else(|| c.name.clone());
    assemble(&robot_name, &asm.base, &instances, Vec3::from(c.plant.gravity_m_s2), c.plant.rotor_model).map_err(|e| {
        let j = &c.joints[e.index];
        let key = if let Some(k) = e.key.strip_prefix("module.") {
            format!("modules.{}.{k}", j.module)
        } else if let Some(k) = e.key.strip_prefix("link.") {
            format!("links.{}.{k}", j.link.as_deref().unwrap_or("?"))
        } else {
            format!("joint[{}].{}", e.index, e.key)
        };
        cx.at(&key, e.message)
    })
}
