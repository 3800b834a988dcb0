//! Reading XML: positions, attributes, numbers and vectors, `<origin>`, `<inertial>`, xacro.

use roxmltree::Node;

use super::{Location, Reader, UrdfError};
use crate::model::{BodyInertia, InertiaProblem, Mat3, Pose, Vec3};

/// The xacro namespace (both spellings in use).
pub(super) fn is_xacro_namespace(uri: &str) -> bool {
    uri.trim_end_matches('/').ends_with("ros.org/wiki/xacro")
}

impl<'a, 'input> Reader<'a, 'input> {
    pub(super) fn loc(&self, node: Node<'_, '_>) -> Location {
        let pos = self.doc.text_pos_at(node.range().start);
        Location { file: self.file.to_path_buf(), line: pos.row, column: pos.col }
    }

    pub(super) fn attr_loc(&self, node: Node<'_, '_>, attr: &str) -> Location {
        let start = node.attribute_node(attr).map(|a| a.range().start).unwrap_or(node.range().start);
        let pos = self.doc.text_pos_at(start);
        Location { file: self.file.to_path_buf(), line: pos.row, column: pos.col }
    }

    pub(super) fn bad_attr(&self, node: Node<'_, '_>, context: &str, attr: &str, message: impl Into<String>) -> UrdfError {
        UrdfError::BadAttribute {
            location: self.attr_loc(node, attr),
            element: node.tag_name().name().to_string(),
            context: context.to_string(),
            attribute: attr.to_string(),
            message: message.into(),
        }
    }

    pub(super) fn bad_element(&self, node: Node<'_, '_>, context: &str, message: impl Into<String>) -> UrdfError {
        UrdfError::BadElement {
            location: self.loc(node),
            element: node.tag_name().name().to_string(),
            context: context.to_string(),
            message: message.into(),
        }
    }

    pub(super) fn structure(&self, node: Node<'_, '_>, message: impl Into<String>) -> UrdfError {
        UrdfError::BadStructure { location: self.loc(node), message: message.into() }
    }
    pub(super) fn required_attr(&self, node: Node<'a, 'input>, context: &str, attr: &str) -> Result<&'a str, UrdfError> {
        node.attribute(attr).ok_or_else(|| self.bad_attr(node, context, attr, "missing"))
    }

    pub(super) fn number(&self, node: Node<'_, '_>, context: &str, attr: &str, text: &str) -> Result<f64, UrdfError> {
        match text.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.bad_attr(node, context, attr, format!("`{text}` is not a finite number"))),
            Err(_) => Err(self.bad_attr(node, context, attr, format!("`{text}` is not a number"))),
        }
    }

    pub(super) fn f64_attr(&self, node: Node<'_, '_>, context: &str, attr: &str) -> Result<Option<f64>, UrdfError> {
        node.attribute(attr).map(|t| self.number(node, context, attr, t)).transpose()
    }

    pub(super) fn vec_attr<const N: usize>(
        &self,
        node: Node<'_, '_>,
        context: &str,
        attr: &str,
    ) -> Result<Option<[f64; N]>, UrdfError> {
        let Some(text) = node.attribute(attr) else {
            return Ok(None);
        };
        let tokens: Vec<&str> = text.split_whitespace().collect();
        if tokens.len() != N {
            return Err(self.bad_attr(node, context, attr, format!("`{text}` has {} components, expected {N}", tokens.len())));
        }
        let mut out = [0.0; N];
        for (o, t) in out.iter_mut().zip(&tokens) {
            *o = match t.parse::<f64>() {
                Ok(v) if v.is_finite() => v,
                _ => {
                    return Err(self.bad_attr(
                        node,
                        context,
                        attr,
                        format!("component `{t}` of `{text}` is not a finite number"),
                    ));
                }
            };
        }
        Ok(Some(out))
    }

    pub(super) fn single_child(
        &self,
        node: Node<'a, 'input>,
        context: &str,
        tag: &str,
    ) -> Result<Option<Node<'a, 'input>>, UrdfError> {
        let mut found = node.children().filter(|c| c.is_element() && c.tag_name().name() == tag);
        let first = found.next();
        if let Some(second) = found.next() {
            return Err(self.bad_element(second, context, format!("more than one <{tag}>")));
        }
        Ok(first)
    }

    pub(super) fn origin(&self, parent: Node<'a, 'input>, context: &str) -> Result<Pose, UrdfError> {
        let Some(o) = self.single_child(parent, context, "origin")? else {
            return Ok(Pose::IDENTITY);
        };
        let xyz = self.vec_attr::<3>(o, context, "xyz")?.unwrap_or([0.0; 3]);
        let rpy = self.vec_attr::<3>(o, context, "rpy")?;
        let quat = self.vec_attr::<4>(o, context, "quat_xyzw")?;
        let rotation = match (rpy, quat) {
            (Some(_), Some(_)) => {
                return Err(self.bad_attr(o, context, "quat_xyzw", "both `rpy` and `quat_xyzw` given"));
            }
            (Some(rpy), None) => crate::model::rpy_to_matrix(rpy),
            (None, Some(q)) => {
                let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
                if n < 1e-9 {
                    return Err(self.bad_attr(o, context, "quat_xyzw", "zero quaternion"));
                }
                crate::model::quaternion_to_matrix([q[0] / n, q[1] / n, q[2] / n, q[3] / n])
            }
            (None, None) => Mat3::identity(),
        };
        Ok(Pose { rotation, translation: Vec3::from(xyz) })
    }

    pub(super) fn inertial(
        &self,
        link: Node<'a, 'input>,
        name: &str,
    ) -> Result<Option<(BodyInertia, Node<'a, 'input>)>, UrdfError> {
        let context = format!("link '{name}' / inertial");
        let Some(inertial) = self.single_child(link, &format!("link '{name}'"), "inertial")? else {
            return Ok(None);
        };
        let origin = self.origin(inertial, &context)?;
        let mass_node = self
            .single_child(inertial, &context, "mass")?
            .ok_or_else(|| self.bad_element(inertial, &context, "missing <mass>"))?;
        let mass_text = self.required_attr(mass_node, &context, "value")?;
        let mass = self.number(mass_node, &context, "value", mass_text)?;
        let inertia_node = self
            .single_child(inertial, &context, "inertia")?
            .ok_or_else(|| self.bad_element(inertial, &context, "missing <inertia>"))?;
        let mut v = [0.0; 6];
        for (slot, attr) in v.iter_mut().zip(["ixx", "ixy", "ixz", "iyy", "iyz", "izz"]) {
            let t = self.required_attr(inertia_node, &context, attr)?;
            *slot = self.number(inertia_node, &context, attr, t)?;
        }
        let [ixx, ixy, ixz, iyy, iyz, izz] = v;
        let inertia = Mat3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let body =
            BodyInertia { mass, com: origin.translation, inertia_com: origin.rotation * inertia * origin.rotation.transpose() };
        Ok(Some((body, inertial)))
    }

    /// Checks a link's own mass properties before they enter the dynamics; returns them, or
    /// their balanced form when `balance_inertia` is set and the triangle inequality is all
    /// that fails.
    pub(super) fn check_physical(
        &self,
        name: &str,
        body: &BodyInertia,
        inertial: Node<'_, '_>,
    ) -> Result<BodyInertia, UrdfError> {
        let context = format!("link '{name}' / inertial");
        match body.validate() {
            Ok(()) => Ok(*body),
            Err(InertiaProblem::TriangleInequality { moments, slack, .. })
                if self.options.balance_inertia
                    && let Some(b) = body.balanced().filter(|b| b.validate().is_ok()) =>
            {
                let after = b.principal_moments();
                let show = |m: [f64; 3]| format!("[{:.6e}, {:.6e}, {:.6e}]", m[0], m[1], m[2]);
                let (before_text, after_text) = (show(moments), show(after));
                self.balanced.borrow_mut().push(format!(
                    "link '{name}': inertia balanced (I1 + I2 - I3 was {slack:.3e} of I3): principal moments {before_text} -> {after_text} kg m^2 \
                     (the two smaller raised by {:.3e} kg m^2 each, {:.2} % and {:.2} %)",
                    after[0] - moments[0],
                    100.0 * (after[0] - moments[0]) / moments[0].abs().max(f64::MIN_POSITIVE),
                    100.0 * (after[1] - moments[1]) / moments[1].abs().max(f64::MIN_POSITIVE),
                ));
                Ok(b)
            }
            Err(p @ (InertiaProblem::NegativeMass { .. } | InertiaProblem::NotFinite { what: "mass" })) => {
                let mass = inertial.children().find(|c| c.has_tag_name("mass")).unwrap_or(inertial);
                Err(self.bad_attr(mass, &context, "value", p.to_string()))
            }
            Err(p) => {
                let inertia = inertial.children().find(|c| c.has_tag_name("inertia")).unwrap_or(inertial);
                let hint = if matches!(p, InertiaProblem::TriangleInequality { .. }) {
                    "; fix the file, or set `[robot] balance_inertia = true` (`mrm init --balance-inertia`) to raise the two \
                     smaller principal moments to I1 + I2 = I3 (reported, never silent)"
                } else {
                    ""
                };
                Err(self.bad_element(inertia, &context, format!("non-physical inertia: {p}{hint}")))
            }
        }
    }

    /// Unexpanded xacro: an element in the xacro namespace, or `${...}` / `$(...)` in an
    /// attribute value. Comments and namespace declarations mean nothing.
    pub(super) fn check_not_xacro(&self) -> Result<(), UrdfError> {
        let expand = "this is an unexpanded xacro file; expand it first (`xacro file.urdf.xacro > file.urdf`)";
        for node in self.doc.descendants().filter(|n| n.is_element()) {
            if node.tag_name().namespace().is_some_and(is_xacro_namespace) {
                return Err(self.structure(node, format!("<xacro:{}>: {expand}", node.tag_name().name())));
            }
            for a in node.attributes() {
                if a.value().contains("${") || a.value().contains("$(") {
                    let owner = node.ancestors().find(|n| n.has_tag_name("link") || n.has_tag_name("joint"));
                    let context = match owner {
                        Some(o) => format!("{} '{}'", o.tag_name().name(), o.attribute("name").unwrap_or("?")),
                        None => "robot".to_string(),
                    };
                    return Err(self.bad_attr(
                        node,
                        &context,
                        a.name(),
                        format!("`{}` is a xacro expression: {expand}", a.value()),
                    ));
                }
            }
        }
        Ok(())
    }
}
