//! The arm as a viewer draws it, from the plant's own model: link poses (`foxglove.FrameTransforms`),
//! obstacles and contacts (`foxglove.SceneUpdate`), events as log lines (`foxglove.Log`).
//!
//! The link poses are the forward kinematics of [`plant_sim::dynamics::Dynamics`] at the logged
//! `q` (the true position, not the encoder's), one transform per joint from its parent link to
//! the link it moves, as `robot_state_publisher` publishes them, plus the fixed frames; composed
//! from the base they are the world poses `mrm dynamics` prints as `link_poses`. Contacts are the
//! probe points (`[[obstacle]] probes`, by default every joint origin and fixed frame on a moving
//! link) that lie inside an obstacle at that `q`, found with the plant's own penetration test.

use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, FrameTransforms, Log, Pose as FoxPose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, Timestamp, Vector3,
};
use mrm_protocol::events::{EventRecord, EventSource, RunEvent};
use nalgebra::{Rotation3, UnitQuaternion};
use plant_sim::dynamics::Dynamics;
use plant_sim::model::{Pose, Vec3, axis_angle};

use super::rotation_z_to;
use plant_sim::physics::contact::Obstacle;
use plant_sim::{PlantError, PlantSpec};

/// The arm's frames and environment, ready to be sampled at a `q` (see the module docs).
pub struct ArmScene {
    dynamics: Dynamics,
    /// Per joint: the frame of its parent link (the base for the first).
    parent_frames: Vec<String>,
    /// Fixed frames: (parent link, frame name, pose in the parent link).
    fixed_frames: Vec<(String, String, Pose)>,
    obstacles: Vec<(Obstacle, Vec<(usize, Vec3)>)>,
    base_frame: String,
    /// Size of a contact marker, m.
    marker_m: f64,
    scratch: Vec<f64>,
}

/// Simulated time in ns as a message timestamp.
pub fn timestamp(time_ns: u64) -> Timestamp {
    Timestamp::new((time_ns / 1_000_000_000) as u32, (time_ns % 1_000_000_000) as u32)
}

fn vector(v: &Vec3) -> Vector3 {
    Vector3 { x: v.x, y: v.y, z: v.z }
}

fn quaternion(r: &plant_sim::model::Mat3) -> Quaternion {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }
}

fn fox_pose(p: &Pose) -> FoxPose {
    FoxPose { position: Some(vector(&p.translation)), orientation: Some(quaternion(&p.rotation)) }
}

impl ArmScene {
    /// The scene of a plant: its model and obstacles. Fails as the plant would on an obstacle
    /// probe naming an unknown link.
    pub fn new(spec: &PlantSpec) -> Result<ArmScene, PlantError> {
        let model = &spec.model;
        let parent_frames = (0..model.dof())
            .map(|i| if i == 0 { model.base_link.clone() } else { model.joints[i - 1].link_name.clone() })
            .collect();
        let fixed_frames = model
            .frames
            .iter()
            .map(|f| {
                (f.joint.map_or(model.base_link.clone(), |k| model.joints[k].link_name.clone()), f.name.clone(), f.placement)
            })
            .collect();
        let obstacles = spec.obstacles.iter().cloned().zip(spec.contact_probes()?).collect();
        let reach: f64 = model.joints.iter().map(|j| j.placement.translation.norm()).sum();
        Ok(ArmScene {
            dynamics: Dynamics::new(model.clone()),
            parent_frames,
            fixed_frames,
            obstacles,
            base_frame: model.base_link.clone(),
            marker_m: (0.04 * reach).clamp(0.01, 0.08),
            scratch: vec![0.0; model.dof()],
        })
    }

    /// The link transforms at `q` (chain order, then the fixed frames), stamped `time_ns`.
    pub fn transforms(&mut self, q: &[f64], time_ns: u64) -> FrameTransforms {
        let stamp = timestamp(time_ns);
        let model = self.dynamics.model();
        let mut transforms = Vec::with_capacity(model.dof() + self.fixed_frames.len());
        for (i, joint) in model.joints.iter().enumerate() {
            let local = Pose {
                rotation: joint.placement.rotation * axis_angle(&joint.axis, q[i]),
                translation: joint.placement.translation,
            };
            transforms.push(FrameTransform {
                timestamp: Some(stamp),
                parent_frame_id: self.parent_frames[i].clone(),
                child_frame_id: joint.link_name.clone(),
                translation: Some(vector(&local.translation)),
                rotation: Some(quaternion(&local.rotation)),
            });
        }
        for (parent, name, pose) in &self.fixed_frames {
            transforms.push(FrameTransform {
                timestamp: Some(stamp),
                parent_frame_id: parent.clone(),
                child_frame_id: name.clone(),
                translation: Some(vector(&pose.translation)),
                rotation: Some(quaternion(&pose.rotation)),
            });
        }
        FrameTransforms { transforms }
    }

    /// The obstacles as entities that last for the whole run (`obstacle/K`, K from 0 in config
    /// order): a sphere, or a plane drawn as a thin 2 m x 2 m slab.
    pub fn obstacles(&self, time_ns: u64) -> SceneUpdate {
        let grey = Color { r: 0.55, g: 0.6, b: 0.65, a: 0.45 };
        let entities = self
            .obstacles
            .iter()
            .enumerate()
            .map(|(k, (ob, _))| {
                let mut entity = self.entity(&format!("obstacle/{k}"), time_ns);
                match ob {
                    Obstacle::Sphere { center_m, radius_m, .. } => entity.spheres.push(SpherePrimitive {
                        pose: Some(fox_pose(&Pose {
                            rotation: nalgebra::Matrix3::identity(),
                            translation: Vec3::from(*center_m),
                        })),
                        size: Some(Vector3 { x: 2.0 * radius_m, y: 2.0 * radius_m, z: 2.0 * radius_m }),
                        color: Some(grey),
                    }),
                    Obstacle::Plane { point_m, normal, .. } => {
                        let n = Vec3::from(*normal).normalize();
                        let thickness = 0.004;
                        let rotation = rotation_z_to(&n);
                        entity.cubes.push(CubePrimitive {
                            pose: Some(fox_pose(&Pose { rotation, translation: Vec3::from(*point_m) - n * (thickness / 2.0) })),
                            size: Some(Vector3 { x: 2.0, y: 2.0, z: thickness }),
                            color: Some(grey),
                        });
                    }
                }
                entity
            })
            .collect();
        SceneUpdate { deletions: vec![], entities }
    }

    /// The contacts at `q`: one entity (`contacts`) with a red sphere at every probe point inside
    /// an obstacle (none when the arm touches nothing; the entity is replaced at each sample).
    pub fn contacts(&mut self, q: &[f64], time_ns: u64) -> SceneUpdate {
        self.scratch.copy_from_slice(q);
        let poses = self.dynamics.joint_poses(&self.scratch).to_vec();
        let mut entity = self.entity("contacts", time_ns);
        let red = Color { r: 0.9, g: 0.1, b: 0.1, a: 0.9 };
        for (ob, probes) in &self.obstacles {
            for (joint, point) in probes {
                let world = poses[*joint].transform_point(point);
                let (depth, _) = ob.penetration(&world);
                if depth > 0.0 {
                    entity.spheres.push(SpherePrimitive {
                        pose: Some(fox_pose(&Pose { rotation: nalgebra::Matrix3::identity(), translation: world })),
                        size: Some(Vector3 { x: self.marker_m, y: self.marker_m, z: self.marker_m }),
                        color: Some(red),
                    });
                }
            }
        }
        SceneUpdate { deletions: vec![], entities: vec![entity] }
    }

    fn entity(&self, id: &str, time_ns: u64) -> SceneEntity {
        SceneEntity {
            timestamp: Some(timestamp(time_ns)),
            frame_id: self.base_frame.clone(),
            id: id.to_string(),
            // None (zero): until replaced.
            lifetime: None,
            frame_locked: true,
            ..Default::default()
        }
    }

    /// Whether the scene has obstacles (no `/scene` messages otherwise).
    pub fn has_obstacles(&self) -> bool {
        !self.obstacles.is_empty()
    }
}

/// `events.jsonl`'s `line` as a log panel shows it: its kind, then each of its own fields as
/// `key=value` (strings unquoted, nested values as JSON), the tick first when it has one; the
/// wall and monotonic times and the source (the log line's time and name) left out. A line that
/// is not a JSON object stays as it is.
pub fn log_message(line: &str) -> String {
    use std::fmt::Write;
    let Ok(serde_json::Value::Object(map)) = serde_json::from_str::<serde_json::Value>(line) else {
        return line.to_string();
    };
    let mut out = String::with_capacity(line.len());
    if let Some(tick) = map.get("tick") {
        let _ = write!(out, "tick {tick}: ");
    }
    out.push_str(map.get("kind").and_then(|k| k.as_str()).unwrap_or("event"));
    for (key, value) in &map {
        if matches!(key.as_str(), "wall_time" | "monotonic_ns" | "source" | "kind" | "tick") {
            continue;
        }
        match value {
            serde_json::Value::String(s) => {
                let _ = write!(out, " {key}={s}");
            }
            other => {
                let _ = write!(out, " {key}={other}");
            }
        }
    }
    out
}

/// An event of `events.jsonl` as a log line: warnings for faults, fallback, rejected commands
/// and takeovers, errors for deaths, losses and exhausted budgets, info for the rest. The
/// message is the line made readable ([`log_message`]); `/events` keeps the JSON.
pub fn log_of(event: &EventRecord, line: &str, time_ns: u64) -> Log {
    use foxglove::messages::log::Level;
    let level = match &event.event {
        RunEvent::ProcessDied { .. }
        | RunEvent::ProcessKilled { .. }
        | RunEvent::RestartLimitExceeded { .. }
        | RunEvent::JointDown { .. }
        | RunEvent::HostLost { .. }
        | RunEvent::StandbyDiverged { .. }
        | RunEvent::StandbyDown { .. } => Level::Error,
        RunEvent::FaultStarted { .. }
        | RunEvent::FallbackStart { .. }
        | RunEvent::FallbackSafeAction { .. }
        | RunEvent::CommandRejected { .. }
        | RunEvent::TickLate { .. }
        | RunEvent::StandbyTakeover { .. }
        | RunEvent::ProcessRestarted { .. }
        | RunEvent::HostRefused { .. }
        | RunEvent::Interrupted => Level::Warning,
        _ => Level::Info,
    };
    Log {
        timestamp: Some(timestamp(time_ns)),
        level: level as i32,
        message: log_message(line),
        name: match event.source {
            EventSource::Supervisor => "supervisor".into(),
            EventSource::Plant => "plant".into(),
        },
        file: String::new(),
        line: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::log_message;

    /// The log panel shows what happened, not the record's bookkeeping: the raw JSON line
    /// (wall time, monotonic ns, source first) filled the panel's width before the event's kind.
    #[test]
    fn a_log_line_reads_as_its_tick_kind_and_fields() {
        let line = r#"{"wall_time":"2026-12-25T12:56:18.797684Z","monotonic_ns":2415745900572,"source":"plant","tick":5000,"kind":"fault_started","fault":0,"joint":2,"fault_kind":"kill"}"#;
        assert_eq!(log_message(line), "tick 5000: fault_started fault=0 fault_kind=kill joint=2");
        let nested = r#"{"wall_time":"x","monotonic_ns":1,"source":"supervisor","kind":"rt_state","process":"plant","state":{"policy":"SCHED_OTHER"}}"#;
        assert_eq!(log_message(nested), r#"rt_state process=plant state={"policy":"SCHED_OTHER"}"#);
        assert_eq!(log_message("not json"), "not json");
    }
}
