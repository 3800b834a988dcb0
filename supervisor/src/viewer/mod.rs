//! What viewers see of a run, through the Foxglove SDK: the same channels in an MCAP file
//! (`mrm export RUN --format mcap`) and live over the Foxglove WebSocket protocol
//! (`mrm run ... --view`). Foxglove opens both; Lichtblick opens the file.
//!
//! | topic | schema (encoding) | what | rate |
//! |---|---|---|---|
//! | `/joint/NAME` | `mrm.JointRecord` (JSON) | every field of the joint's record, `tick`, `t` | every tick (export), the view rate (live) |
//! | `/plant` | `mrm.PlantState` (JSON) | `q`, `qd`, `tau_applied`, `tau_s`, `contact_torque`, `status` as arrays | as the joints |
//! | `/events` | `mrm.Event` (JSON) | the lines of `events.jsonl` | as they come |
//! | `/robot_description` | `std_msgs/msg/String` (JSON `{"data": URDF}`) | the URDF written from the plant's model ([`robot_description`]) | once, at the start |
//! | `/tf` | `foxglove.FrameTransforms` (protobuf) | every link's transform from its parent ([`scene`]) | `--tf-rate` (export, default 100 Hz), the view rate (live) |
//! | `/scene` | `foxglove.SceneUpdate` (protobuf) | the obstacles (`obstacle/K`) and the probe points in contact (`contacts`), both in every message | as `/tf`, runs with obstacles only |
//! | `/log` | `foxglove.Log` (protobuf) | each event as a log line, warning or error by kind | as `/events` |
//!
//! Message log times are simulated time: ns from the start of the run, so the time axis starts
//! at 1970-01-01 00:00:00 (t = 0 of the run).

pub mod channels;
pub mod client;
mod compat;
pub mod live;
pub mod robot_description;
pub mod scene;
pub mod timeline;

use plant_sim::model::{Mat3, Vec3, axis_angle};

/// Default rate of the 3D channels in an export (`--tf-rate`) and of every channel in a live
/// view (`--view-rate`), Hz.
pub const DEFAULT_VIEW_RATE_HZ: f64 = 100.0;

/// Why the viewer's channels could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The SDK refused a channel.
    #[error("viewer channel {topic}: {message}")]
    Channel {
        /// The channel's topic.
        topic: String,
        /// The SDK's reason.
        message: String,
    },
    /// The run's plant model cannot be drawn (an obstacle probe naming an unknown link).
    #[error("the run's plant: {0}")]
    Model(plant_sim::PlantError),
}

/// A rotation taking the z axis to the unit vector `u` (URDF cylinders and the slab of a plane
/// lie along z).
pub(crate) fn rotation_z_to(u: &Vec3) -> Mat3 {
    let z = Vec3::z();
    let cross = z.cross(u);
    let sin = cross.norm();
    let cos = z.dot(u);
    if sin < 1e-12 {
        return if cos > 0.0 { Mat3::identity() } else { axis_angle(&Vec3::x(), std::f64::consts::PI) };
    }
    axis_angle(&(cross / sin), sin.atan2(cos))
}
