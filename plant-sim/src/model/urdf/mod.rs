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

mod elements;
mod error;
mod locking;
#[cfg(test)]
mod tests;
mod tree;
mod xml;

use std::path::Path;

use roxmltree::{Document, Node};

use super::{BodyInertia, JointLimits, Pose, RobotModel, Vec3};
pub use error::{Location, UrdfError, UrdfOptions};

/// Reads a URDF file. Rotors are set to [`Rotor::NONE`](super::Rotor::NONE); the caller assigns the modules'.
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
    let reader = Reader { doc: &doc, file, options: &options, balanced: Default::default() };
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
    Reader { doc: &doc, file, options, balanced: Default::default() }.read()
}

struct Reader<'a, 'input> {
    doc: &'a Document<'input>,
    file: &'a Path,
    options: &'a UrdfOptions,
    /// What `balance_inertia` changed, one line per link.
    balanced: std::cell::RefCell<Vec<String>>,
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
