//! [`InvalidParameter`]: what a component's `validate()` returns.

/// A parameter a component refuses: its key (relative to the component, as in the config file:
/// `cutoff_hz`, `stiffness_n_per_m`) and why. Configuration readers put the component's path in
/// front (`joint[1].torque_sensor.cutoff_hz`) and add the file and line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct InvalidParameter {
    /// The refused key, relative to the component.
    pub key: &'static str,
    /// Why it is refused, with the value seen (`must be > 0, got -1`).
    pub message: String,
}

impl InvalidParameter {
    /// `key` is refused because of `message`.
    pub fn new(key: &'static str, message: impl Into<String>) -> InvalidParameter {
        InvalidParameter { key, message: message.into() }
    }
}
