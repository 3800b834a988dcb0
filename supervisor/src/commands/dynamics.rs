//! `mrm dynamics`: the model's dynamics, inspectable from outside.
//!
//! Reads JSON lines `{"q": [...], "qd": [...], "qdd": [...], "tau": [...]}` (`qd`, `qdd`,
//! `tau` optional, zero if absent) and writes one JSON line per input with the mass matrix,
//! gravity, nonlinear effects, Coriolis torques, inverse and forward dynamics, the tip pose and
//! Jacobian (world-aligned, linear rows first, at the origin of the last moving joint's child
//! link), the world pose of every moving link (`link_poses`, by link name: the forward
//! kinematics the viewer's `/tf` carries) and the energies. Joint order is the chain order of
//! the moving joints.

use std::io::{BufRead, Write};

use plant_sim::dynamics::Dynamics;
use plant_sim::model::{Pose, RobotModel};
use serde::Serialize;

/// A bad input line.
#[derive(Debug, thiserror::Error)]
#[error("stdin:{line}: {field}: {message}")]
pub struct InputError {
    /// 1-based line number.
    pub line: usize,
    /// The offending field (or `line` for the line as a whole).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

#[derive(Serialize)]
struct TipPose {
    #[serde(rename = "R")]
    rotation: [[f64; 3]; 3],
    p: [f64; 3],
}

impl From<&Pose> for TipPose {
    fn from(pose: &Pose) -> TipPose {
        TipPose {
            rotation: std::array::from_fn(|r| std::array::from_fn(|c| pose.rotation[(r, c)])),
            p: [pose.translation.x, pose.translation.y, pose.translation.z],
        }
    }
}

#[derive(Serialize)]
struct LinkPose {
    link: String,
    #[serde(flatten)]
    pose: TipPose,
}

#[derive(Serialize)]
struct Output {
    mass_matrix: Vec<Vec<f64>>,
    gravity: Vec<f64>,
    nonlinear_effects: Vec<f64>,
    coriolis: Vec<f64>,
    inverse_dynamics: Vec<f64>,
    forward_dynamics: Vec<f64>,
    tip_pose: TipPose,
    jacobian: Vec<Vec<f64>>,
    link_poses: Vec<LinkPose>,
    kinetic_energy: f64,
    potential_energy: f64,
}

fn field(
    obj: &serde_json::Map<String, serde_json::Value>,
    name: &str,
    n: usize,
    line: usize,
    required: bool,
) -> Result<Vec<f64>, InputError> {
    let bad = |message: String| InputError { line, field: name.to_string(), message };
    match obj.get(name) {
        None if required => Err(bad("missing".into())),
        None | Some(serde_json::Value::Null) => Ok(vec![0.0; n]),
        Some(serde_json::Value::Array(a)) => {
            if a.len() != n {
                return Err(bad(format!("expected {n} numbers (one per joint), got {}", a.len())));
            }
            a.iter()
                .enumerate()
                .map(|(i, v)| match v.as_f64() {
                    Some(x) if x.is_finite() => Ok(x),
                    _ => Err(bad(format!("entry {i} is not a finite number: {v}"))),
                })
                .collect()
        }
        Some(other) => Err(bad(format!("expected an array of numbers, got {other}"))),
    }
}

/// Processes every line of `input`; stops at the first bad line.
pub fn run(model: RobotModel, input: impl BufRead, mut output: impl Write) -> Result<(), InputError> {
    let n = model.dof();
    let mut dynamics = Dynamics::new(model);
    for (k, line) in input.lines().enumerate() {
        let line_no = k + 1;
        let line = line.map_err(|e| InputError { line: line_no, field: "line".into(), message: e.to_string() })?;
        if line.trim().is_empty() {
            continue;
        }
        let value: serde_json::Value = serde_json::from_str(&line).map_err(|e| InputError {
            line: line_no,
            field: "line".into(),
            message: format!("not JSON: {e}"),
        })?;
        let obj = value.as_object().ok_or_else(|| InputError {
            line: line_no,
            field: "line".into(),
            message: "expected a JSON object".into(),
        })?;
        for key in obj.keys() {
            if !["q", "qd", "qdd", "tau"].contains(&key.as_str()) {
                return Err(InputError {
                    line: line_no,
                    field: key.clone(),
                    message: "unknown field (expected q, qd, qdd, tau)".into(),
                });
            }
        }
        let q = field(obj, "q", n, line_no, true)?;
        let qd = field(obj, "qd", n, line_no, false)?;
        let qdd = field(obj, "qdd", n, line_no, false)?;
        let tau = field(obj, "tau", n, line_no, false)?;
        let m = dynamics.mass_matrix(&q);
        let mass_matrix = (0..n).map(|r| (0..n).map(|c| m[(r, c)]).collect()).collect();
        let gravity = dynamics.gravity(&q).to_vec();
        let nonlinear_effects = dynamics.nonlinear_effects(&q, &qd).to_vec();
        let coriolis = dynamics.coriolis(&q, &qd).to_vec();
        let inverse_dynamics = dynamics.rnea(&q, &qd, &qdd, true, None).0.to_vec();
        let forward_dynamics = dynamics.forward_dynamics(&q, &qd, &tau, None).to_vec();
        let j = dynamics.frame_jacobian(&q, n - 1, &Pose::IDENTITY);
        let jacobian = (0..6).map(|r| (0..n).map(|c| j[(r, c)]).collect()).collect();
        let tip_pose = TipPose::from(&dynamics.poses()[n - 1]);
        let link_poses = (dynamics.model().joints.iter().zip(dynamics.poses()))
            .map(|(joint, pose)| LinkPose { link: joint.link_name.clone(), pose: pose.into() })
            .collect();
        let out = Output {
            mass_matrix,
            gravity,
            nonlinear_effects,
            coriolis,
            inverse_dynamics,
            forward_dynamics,
            tip_pose,
            jacobian,
            link_poses,
            kinetic_energy: dynamics.kinetic_energy(&q, &qd),
            potential_energy: dynamics.potential_energy(&q),
        };
        let written = serde_json::to_writer(&mut output, &out).map_err(std::io::Error::from).and_then(|()| writeln!(output));
        match written {
            // The reader went away (`mrm dynamics ... | head`): stop quietly.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
            Err(e) => return Err(InputError { line: line_no, field: "output".into(), message: e.to_string() }),
            Ok(()) => {}
        }
    }
    match output.flush() {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(InputError { line: 0, field: "output".into(), message: e.to_string() })
        }
        _ => Ok(()),
    }
}
