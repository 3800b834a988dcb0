//! A strict URDF reader.
//!
//! Reads what the dynamics needs (links with `<inertial>`, joints with `<origin>`, `<axis>`,
//! `<limit>`) from a URDF file and builds a [`RobotModel`]:
//! - `revolute` and `continuous` joints are the moving joints; `fixed` joints are merged into
//!   their parent body (inertias combined; the merged links stay available as named frames);
//! - `<visual>`, `<collision>`, meshes, `<material>`, `<transmission>`, `<gazebo>`,
//!   `<ros2_control>`, `<dynamics>`, `<calibration>` and `<safety_controller>` are ignored;
//! - the chain is the path from the root link to the last moving joint.
//!
//! Refused, each with an error naming the file, line:column, element and attribute:
//! a malformed or non-finite number (never a silent zero), a vector with other than three
//! components, several moving branches, a `prismatic`, `planar`, `floating` or `spherical`
//! joint, a `<mimic>` joint, a missing `<inertial>` on a moving link, a non-positive mass, a
//! non-physical inertia tensor (not positive definite, or violating the triangle inequality),
//! a second root link, a loop, a joint naming a link that does not exist, duplicate names,
//! xacro macros.
//!
//! Why not `urdf-rs`: version 0.10 drops unparsable tokens of vector attributes (so
//! `xyz="0 0 0 x"` is accepted), defaults a missing `<inertial>` to zero mass, and reports no
//! line numbers. A robot description from the internet must be refused loudly instead; this
//! reader sits on `roxmltree`, which keeps source positions.

use std::collections::{HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

use roxmltree::{Document, Node};

use super::{BodyInertia, Frame, InertiaProblem, Joint, JointLimits, Mat3, Pose, RobotModel, Rotor, RotorModel, Vec3};

/// Where in a file something is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// The file.
    pub file: PathBuf,
    /// 1-based line.
    pub line: u32,
    /// 1-based column.
    pub column: u32,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.file.display(), self.line, self.column)
    }
}

/// Everything that can go wrong reading a URDF file.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    /// The file cannot be read.
    #[error("{}: cannot read URDF file: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not well-formed XML.
    #[error("{location}: not well-formed XML: {message}")]
    Xml {
        /// Where.
        location: Location,
        /// What the XML parser said.
        message: String,
    },
    /// An attribute is missing, malformed or out of range.
    #[error("{location}: <{element}> ({context}) attribute `{attribute}`: {message}")]
    BadAttribute {
        /// Where.
        location: Location,
        /// Tag of the element, e.g. `mass`.
        element: String,
        /// Which link or joint it belongs to, e.g. `link 'link2' / inertial`.
        context: String,
        /// The attribute, e.g. `value`.
        attribute: String,
        /// What is wrong.
        message: String,
    },
    /// An element is missing, duplicated or not supported.
    #[error("{location}: <{element}> ({context}): {message}")]
    BadElement {
        /// Where.
        location: Location,
        /// Tag of the element.
        element: String,
        /// Which link or joint.
        context: String,
        /// What is wrong.
        message: String,
    },
    /// The links and joints do not form a supported serial chain.
    #[error("{location}: {message}")]
    BadStructure {
        /// Where (the element that shows the problem).
        location: Location,
        /// What is wrong.
        message: String,
    },
}

impl UrdfError {
    /// The location of the error, when it has one.
    pub fn location(&self) -> Option<&Location> {
        match self {
            UrdfError::Io { .. } => None,
            UrdfError::Xml { location, .. }
            | UrdfError::BadAttribute { location, .. }
            | UrdfError::BadElement { location, .. }
            | UrdfError::BadStructure { location, .. } => Some(location),
        }
    }
}

/// Reads a URDF file. Rotors are set to [`Rotor::NONE`]; the caller assigns the modules'.
pub fn load_urdf(path: &Path) -> Result<RobotModel, UrdfError> {
    let text = std::fs::read_to_string(path).map_err(|source| UrdfError::Io { file: path.to_path_buf(), source })?;
    parse_urdf(&text, path)
}

/// Parses URDF text; `file` is only used in error messages.
pub fn parse_urdf(text: &str, file: &Path) -> Result<RobotModel, UrdfError> {
    let opts = roxmltree::ParsingOptions { allow_dtd: true, ..Default::default() };
    let doc = Document::parse_with_options(text, opts).map_err(|e| {
        let pos = e.pos();
        UrdfError::Xml { location: Location { file: file.to_path_buf(), line: pos.row, column: pos.col }, message: e.to_string() }
    })?;
    Reader { doc: &doc, file }.read()
}

struct Reader<'a, 'input> {
    doc: &'a Document<'input>,
    file: &'a Path,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum JointKind {
    Revolute,
    Continuous,
    Fixed,
}

struct LinkData<'a, 'input> {
    node: Node<'a, 'input>,
    /// Mass properties in the link frame, with the `<inertial>` node.
    inertial: Option<(BodyInertia, Node<'a, 'input>)>,
}

struct JointData<'a, 'input> {
    node: Node<'a, 'input>,
    name: String,
    kind: JointKind,
    parent: String,
    child: String,
    origin: Pose,
    axis: Vec3,
    limits: JointLimits,
}

impl JointData<'_, '_> {
    fn is_moving(&self) -> bool {
        self.kind != JointKind::Fixed
    }
}

impl<'a, 'input> Reader<'a, 'input> {
    fn loc(&self, node: Node<'_, '_>) -> Location {
        let pos = self.doc.text_pos_at(node.range().start);
        Location { file: self.file.to_path_buf(), line: pos.row, column: pos.col }
    }

    fn attr_loc(&self, node: Node<'_, '_>, attr: &str) -> Location {
        let start = node.attribute_node(attr).map(|a| a.range().start).unwrap_or(node.range().start);
        let pos = self.doc.text_pos_at(start);
        Location { file: self.file.to_path_buf(), line: pos.row, column: pos.col }
    }

    fn bad_attr(&self, node: Node<'_, '_>, context: &str, attr: &str, message: impl Into<String>) -> UrdfError {
        UrdfError::BadAttribute {
            location: self.attr_loc(node, attr),
            element: node.tag_name().name().to_string(),
            context: context.to_string(),
            attribute: attr.to_string(),
            message: message.into(),
        }
    }

    fn bad_element(&self, node: Node<'_, '_>, context: &str, message: impl Into<String>) -> UrdfError {
        UrdfError::BadElement {
            location: self.loc(node),
            element: node.tag_name().name().to_string(),
            context: context.to_string(),
            message: message.into(),
        }
    }

    fn structure(&self, node: Node<'_, '_>, message: impl Into<String>) -> UrdfError {
        UrdfError::BadStructure { location: self.loc(node), message: message.into() }
    }

    fn required_attr(&self, node: Node<'a, 'input>, context: &str, attr: &str) -> Result<&'a str, UrdfError> {
        node.attribute(attr).ok_or_else(|| self.bad_attr(node, context, attr, "missing"))
    }

    fn number(&self, node: Node<'_, '_>, context: &str, attr: &str, text: &str) -> Result<f64, UrdfError> {
        match text.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.bad_attr(node, context, attr, format!("`{text}` is not a finite number"))),
            Err(_) => Err(self.bad_attr(node, context, attr, format!("`{text}` is not a number"))),
        }
    }

    fn f64_attr(&self, node: Node<'_, '_>, context: &str, attr: &str) -> Result<Option<f64>, UrdfError> {
        node.attribute(attr).map(|t| self.number(node, context, attr, t)).transpose()
    }

    fn vec_attr<const N: usize>(&self, node: Node<'_, '_>, context: &str, attr: &str) -> Result<Option<[f64; N]>, UrdfError> {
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

    fn single_child(&self, node: Node<'a, 'input>, context: &str, tag: &str) -> Result<Option<Node<'a, 'input>>, UrdfError> {
        let mut found = node.children().filter(|c| c.is_element() && c.tag_name().name() == tag);
        let first = found.next();
        if let Some(second) = found.next() {
            return Err(self.bad_element(second, context, format!("more than one <{tag}>")));
        }
        Ok(first)
    }

    fn origin(&self, parent: Node<'a, 'input>, context: &str) -> Result<Pose, UrdfError> {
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
            (Some(rpy), None) => super::rpy_to_matrix(rpy),
            (None, Some(q)) => {
                let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
                if n < 1e-9 {
                    return Err(self.bad_attr(o, context, "quat_xyzw", "zero quaternion"));
                }
                super::quaternion_to_matrix([q[0] / n, q[1] / n, q[2] / n, q[3] / n])
            }
            (None, None) => Mat3::identity(),
        };
        Ok(Pose { rotation, translation: Vec3::from(xyz) })
    }

    fn inertial(&self, link: Node<'a, 'input>, name: &str) -> Result<Option<(BodyInertia, Node<'a, 'input>)>, UrdfError> {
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

    /// Checks a link's own mass properties before they enter the dynamics.
    fn check_physical(&self, name: &str, body: &BodyInertia, inertial: Node<'_, '_>) -> Result<(), UrdfError> {
        let context = format!("link '{name}' / inertial");
        match body.validate() {
            Ok(()) => Ok(()),
            Err(p @ InertiaProblem::NonPositiveMass { .. }) => {
                let mass = inertial.children().find(|c| c.has_tag_name("mass")).unwrap_or(inertial);
                Err(self.bad_attr(mass, &context, "value", p.to_string()))
            }
            Err(p) => {
                let inertia = inertial.children().find(|c| c.has_tag_name("inertia")).unwrap_or(inertial);
                Err(self.bad_element(inertia, &context, format!("non-physical inertia: {p}")))
            }
        }
    }

    fn read(&self) -> Result<RobotModel, UrdfError> {
        let robot = self.doc.root_element();
        if robot.tag_name().name() != "robot" {
            return Err(self.structure(robot, format!("root element is <{}>, expected <robot>", robot.tag_name().name())));
        }
        if robot.namespaces().any(|ns| ns.name() == Some("xacro")) || self.doc.input_text().contains("${") {
            return Err(self.structure(robot, "this is a xacro file; expand it first (`xacro file.urdf.xacro > file.urdf`)"));
        }
        let robot_name = robot.attribute("name").unwrap_or("robot").to_string();

        let mut links: HashMap<String, LinkData<'a, 'input>> = HashMap::new();
        let mut link_order: Vec<String> = Vec::new();
        let mut joints: Vec<JointData<'a, 'input>> = Vec::new();
        for node in robot.children().filter(|n| n.is_element()) {
            match node.tag_name().name() {
                "link" => {
                    let name = self.required_attr(node, "link", "name")?.to_string();
                    if links.contains_key(&name) {
                        return Err(self.bad_attr(node, &format!("link '{name}'"), "name", "a link of this name already exists"));
                    }
                    let inertial = self.inertial(node, &name)?;
                    link_order.push(name.clone());
                    links.insert(name, LinkData { node, inertial });
                }
                "joint" => joints.push(self.joint(node, &joints)?),
                // Ignored: appearance, simulation and hardware-interface descriptions.
                _ => {}
            }
        }
        if links.is_empty() {
            return Err(self.structure(robot, "no <link> elements"));
        }

        // Tree structure: every link has at most one parent joint, exactly one root.
        let mut parent_joint: HashMap<&str, usize> = HashMap::new();
        let mut children: HashMap<&str, Vec<usize>> = HashMap::new();
        for (ji, j) in joints.iter().enumerate() {
            for (attr, link) in [("parent", &j.parent), ("child", &j.child)] {
                if !links.contains_key(link) {
                    let el = j.node.children().find(|c| c.has_tag_name(attr)).unwrap_or(j.node);
                    return Err(self.bad_attr(el, &format!("joint '{}'", j.name), "link", format!("no link named '{link}'")));
                }
            }
            if let Some(&other) = parent_joint.get(j.child.as_str()) {
                return Err(self.structure(
                    j.node,
                    format!(
                        "link '{}' is the child of both joint '{}' and joint '{}': closed loops are not supported",
                        j.child, joints[other].name, j.name
                    ),
                ));
            }
            parent_joint.insert(j.child.as_str(), ji);
            children.entry(j.parent.as_str()).or_default().push(ji);
        }
        let roots: Vec<&String> = link_order.iter().filter(|l| !parent_joint.contains_key(l.as_str())).collect();
        let root = match roots.as_slice() {
            [] => {
                return Err(self.structure(robot, "no root link: every link has a parent joint, so the joints form a loop"));
            }
            [root] => root.as_str(),
            [first, second, ..] => {
                return Err(self.structure(
                    links[second.as_str()].node,
                    format!(
                        "second root: links '{first}' and '{second}' both have no parent joint; a URDF must be one connected tree"
                    ),
                ));
            }
        };

        // Which subtrees contain moving joints (iterative post-order from the root).
        let mut has_moving: HashMap<&str, bool> = HashMap::new();
        let mut visited: HashSet<&str> = HashSet::new();
        let mut stack: Vec<(&str, bool)> = vec![(root, false)];
        while let Some((link, expanded)) = stack.pop() {
            if expanded {
                let moving = children
                    .get(link)
                    .into_iter()
                    .flatten()
                    .any(|&ji| joints[ji].is_moving() || has_moving.get(joints[ji].child.as_str()).copied().unwrap_or(false));
                has_moving.insert(link, moving);
                continue;
            }
            visited.insert(link);
            stack.push((link, true));
            for &ji in children.get(link).into_iter().flatten() {
                stack.push((joints[ji].child.as_str(), false));
            }
        }
        if let Some(orphan) = link_order.iter().find(|l| !visited.contains(l.as_str())) {
            return Err(self.structure(
                links[orphan.as_str()].node,
                format!("link '{orphan}' is not reachable from the root link '{root}': its joints form a loop"),
            ));
        }

        // Walk the chain, merging fixed links into the body they are attached to.
        let mut model_joints: Vec<Joint> = Vec::new();
        let mut frames: Vec<Frame> = Vec::new();
        // (link, pose of the link in the current body's frame, body index or None for the base)
        let mut todo: Vec<(&str, Pose, Option<usize>)> = vec![(root, Pose::IDENTITY, None)];
        while let Some((link, pose_in_body, body)) = todo.pop() {
            let data = &links[link];
            if let Some(b) = body {
                let is_body_link = model_joints[b].link_name == link;
                match (&data.inertial, is_body_link) {
                    (None, true) => {
                        let j = &joints[parent_joint[link]];
                        return Err(self.bad_element(
                            data.node,
                            &format!("link '{link}'"),
                            format!("moving link of joint '{}' has no <inertial>", j.name),
                        ));
                    }
                    (Some((inertia, node)), _) => {
                        self.check_physical(link, inertia, *node)?;
                        let placed = inertia.transformed(&pose_in_body);
                        let merged = model_joints[b].body.merged(&placed);
                        if !is_body_link
                            && let Err(e) = merged.validate().map_err(|e| e.to_string()).and_then(|()| merged.check_plausible())
                        {
                            // The fixed joint that put this link where it is.
                            let fixed = joints[parent_joint[link]].node;
                            return Err(self.structure(
                                fixed,
                                format!(
                                    "merging fixed link '{link}' into the body of joint '{}' gives a non-physical body: {e}",
                                    model_joints[b].name
                                ),
                            ));
                        }
                        model_joints[b].body = merged;
                    }
                    (None, false) => {}
                }
                if !is_body_link {
                    frames.push(Frame { name: link.to_string(), joint: Some(b), placement: pose_in_body });
                }
            } else if link != root {
                frames.push(Frame { name: link.to_string(), joint: None, placement: pose_in_body });
            }

            let kids = children.get(link).map(Vec::as_slice).unwrap_or(&[]);
            let moving: Vec<usize> =
                kids.iter().copied().filter(|&ji| joints[ji].is_moving() || has_moving[joints[ji].child.as_str()]).collect();
            if moving.len() > 1 {
                let names: Vec<&str> = moving.iter().map(|&ji| joints[ji].name.as_str()).collect();
                return Err(self.structure(
                    joints[moving[1]].node,
                    format!(
                        "link '{link}' has several branches with moving joints (through joints {}): only serial chains are supported",
                        names.join(", ")
                    ),
                ));
            }
            // Push fixed subtrees last so that they are processed before the moving branch
            // (order does not matter for the result, only for the frames' order).
            for &ji in kids.iter().rev() {
                let j = &joints[ji];
                if j.is_moving() {
                    let idx = model_joints.len();
                    model_joints.push(Joint {
                        name: j.name.clone(),
                        link_name: j.child.clone(),
                        placement: pose_in_body.compose(&j.origin),
                        axis: j.axis,
                        body: BodyInertia::ZERO,
                        rotor: Rotor::NONE,
                        limits: j.limits,
                    });
                    todo.push((j.child.as_str(), Pose::IDENTITY, Some(idx)));
                } else {
                    todo.push((j.child.as_str(), pose_in_body.compose(&j.origin), body));
                }
            }
            // A moving joint must be pushed after the fixed siblings in `todo` order so that the
            // fixed siblings (popped first) still see the current body; the rev() loop above
            // guarantees the chain is walked depth-first in document order.
        }
        if model_joints.is_empty() {
            return Err(self.structure(robot, "no revolute or continuous joints: nothing moves"));
        }
        // Chain order must be base to tip: the depth-first walk pushes a joint only once its
        // parent body exists, so indices already increase along the chain.
        let model = RobotModel {
            name: robot_name,
            base_link: root.to_string(),
            joints: model_joints,
            frames,
            gravity: Vec3::new(0.0, 0.0, -9.81),
            rotor_model: RotorModel::Armature,
        };
        // Each <inertial> was checked on its own; fixed links merged into their parents can
        // still make a body that is not physical (e.g. a child mass 1e200 m away: the parallel
        // axis term swamps the tensor). Found by tests/urdf_fuzz.rs.
        model.check_physical().map_err(|e| self.structure(robot, format!("after merging fixed links: {e}")))?;
        Ok(model)
    }

    fn joint(&self, node: Node<'a, 'input>, seen: &[JointData<'_, '_>]) -> Result<JointData<'a, 'input>, UrdfError> {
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
            "prismatic" | "planar" | "floating" | "spherical" => {
                return Err(self.bad_attr(
                    node,
                    &context,
                    "type",
                    format!(
                        "`{type_text}` joints are not supported: joint modules are revolute (use revolute, continuous or fixed)"
                    ),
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
                    return Err(self.bad_attr(a, &context, "xyz", "zero-length rotation axis"));
                }
                axis = v / n;
            }
        }
        if kind != JointKind::Fixed && self.single_child(node, &context, "mimic")?.is_some() {
            let m = self.single_child(node, &context, "mimic")?.unwrap_or(node);
            return Err(self.bad_element(
                m,
                &context,
                "mimic joints are not supported: every moving joint must be an independent module",
            ));
        }
        let mut limits = JointLimits::default();
        if let Some(l) = self.single_child(node, &context, "limit")? {
            if kind == JointKind::Revolute {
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
        Ok(JointData { node, name, kind, parent, child, origin, axis, limits })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<RobotModel, UrdfError> {
        parse_urdf(text, Path::new("test.urdf"))
    }

    const TWO_LINK: &str = r#"<?xml version="1.0"?>
<robot name="r">
  <link name="world"/>
  <joint name="world_to_base" type="fixed"><parent link="world"/><child link="base"/><origin xyz="0 0 0.5"/></joint>
  <link name="base"><inertial><mass value="3"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://x/base.dae"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 2"/>
    <limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
  <link name="l1"><inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/></joint>
  <link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="tool" type="fixed"><parent link="l2"/><child link="tool0"/><origin xyz="0.1 0 0"/></joint>
  <link name="tool0"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type></transmission>
  <gazebo reference="l1"><material>Gazebo/Orange</material></gazebo>
</robot>"#;

    #[test]
    fn fixed_joints_are_merged_and_kept_as_frames() {
        let m = parse(TWO_LINK).unwrap();
        assert_eq!(m.dof(), 2);
        assert_eq!(m.base_link, "world");
        // world -> base fixed: joint 1 sits 0.5 m up.
        assert!((m.joints[0].placement.translation - Vec3::new(0.0, 0.0, 0.5)).norm() < 1e-15);
        assert!((m.joints[0].axis - Vec3::z()).norm() < 1e-15, "axis is normalised");
        // tool0 (1 kg at 0.1 m) merged into l2 (1 kg at 0): 2 kg at 0.05 m.
        let b = &m.joints[1].body;
        assert!((b.mass - 2.0).abs() < 1e-15);
        assert!((b.com - Vec3::new(0.05, 0.0, 0.0)).norm() < 1e-15);
        assert!((b.inertia_com[(1, 1)] - (0.02 + 2.0 * 0.05 * 0.05)).abs() < 1e-15);
        assert!(m.frame("tool0").is_some());
        assert_eq!(m.frame("base").unwrap().joint, None);
        assert!(m.joints[1].limits.upper_rad.is_infinite(), "continuous joints have no position limit");
        assert_eq!(m.joints[0].limits.effort_nm, 10.0);
    }

    fn expect_err(text: &str, needles: &[&str]) -> UrdfError {
        let e = parse(text).expect_err("must be refused");
        let msg = e.to_string();
        for n in needles {
            assert!(msg.contains(n), "message `{msg}` lacks `{n}`");
        }
        e
    }

    #[test]
    fn a_malformed_number_is_an_error_not_a_zero() {
        let e = expect_err(
            &TWO_LINK.replace(r#"<mass value="1"/><inertia ixx="0.01""#, r#"<mass value="1.0kg"/><inertia ixx="0.01""#),
            &["mass", "value", "1.0kg", "link 'l1'"],
        );
        assert!(e.location().unwrap().line >= 8);
    }

    #[test]
    fn a_vector_with_a_trailing_garbage_token_is_an_error() {
        expect_err(
            &TWO_LINK.replace(r#"<origin xyz="0.2 0 0"/>"#, r#"<origin xyz="0.2 0 0 x"/>"#),
            &["origin", "xyz", "4 components"],
        );
        expect_err(&TWO_LINK.replace(r#"<origin xyz="0.2 0 0"/>"#, r#"<origin xyz="0.2 zero 0"/>"#), &["xyz", "zero"]);
        expect_err(&TWO_LINK.replace(r#"<origin xyz="0.2 0 0"/>"#, r#"<origin xyz="0.2 nan 0"/>"#), &["xyz", "nan"]);
    }

    #[test]
    fn a_missing_inertial_on_a_moving_link_is_an_error() {
        let text = TWO_LINK.replace(
            r#"<link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
            r#"<link name="l2"/>"#,
        );
        expect_err(&text, &["link 'l2'", "no <inertial>", "j2"]);
    }

    #[test]
    fn non_physical_inertias_are_refused() {
        expect_err(
            &TWO_LINK.replace(r#"<origin xyz="0.1 0 0"/><mass value="1"/>"#, r#"<origin xyz="0.1 0 0"/><mass value="-1"/>"#),
            &["mass", "value", "not positive"],
        );
        let bad = TWO_LINK.replace(
            r#"<origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01""#,
            r#"<origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.05""#,
        );
        expect_err(&bad, &["inertia", "triangle"]);
    }

    #[test]
    fn unsupported_joint_types_and_branches_are_refused() {
        expect_err(&TWO_LINK.replace(r#"type="continuous""#, r#"type="prismatic""#), &["type", "prismatic", "not supported"]);
        let branch = TWO_LINK.replace(
            "<transmission",
            r#"<joint name="j3" type="revolute"><parent link="l1"/><child link="l3"/></joint>
               <link name="l3"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link><transmission"#,
        );
        expect_err(&branch, &["several branches", "j2", "j3"]);
    }

    #[test]
    fn a_second_root_and_loops_are_refused() {
        let second_root = TWO_LINK.replace("<transmission", r#"<link name="stray"/><transmission"#);
        expect_err(&second_root, &["second root", "stray"]);
        let looped = TWO_LINK.replace(
            "<transmission",
            r#"<joint name="back" type="fixed"><parent link="l2"/><child link="l1"/></joint><transmission"#,
        );
        expect_err(&looped, &["loop", "l1"]);
    }

    #[test]
    fn xml_syntax_errors_carry_a_position() {
        let e = expect_err("<robot name=\"r\">\n  <link name=\"a\">\n</robot>", &["test.urdf:"]);
        assert!(matches!(e, UrdfError::Xml { .. }));
    }

    #[test]
    fn a_joint_naming_a_missing_link_is_refused() {
        expect_err(&TWO_LINK.replace(r#"<child link="l2"/>"#, r#"<child link="l9"/>"#), &["no link named 'l9'"]);
    }
}
