//! A URDF reader that follows the specification and agrees with Pinocchio.
//!
//! Reads what the dynamics needs (links with `<inertial>`, joints with `<origin>`, `<axis>`,
//! `<limit>`, `<mimic>`) from a URDF file and builds a [`RobotModel`]:
//! - `revolute` and `continuous` joints are the moving joints; `fixed` joints are merged into
//!   their parent body (inertias combined; the merged links stay available as named frames);
//! - joints named in [`UrdfOptions::locked_joints`] are fixed at the given position first, as
//!   in Pinocchio's reduced model (`buildReducedModel`): a gripper's prismatic fingers, a
//!   wrist camera's pan joint, a floating base bolted at its origin. A mimic joint whose leader
//!   is locked follows it (`multiplier * value + offset`);
//! - `<inertial>` is optional, as the specification says: absent means zero mass, and zero or
//!   positive semi-definite tensors (frames, point masses) are accepted;
//! - every element and attribute the dynamics does not use is ignored: `<visual>`,
//!   `<collision>`, meshes, `<material>`, `<transmission>`, `<gazebo>`, `<ros2_control>`,
//!   `<dynamics>`, `<calibration>`, `<safety_controller>`, drake's `<frame>` and `drake:*`
//!   attributes, comments, namespace declarations;
//! - the chain is the path from the root link to the last moving joint.
//!
//! Refused, each with an error naming the file, line:column, element and attribute:
//! a malformed or non-finite number (never a silent zero), a vector with other than three
//! components, a negative mass, a negative principal moment or a triangle-inequality violation
//! beyond [`INERTIA_RELATIVE_TOLERANCE`](super::INERTIA_RELATIVE_TOLERANCE) (rounding of printed
//! digits), unexpanded xacro (an element in the xacro namespace, or `${...}` / `$(...)` in an
//! attribute value), a revolute or prismatic joint without `<limit>` (the specification requires
//! it; use `continuous`), an unlocked `prismatic`, `planar` or `floating` joint or `<mimic>` joint
//! (the message names `locked_joints` as the fix), several moving branches, a second root
//! link, a loop, a joint naming a link that does not exist, duplicate names, and a model whose
//! joint-space mass matrix is singular at `q = 0` (naming the joint whose subtree carries no
//! inertia about its axis).
//!
//! `docs/physics.md` has the table of URDF features, side by side with Pinocchio and urdf-rs.
//!
//! Why not `urdf-rs`: version 0.10 drops unparsable tokens of vector attributes (so
//! `xyz="0 0 0 x"` is accepted) and reports no line numbers. A robot description from the
//! internet must be refused loudly when it is wrong; this reader sits on `roxmltree`, which
//! keeps source positions.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

use roxmltree::{Document, Node};

use super::{BodyInertia, Frame, InertiaProblem, Joint, JointLimits, Mat3, Pose, RobotModel, Rotor, RotorModel, Vec3};
use crate::dynamics::{Dynamics, SingularMassMatrix};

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

/// Options of the reader.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UrdfOptions {
    /// Joints fixed at a position before the model is built (rad for revolute and continuous
    /// joints, m for prismatic ones, 0 for planar and floating joints: at their `<origin>`).
    pub locked_joints: BTreeMap<String, f64>,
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
    /// A joint of [`UrdfOptions::locked_joints`] is not in the file.
    #[error("{}: locked joint '{joint}' does not exist (joints: {})", file.display(), joints.join(", "))]
    UnknownLockedJoint {
        /// The file.
        file: PathBuf,
        /// The name given.
        joint: String,
        /// The joints of the file.
        joints: Vec<String>,
    },
    /// The model's mass matrix is singular at `q = 0`.
    #[error("{location}: {source}{hint}")]
    SingularMassMatrix {
        /// The child link of the joint to blame.
        location: Location,
        /// What the dynamics found.
        source: SingularMassMatrix,
        /// What to do about it.
        hint: String,
    },
}

impl UrdfError {
    /// The location of the error, when it has one.
    pub fn location(&self) -> Option<&Location> {
        match self {
            UrdfError::Io { .. } | UrdfError::UnknownLockedJoint { .. } => None,
            UrdfError::Xml { location, .. }
            | UrdfError::BadAttribute { location, .. }
            | UrdfError::BadElement { location, .. }
            | UrdfError::BadStructure { location, .. }
            | UrdfError::SingularMassMatrix { location, .. } => Some(location),
        }
    }
}

/// Reads a URDF file. Rotors are set to [`Rotor::NONE`]; the caller assigns the modules'.
pub fn load_urdf(path: &Path) -> Result<RobotModel, UrdfError> {
    load_urdf_with(path, &UrdfOptions::default())
}

/// [`load_urdf`] with options (locked joints).
pub fn load_urdf_with(path: &Path, options: &UrdfOptions) -> Result<RobotModel, UrdfError> {
    let text = std::fs::read_to_string(path).map_err(|source| UrdfError::Io { file: path.to_path_buf(), source })?;
    parse_urdf_with(&text, path, options)
}

/// One `<joint>` of a URDF file as written (before locking or merging).
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfJoint {
    /// Name.
    pub name: String,
    /// Type.
    pub kind: JointKind,
    /// Parent link.
    pub parent: String,
    /// Child link.
    pub child: String,
    /// Position limits (infinite when absent; only revolute and prismatic joints have them).
    pub lower: f64,
    /// Upper position limit.
    pub upper: f64,
    /// The joint it mimics, if any.
    pub mimics: Option<String>,
}

/// The joints of a URDF file in document order, with their types and tree, for tools that
/// decide what to lock (`mrm init`). Checks the XML and xacro, not the physics.
pub fn joint_table(text: &str, file: &Path) -> Result<Vec<UrdfJoint>, UrdfError> {
    let opts = roxmltree::ParsingOptions { allow_dtd: true, ..Default::default() };
    let doc = Document::parse_with_options(text, opts).map_err(|e| {
        let pos = e.pos();
        UrdfError::Xml { location: Location { file: file.to_path_buf(), line: pos.row, column: pos.col }, message: e.to_string() }
    })?;
    let options = UrdfOptions::default();
    let reader = Reader { doc: &doc, file, options: &options };
    reader.check_not_xacro()?;
    let mut joints: Vec<JointData<'_, '_>> = Vec::new();
    for node in doc.root_element().children().filter(|n| n.is_element() && n.has_tag_name("joint")) {
        let j = reader.joint(node, &joints)?;
        joints.push(j);
    }
    Ok(joints
        .into_iter()
        .map(|j| UrdfJoint {
            name: j.name,
            kind: j.kind,
            parent: j.parent,
            child: j.child,
            lower: j.limits.lower_rad,
            upper: j.limits.upper_rad,
            mimics: j.mimic.map(|m| m.leader),
        })
        .collect())
}

/// Parses URDF text; `file` is only used in error messages.
pub fn parse_urdf(text: &str, file: &Path) -> Result<RobotModel, UrdfError> {
    parse_urdf_with(text, file, &UrdfOptions::default())
}

/// [`parse_urdf`] with options (locked joints).
pub fn parse_urdf_with(text: &str, file: &Path, options: &UrdfOptions) -> Result<RobotModel, UrdfError> {
    let opts = roxmltree::ParsingOptions { allow_dtd: true, ..Default::default() };
    let doc = Document::parse_with_options(text, opts).map_err(|e| {
        let pos = e.pos();
        UrdfError::Xml { location: Location { file: file.to_path_buf(), line: pos.row, column: pos.col }, message: e.to_string() }
    })?;
    Reader { doc: &doc, file, options }.read()
}

struct Reader<'a, 'input> {
    doc: &'a Document<'input>,
    file: &'a Path,
    options: &'a UrdfOptions,
}

/// URDF joint types (the specification's six).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Continuous,
    Fixed,
    Prismatic,
    Planar,
    Floating,
}

impl JointKind {
    /// The URDF spelling.
    pub fn name(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Fixed => "fixed",
            JointKind::Prismatic => "prismatic",
            JointKind::Planar => "planar",
            JointKind::Floating => "floating",
        }
    }
}

struct LinkData<'a, 'input> {
    node: Node<'a, 'input>,
    /// Mass properties in the link frame, with the `<inertial>` node.
    inertial: Option<(BodyInertia, Node<'a, 'input>)>,
}

/// `<mimic joint multiplier offset>`.
struct Mimic<'a, 'input> {
    node: Node<'a, 'input>,
    leader: String,
    multiplier: f64,
    offset: f64,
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
    mimic: Option<Mimic<'a, 'input>>,
}

impl JointData<'_, '_> {
    fn is_moving(&self) -> bool {
        matches!(self.kind, JointKind::Revolute | JointKind::Continuous)
    }
}

/// The xacro namespace (both spellings in use).
fn is_xacro_namespace(uri: &str) -> bool {
    uri.trim_end_matches('/').ends_with("ros.org/wiki/xacro")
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
            Err(p @ (InertiaProblem::NegativeMass { .. } | InertiaProblem::NotFinite { what: "mass" })) => {
                let mass = inertial.children().find(|c| c.has_tag_name("mass")).unwrap_or(inertial);
                Err(self.bad_attr(mass, &context, "value", p.to_string()))
            }
            Err(p) => {
                let inertia = inertial.children().find(|c| c.has_tag_name("inertia")).unwrap_or(inertial);
                Err(self.bad_element(inertia, &context, format!("non-physical inertia: {p}")))
            }
        }
    }

    /// Unexpanded xacro: an element in the xacro namespace, or `${...}` / `$(...)` in an
    /// attribute value. Comments and namespace declarations mean nothing.
    fn check_not_xacro(&self) -> Result<(), UrdfError> {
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

    /// Fixes a joint at `value` (Pinocchio's reduced model): it becomes a fixed joint whose
    /// origin includes the motion.
    fn lock(&self, j: &mut JointData<'_, '_>, value: f64, why: &str) -> Result<(), UrdfError> {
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
                    Pose { rotation: super::axis_angle(&j.axis, value), translation: Vec3::zeros() }
                } else {
                    Pose { rotation: Mat3::identity(), translation: j.axis * value }
                }
            }
            JointKind::Continuous => Pose { rotation: super::axis_angle(&j.axis, value), translation: Vec3::zeros() },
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
    fn apply_locks(&self, joints: &mut [JointData<'_, '_>], root: &str) -> Result<(), UrdfError> {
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

    fn read(&self) -> Result<RobotModel, UrdfError> {
        let robot = self.doc.root_element();
        if robot.tag_name().name() != "robot" {
            return Err(self.structure(robot, format!("root element is <{}>, expected <robot>", robot.tag_name().name())));
        }
        self.check_not_xacro()?;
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
        let mut parent_joint: HashMap<String, usize> = HashMap::new();
        let mut children: HashMap<String, Vec<usize>> = HashMap::new();
        for (ji, j) in joints.iter().enumerate() {
            for (attr, link) in [("parent", &j.parent), ("child", &j.child)] {
                if !links.contains_key(link) {
                    let el = j.node.children().find(|c| c.has_tag_name(attr)).unwrap_or(j.node);
                    return Err(self.bad_attr(el, &format!("joint '{}'", j.name), "link", format!("no link named '{link}'")));
                }
            }
            if let Some(&other) = parent_joint.get(&j.child) {
                return Err(self.structure(
                    j.node,
                    format!(
                        "link '{}' is the child of both joint '{}' and joint '{}': closed loops are not supported",
                        j.child, joints[other].name, j.name
                    ),
                ));
            }
            parent_joint.insert(j.child.clone(), ji);
            children.entry(j.parent.clone()).or_default().push(ji);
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
        self.apply_locks(&mut joints, root)?;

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

        // Walk the chain, merging fixed links into the body they are attached to. A link
        // without <inertial> has zero mass (the specification).
        let mut model_joints: Vec<Joint> = Vec::new();
        let mut frames: Vec<Frame> = Vec::new();
        // (link, pose of the link in the current body's frame, body index or None for the base)
        let mut todo: Vec<(&str, Pose, Option<usize>)> = vec![(root, Pose::IDENTITY, None)];
        while let Some((link, pose_in_body, body)) = todo.pop() {
            let data = &links[link];
            if let Some(b) = body {
                let is_body_link = model_joints[b].link_name == link;
                if let Some((inertia, node)) = &data.inertial {
                    self.check_physical(link, inertia, *node)?;
                    let placed = inertia.transformed(&pose_in_body);
                    let merged = model_joints[b].body.merged(&placed);
                    if !is_body_link && let Err(e) = merged.validate().and_then(|()| merged.check_plausible()) {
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
                if !is_body_link {
                    frames.push(Frame { name: link.to_string(), joint: Some(b), placement: pose_in_body });
                }
            } else {
                if let Some((inertia, node)) = &data.inertial {
                    // The base's own inertia does not enter a fixed-base model, but a
                    // non-physical one is still an error in the file.
                    self.check_physical(link, inertia, *node)?;
                }
                if link != root {
                    frames.push(Frame { name: link.to_string(), joint: None, placement: pose_in_body });
                }
            }

            let kids = children.get(link).map(Vec::as_slice).unwrap_or(&[]);
            let moving: Vec<usize> =
                kids.iter().copied().filter(|&ji| joints[ji].is_moving() || has_moving[joints[ji].child.as_str()]).collect();
            if moving.len() > 1 {
                let names: Vec<&str> = moving.iter().map(|&ji| joints[ji].name.as_str()).collect();
                return Err(self.structure(
                    joints[moving[1]].node,
                    format!(
                        "link '{link}' has several branches with moving joints (through joints {}): only serial chains are \
                         supported; lock the moving joints of all branches but one in `[robot] locked_joints` (a gripper's \
                         fingers, say)",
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
        self.check_mass_matrix(&model, &links, &joints, &children)?;
        Ok(model)
    }

    /// The model must have an invertible mass matrix at `q = 0` (without rotors: a URDF
    /// carries none), or forward dynamics is undefined. Names the joint and its massless links.
    fn check_mass_matrix(
        &self,
        model: &RobotModel,
        links: &HashMap<String, LinkData<'_, '_>>,
        joints: &[JointData<'_, '_>],
        children: &HashMap<String, Vec<usize>>,
    ) -> Result<(), UrdfError> {
        let mut dynamics = Dynamics::new(model.clone().with_rotor_model(RotorModel::None));
        let Err(source) = dynamics.check_mass_matrix(&vec![0.0; model.dof()]) else { return Ok(()) };
        let joint = &model.joints[source.joint];
        // The links the joint moves: its child and every link below it.
        let mut moved = vec![joint.link_name.clone()];
        let mut k = 0;
        while k < moved.len() {
            for &ji in children.get(&moved[k]).into_iter().flatten() {
                moved.push(joints[ji].child.clone());
            }
            k += 1;
        }
        let massless: Vec<&str> = moved
            .iter()
            .filter(|l| links[l.as_str()].inertial.as_ref().is_none_or(|(b, _)| b.mass == 0.0))
            .map(String::as_str)
            .collect();
        let without: Vec<&str> = massless.iter().copied().filter(|l| links[*l].inertial.is_none()).collect();
        let mut hint = String::new();
        if links.values().all(|l| l.inertial.as_ref().is_none_or(|(b, _)| b.mass == 0.0)) {
            hint.push_str("; no link of this file has mass: it describes kinematics only, not dynamics");
        } else if !massless.is_empty() && source.no_inertia {
            hint.push_str(&format!("; massless links it moves: {}", massless.join(", ")));
            if !without.is_empty() {
                hint.push_str(&format!(
                    " ({} without <inertial>, which the URDF specification reads as zero mass)",
                    without.join(", ")
                ));
            }
        }
        hint.push_str(&format!(
            "; give its links an <inertial>, or lock the joint with `[robot] locked_joints = {{ {} = 0.0 }}`",
            joint.name
        ));
        Err(UrdfError::SingularMassMatrix { location: self.loc(links[&joint.link_name].node), source, hint })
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
    fn a_missing_inertial_is_zero_mass_as_the_specification_says() {
        // l2 has no <inertial>; tool0 (1 kg) is merged into it, so joint j2 still moves mass.
        let text = TWO_LINK.replace(
            r#"<link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
            r#"<link name="l2"/>"#,
        );
        let m = parse(&text).unwrap();
        assert!((m.joints[1].body.mass - 1.0).abs() < 1e-15);
        assert!((m.joints[1].body.com - Vec3::new(0.1, 0.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn a_joint_that_moves_no_inertia_makes_the_mass_matrix_singular_and_is_named() {
        let text = TWO_LINK
            .replace(
                r#"<link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
                r#"<link name="l2"/>"#,
            )
            .replace(
                r#"<link name="tool0"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
                r#"<link name="tool0"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
            );
        let e =
            expect_err(&text, &["singular", "joint 'j2'", "no inertia about its axis", "l2 without <inertial>", "locked_joints"]);
        assert!(matches!(e, UrdfError::SingularMassMatrix { .. }));
        // A point mass on the axis of j2 carries no inertia about it either.
        let on_axis = text.replace(r#"<mass value="0"/><inertia ixx="0""#, r#"<mass value="2"/><inertia ixx="0""#).replace(
            r#"<joint name="tool" type="fixed"><parent link="l2"/><child link="tool0"/><origin xyz="0.1 0 0"/></joint>"#,
            r#"<joint name="tool" type="fixed"><parent link="l2"/><child link="tool0"/><origin xyz="0 0.1 0"/></joint>"#,
        );
        expect_err(&on_axis, &["joint 'j2'", "no inertia about its axis"]);
    }

    #[test]
    fn xacro_is_elements_in_its_namespace_or_expressions_not_comments_or_declarations() {
        // What every xacro-generated file carries: a comment and a namespace declaration.
        let generated = TWO_LINK.replace(
            r#"<robot name="r">"#,
            r#"<!-- generated by xacro from r.urdf.xacro: ${prefix} -->
<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">"#,
        );
        assert!(parse(&generated).is_ok());
        let macro_ = generated.replace("<transmission", r#"<xacro:property name="l" value="0.2"/><transmission"#);
        expect_err(&macro_, &["<xacro:property>", "unexpanded xacro"]);
        let expr = TWO_LINK.replace(r#"<origin xyz="0.2 0 0"/>"#, r#"<origin xyz="${l} 0 0"/>"#);
        let e = expect_err(&expr, &["`xyz`", "${l} 0 0", "xacro"]);
        assert_eq!(e.location().unwrap().line, 10, "the j2 origin line");
        expect_err(&TWO_LINK.replace("package://x/base.dae", "$(find x)/base.dae"), &["filename", "$(find x)", "xacro"]);
    }

    const GRIPPER: &str = r#"<joint name="finger_l" type="prismatic"><parent link="l2"/><child link="fl"/><origin xyz="0 0.01 0"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>
  <link name="fl"><inertial><mass value="0.1"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="finger_r" type="prismatic"><parent link="l2"/><child link="fr"/><origin xyz="0 -0.01 0"/>
    <axis xyz="0 -1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/><mimic joint="finger_l" multiplier="1" offset="0"/></joint>
  <link name="fr"><inertial><mass value="0.1"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <transmission"#;

    fn with_options(text: &str, locked: &[(&str, f64)]) -> Result<RobotModel, UrdfError> {
        let options = UrdfOptions { locked_joints: locked.iter().map(|(k, v)| (k.to_string(), *v)).collect() };
        parse_urdf_with(text, Path::new("test.urdf"), &options)
    }

    #[test]
    fn locked_joints_become_fixed_at_their_position_and_mimic_joints_follow() {
        let text = TWO_LINK.replacen("<transmission", GRIPPER, 1);
        let e = parse(&text).expect_err("unlocked prismatic fingers");
        assert!(e.to_string().contains("finger_l") && e.to_string().contains("locked_joints"), "{e}");
        // Locking the leader locks its mimic joint at multiplier * value + offset.
        let m = with_options(&text, &[("finger_l", 0.03)]).unwrap();
        assert_eq!(m.dof(), 2);
        // l2 (1 kg at 0) + tool0 (1 kg at x 0.1) + fingers (0.1 kg at y +-(0.01 + 0.03)).
        let b = &m.joints[1].body;
        assert!((b.mass - 2.2).abs() < 1e-14);
        assert!((b.com - Vec3::new(0.1 / 2.2, 0.0, 0.0)).norm() < 1e-15, "symmetric fingers: {:?}", b.com);
        let ixx_fingers = 2.0 * 0.1 * 0.04f64.powi(2);
        assert!((b.inertia_com[(0, 0)] - (0.02 + 2e-5 + ixx_fingers)).abs() < 1e-12, "{}", b.inertia_com);
        assert!(m.frame("fl").is_some() && m.frame("fr").is_some());
        // A revolute joint locked at an angle rotates what it carries.
        let m = with_options(TWO_LINK, &[("j2", std::f64::consts::FRAC_PI_2)]).unwrap();
        assert_eq!(m.dof(), 1);
        let tool = m.frame("tool0").unwrap();
        assert!((tool.placement.translation - Vec3::new(0.2, 0.0, -0.1)).norm() < 1e-15, "{:?}", tool.placement);
    }

    #[test]
    fn locking_is_checked() {
        let text = TWO_LINK.replacen("<transmission", GRIPPER, 1);
        let e = with_options(&text, &[("finger_x", 0.0)]).unwrap_err();
        assert!(matches!(&e, UrdfError::UnknownLockedJoint { joint, .. } if joint == "finger_x"), "{e}");
        assert!(e.to_string().contains("finger_l"), "lists the joints: {e}");
        let e = with_options(&text, &[("finger_l", 0.05)]).unwrap_err();
        assert!(e.to_string().contains("outside the joint's limits [0, 0.04]"), "{e}");
        let e = with_options(&text, &[("finger_l", 0.01), ("tool", 0.0)]).unwrap_err();
        assert!(e.to_string().contains("fixed already"), "{e}");
        // The mimic joint alone: its leader is still free.
        let e = with_options(&text, &[("finger_r", 0.01)]).unwrap_err();
        assert!(e.to_string().contains("finger_l") && e.to_string().contains("prismatic"), "{e}");
        let mimic_rev = TWO_LINK.replace(r#"<axis xyz="0 1 0"/></joint>"#, r#"<axis xyz="0 1 0"/><mimic joint="j1"/></joint>"#);
        let e = parse(&mimic_rev).unwrap_err();
        assert!(e.to_string().contains("mimic joint following 'j1'") && e.to_string().contains("locked_joints"), "{e}");
    }

    #[test]
    fn a_floating_base_is_refused_unless_bolted_down() {
        let floating =
            TWO_LINK.replace(r#"<joint name="world_to_base" type="fixed">"#, r#"<joint name="world_to_base" type="floating">"#);
        let e = expect_err(&floating, &["floating base", "fixed-base", "world_to_base = 0.0"]);
        assert_eq!(e.location().unwrap().line, 4);
        let m = with_options(&floating, &[("world_to_base", 0.0)]).unwrap();
        assert!((m.joints[0].placement.translation - Vec3::new(0.0, 0.0, 0.5)).norm() < 1e-15);
        let e = with_options(&floating, &[("world_to_base", 0.3)]).unwrap_err();
        assert!(e.to_string().contains("only be locked at its <origin>"), "{e}");
    }

    #[test]
    fn other_tools_elements_and_attributes_are_ignored() {
        let drake = TWO_LINK
            .replace(r#"<robot name="r">"#, r#"<robot name="r" xmlns:drake="http://drake.mit.edu">"#)
            .replace(r#"effort="10" velocity="2"/>"#, r#"effort="10" velocity="2" drake:acceleration="8.57"/>"#)
            .replace(
                "<transmission",
                r#"<frame link="tool0" name="tcp" rpy="0 0 0" xyz="0.09 0 0"/><ros2_control name="x" type="system"><hardware/></ros2_control><transmission"#,
            );
        assert_eq!(parse(&drake).unwrap(), parse(TWO_LINK).unwrap());
    }

    #[test]
    fn unsupported_joint_types_and_branches_are_refused() {
        let prismatic = TWO_LINK.replace(
            r#"type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>"#,
            r#"type="prismatic"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="0.1" effort="1" velocity="1"/>"#,
        );
        expect_err(&prismatic, &["type", "prismatic", "not supported", "locked_joints"]);
        let branch = TWO_LINK.replace(
            "<transmission",
            r#"<joint name="j3" type="revolute"><parent link="l1"/><child link="l3"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
               <link name="l3"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link><transmission"#,
        );
        expect_err(&branch, &["several branches", "j2", "j3"]);
    }

    #[test]
    fn a_revolute_joint_without_limit_is_refused_as_the_specification_and_urdfdom_do() {
        let text = TWO_LINK.replace(
            r#"
    <limit lower="-1" upper="1" effort="10" velocity="2"/></joint>"#,
            "</joint>",
        );
        expect_err(&text, &["joint 'j1'", "needs a <limit>", "continuous"]);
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
