//! Errors of the URDF reader, with the place in the file they point at.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

use crate::dynamics::SingularMassMatrix;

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
    /// A link inertia that violates the triangle inequality is balanced
    /// ([`crate::model::BodyInertia::balanced`]) instead of refused, and reported in
    /// [`crate::model::RobotModel::balanced_inertias`].
    pub balance_inertia: bool,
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
