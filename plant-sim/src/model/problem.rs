//! [`ModelProblem`]: what [`RobotModel::check_physical`](super::RobotModel::check_physical) refuses.

use super::{InertiaProblem, MAX_GEAR_RATIO, MAX_INERTIA_KGM2, MAX_LENGTH_M, Vec3};

/// What [`RobotModel::check_physical`](super::RobotModel::check_physical) refuses: the first problem found, naming the joint or
/// frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelProblem {
    /// Gravity has a NaN or infinite component.
    #[error("gravity {0:?} is not finite")]
    Gravity([f64; 3]),
    /// A joint (its link, placement, axis or rotor) is not physical.
    #[error("joint '{joint}': {problem}")]
    Joint {
        /// The joint's name.
        joint: String,
        /// What is wrong.
        problem: JointProblem,
    },
    /// A fixed frame's placement is not a finite rigid transform within reach.
    #[error("frame '{0}': placement is not a finite rigid transform")]
    Frame(String),
}

/// See [`ModelProblem::Joint`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JointProblem {
    /// The link's inertia.
    #[error("link '{link}': {source}")]
    Link {
        /// The link's name.
        link: String,
        /// What is wrong with its inertia.
        source: InertiaProblem,
    },
    /// The joint origin is implausibly far.
    #[error("joint origin {0:?} m is more than {MAX_LENGTH_M} m away")]
    FarOrigin([f64; 3]),
    /// Rotor inertia or gear ratio beyond any actuator.
    #[error("rotor inertia {inertia_kgm2} kg m^2 or gear ratio {gear_ratio} beyond {MAX_INERTIA_KGM2} kg m^2 / {MAX_GEAR_RATIO}")]
    HugeRotor {
        /// kg m^2.
        inertia_kgm2: f64,
        /// Gear ratio.
        gear_ratio: f64,
    },
    /// The axis is not a finite unit vector.
    #[error("axis {0:?} is not a finite unit vector")]
    Axis(Vec3),
    /// The placement is not a finite rigid transform.
    #[error("placement is not a finite rigid transform")]
    NotRigid,
    /// The rotor inertia is negative or not finite.
    #[error("rotor inertia {0} kg m^2")]
    RotorInertia(f64),
    /// The gear ratio is not positive and finite.
    #[error("gear ratio {0}")]
    GearRatio(f64),
}
