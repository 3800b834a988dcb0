//! Locking joints at a position (Pinocchio's reduced model) and refusing what cannot move as a module.

use super::{JointData, JointKind, Reader, UrdfError};
use crate::model::{Mat3, Pose, Vec3};

impl Reader<'_, '_> {
    /// Fixes a joint at `value` (Pinocchio's reduced model): it becomes a fixed joint whose
    /// origin includes the motion.
    pub(super) fn lock(&self, j: &mut JointData<'_, '_>, value: f64, why: &str) -> Result<(), UrdfError> {
        let context = format!("joint '{}'", j.name);
        if !value.is_finite() {
            return Err(self.bad_element(j.node, &context, format!("{why}: position {value} is not finite")));
        }
        let motion = match j.kind {
            JointKind::Fixed => {
                return Err(self.bad_element(j.node, &context, format!("{why}: the joint is fixed already")));
            }
            JointKind::Revolute | JointKind::Prismatic => {
                let (lo, hi) = (j.limits.lower_rad, j.limits.upper_rad);
                if value < lo - 1e-12 || value > hi + 1e-12 {
                    return Err(self.bad_element(
                        j.node,
                        &context,
                        format!("{why}: position {value} is outside the joint's limits [{lo}, {hi}]"),
                    ));
                }
                if j.kind == JointKind::Revolute {
                    Pose { rotation: crate::model::axis_angle(&j.axis, value), translation: Vec3::zeros() }
                } else {
                    Pose { rotation: Mat3::identity(), translation: j.axis * value }
                }
            }
            JointKind::Continuous => Pose { rotation: crate::model::axis_angle(&j.axis, value), translation: Vec3::zeros() },
            JointKind::Planar | JointKind::Floating => {
                if value != 0.0 {
                    return Err(self.bad_element(
                        j.node,
                        &context,
                        format!(
                            "{why}: a {} joint has several coordinates; it can only be locked at its <origin> (value 0)",
                            j.kind.name()
                        ),
                    ));
                }
                Pose::IDENTITY
            }
        };
        j.origin = j.origin.compose(&motion);
        j.kind = JointKind::Fixed;
        Ok(())
    }

    /// Applies [`UrdfOptions::locked_joints`], mimic followers included; then refuses every
    /// joint left that is not revolute, continuous or fixed.
    pub(super) fn apply_locks(&self, joints: &mut [JointData<'_, '_>], root: &str) -> Result<(), UrdfError> {
        let locked = &self.options.locked_joints;
        if let Some(name) = locked.keys().find(|n| !joints.iter().any(|j| &j.name == *n)) {
            return Err(UrdfError::UnknownLockedJoint {
                file: self.file.to_path_buf(),
                joint: name.clone(),
                joints: joints.iter().map(|j| j.name.clone()).collect(),
            });
        }
        for j in joints.iter_mut() {
            let follows = j.mimic.as_ref().and_then(|m| locked.get(&m.leader).map(|v| (m, *v)));
            match (locked.get(&j.name), follows) {
                (Some(&v), _) => self.lock(j, v, "locked_joints")?,
                (None, Some((m, leader))) => {
                    let why = format!("mimic of locked joint '{}'", m.leader);
                    let v = m.multiplier * leader + m.offset;
                    self.lock(j, v, &why)?
                }
                (None, None) => {}
            }
        }
        let fix = |name: &str, value: &str| format!("lock it with `[robot] locked_joints = {{ {name} = {value} }}`");
        for j in joints.iter() {
            let context = format!("joint '{}'", j.name);
            let message = match j.kind {
                JointKind::Fixed => continue,
                JointKind::Revolute | JointKind::Continuous => match &j.mimic {
                    None => continue,
                    Some(m) => {
                        return Err(self.bad_element(
                            m.node,
                            &context,
                            format!(
                                "mimic joint following '{}': every moving joint must be an independent module; lock '{}' \
                                 in `[robot] locked_joints` (its mimic joints follow), or {}",
                                m.leader,
                                m.leader,
                                fix(&j.name, "POSITION_RAD")
                            ),
                        ));
                    }
                },
                JointKind::Prismatic => {
                    format!("`prismatic` joints are not supported: joint modules are revolute; {}", fix(&j.name, "POSITION_M"))
                }
                JointKind::Floating if j.parent == root => format!(
                    "a floating base: mrm simulates fixed-base arms only; to bolt the base to the world at this joint's \
                     <origin>, {}",
                    fix(&j.name, "0.0")
                ),
                JointKind::Planar | JointKind::Floating => format!(
                    "`{}` joints are not supported: joint modules are revolute; to hold it at its <origin>, {}",
                    j.kind.name(),
                    fix(&j.name, "0.0")
                ),
            };
            return Err(self.bad_attr(j.node, &context, "type", message));
        }
        Ok(())
    }
}
