//! `<joint>` elements: type, links, axis, mimic and limits.

use roxmltree::Node;

use super::{JointData, JointKind, Mimic, Reader, UrdfError};
use crate::model::{JointLimits, Vec3};

impl<'a, 'input> Reader<'a, 'input> {
    pub(super) fn joint(&self, node: Node<'a, 'input>, seen: &[JointData<'_, '_>]) -> Result<JointData<'a, 'input>, UrdfError> {
        let name = self.required_attr(node, "joint", "name")?.to_string();
        let context = format!("joint '{name}'");
        if seen.iter().any(|j| j.name == name) {
            return Err(self.bad_attr(node, &context, "name", "a joint of this name already exists"));
        }
        let type_text = self.required_attr(node, &context, "type")?;
        let kind = match type_text {
            "revolute" => JointKind::Revolute,
            "continuous" => JointKind::Continuous,
            "fixed" => JointKind::Fixed,
            "prismatic" => JointKind::Prismatic,
            "planar" => JointKind::Planar,
            "floating" => JointKind::Floating,
            "spherical" => {
                return Err(self.bad_attr(
                    node,
                    &context,
                    "type",
                    "`spherical` is an SDF joint type, not URDF; joint modules are revolute",
                ));
            }
            other => {
                return Err(self.bad_attr(node, &context, "type", format!("unknown joint type `{other}`")));
            }
        };
        let link_of = |tag: &str| -> Result<String, UrdfError> {
            let el = self
                .single_child(node, &context, tag)?
                .ok_or_else(|| self.bad_element(node, &context, format!("missing <{tag}>")))?;
            Ok(self.required_attr(el, &context, "link")?.to_string())
        };
        let parent = link_of("parent")?;
        let child = link_of("child")?;
        if parent == child {
            return Err(self.structure(node, format!("joint '{name}' connects link '{parent}' to itself")));
        }
        let origin = self.origin(node, &context)?;
        let mut axis = Vec3::x();
        if let Some(a) = self.single_child(node, &context, "axis")? {
            let xyz = self.vec_attr::<3>(a, &context, "xyz")?.ok_or_else(|| self.bad_attr(a, &context, "xyz", "missing"))?;
            let v = Vec3::from(xyz);
            if kind != JointKind::Fixed {
                let n = v.norm();
                if n < 1e-9 {
                    return Err(self.bad_attr(a, &context, "xyz", "zero-length axis"));
                }
                axis = v / n;
            }
        }
        let mimic = match self.single_child(node, &context, "mimic")? {
            Some(m) if kind != JointKind::Fixed => {
                let leader = self.required_attr(m, &context, "joint")?.to_string();
                let multiplier = self.f64_attr(m, &context, "multiplier")?.unwrap_or(1.0);
                let offset = self.f64_attr(m, &context, "offset")?.unwrap_or(0.0);
                Some(Mimic { node: m, leader, multiplier, offset })
            }
            _ => None,
        };
        let mut limits = JointLimits::default();
        let limit = self.single_child(node, &context, "limit")?;
        if limit.is_none() && matches!(kind, JointKind::Revolute | JointKind::Prismatic) {
            // The specification requires it, and urdfdom (Pinocchio's parser) refuses the file.
            return Err(self.bad_element(
                node,
                &context,
                format!(
                    "a {} joint needs a <limit> (URDF specification); a revolute joint without limits is `continuous`",
                    kind.name()
                ),
            ));
        }
        if let Some(l) = limit {
            if matches!(kind, JointKind::Revolute | JointKind::Prismatic) {
                if let Some(v) = self.f64_attr(l, &context, "lower")? {
                    limits.lower_rad = v;
                }
                if let Some(v) = self.f64_attr(l, &context, "upper")? {
                    limits.upper_rad = v;
                }
                if limits.lower_rad > limits.upper_rad {
                    return Err(self.bad_attr(
                        l,
                        &context,
                        "upper",
                        format!("upper {} < lower {}", limits.upper_rad, limits.lower_rad),
                    ));
                }
            }
            for (attr, slot) in [("effort", &mut limits.effort_nm), ("velocity", &mut limits.velocity_rad_s)] {
                if let Some(v) = self.f64_attr(l, &context, attr)? {
                    if v < 0.0 {
                        return Err(self.bad_attr(l, &context, attr, format!("{v} is negative")));
                    }
                    // URDF uses 0 for "not given" in many real files; treat it as no limit.
                    *slot = if v == 0.0 { f64::INFINITY } else { v };
                }
            }
        }
        Ok(JointData { node, name, kind, parent, child, origin, axis, limits, mimic })
    }
}
