//! Why a plant spec cannot be simulated.

/// Why a [`PlantSpec`](super::PlantSpec) cannot be simulated. `key` is the path of the offending setting.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct PlantError {
    /// Key path, e.g. `joint[1].friction.coulomb_nm` or `collision[0].link`.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

pub(super) fn err(key: impl Into<String>, message: impl Into<String>) -> PlantError {
    PlantError { key: key.into(), message: message.into() }
}
