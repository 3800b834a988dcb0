//! A joint's own reference trajectory (defined in `mrm-protocol`, shared with the plant, which
//! logs the reference of every tick). See [`mrm_protocol::reference`] for the keys.

pub use mrm_protocol::reference::{Reference, ReferenceSample};
