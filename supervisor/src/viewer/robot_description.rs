//! The robot description a viewer loads: a URDF written from the plant's own model.
//!
//! Every run has a [`RobotModel`] (read from a URDF or built from a module assembly), so the
//! description is written from it rather than copied from the config's file: the same kinematics
//! the plant integrates, the same link names as `/tf`, for URDF and assembly configs alike. Fixed
//! links that the loader merged into their moving parent come back as fixed joints to frames.
//! The model has no geometry, so the visuals are drawn from the kinematics: a cylinder along each
//! joint axis (the module's housing) and a thinner one from each link's origin to every joint
//! and frame it carries (the link). A mesh of the config's URDF is not carried (a run directory
//! has no mesh files to point at).
//!
//! The description holds the masses and inertias of the model as well: read back by the
//! project's URDF loader it gives the same model, kinematics and mass properties
//! (`a_written_description_reads_back_as_the_same_model`).

use std::fmt::Write;

use plant_sim::model::{Mat3, Pose, RobotModel, Vec3};

use super::rotation_z_to;

/// Colour of the module housings (RGBA).
const HOUSING_RGBA: &str = "0.85 0.45 0.1 1";
/// Colour of the links.
const LINK_RGBA: &str = "0.7 0.72 0.75 1";

/// The URDF text of `model` (see the module docs).
pub fn urdf_of(model: &RobotModel) -> String {
    let radius = housing_radius_m(model);
    let mut out = String::with_capacity(4096);
    let _ = writeln!(out, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        out,
        "<!-- Written by mrm from the run's robot model: kinematics and mass properties of the plant; visuals drawn from the kinematics. -->"
    );
    let _ = writeln!(out, "<robot name=\"{}\">", xml(&model.name));
    // The base: a plate, and the link up to the first joint.
    let _ = writeln!(out, "  <link name=\"{}\">", xml(&model.base_link));
    let plate = Pose { rotation: Mat3::identity(), translation: Vec3::new(0.0, 0.0, -0.25 * radius) };
    visual(&mut out, &plate, &format!("<cylinder radius=\"{}\" length=\"{}\"/>", 2.0 * radius, 0.5 * radius), LINK_RGBA);
    for p in children_of(model, None) {
        segment(&mut out, &p, radius);
    }
    let _ = writeln!(out, "  </link>");
    for (i, joint) in model.joints.iter().enumerate() {
        let _ = writeln!(out, "  <link name=\"{}\">", xml(&joint.link_name));
        let b = &joint.body;
        let m = &b.inertia_com;
        let _ = writeln!(
            out,
            "    <inertial>\n      <origin xyz=\"{}\" rpy=\"{}\"/>\n      <mass value=\"{}\"/>\n      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>\n    </inertial>",
            triple([b.com.x, b.com.y, b.com.z]),
            triple([0.0; 3]),
            b.mass,
            m[(0, 0)],
            m[(0, 1)],
            m[(0, 2)],
            m[(1, 1)],
            m[(1, 2)],
            m[(2, 2)]
        );
        let housing = Pose { rotation: rotation_z_to(&joint.axis), translation: Vec3::zeros() };
        visual(&mut out, &housing, &format!("<cylinder radius=\"{radius}\" length=\"{}\"/>", 2.4 * radius), HOUSING_RGBA);
        for p in children_of(model, Some(i)) {
            segment(&mut out, &p, radius);
        }
        let _ = writeln!(out, "  </link>");
        let parent = if i == 0 { &model.base_link } else { &model.joints[i - 1].link_name };
        let l = &joint.limits;
        let mut limit =
            format!("<limit effort=\"{}\" velocity=\"{}\"", finite_or(l.effort_nm, 1e9), finite_or(l.velocity_rad_s, 1e9));
        let bounded = l.lower_rad.is_finite() && l.upper_rad.is_finite();
        if bounded {
            let _ = write!(limit, " lower=\"{}\" upper=\"{}\"", l.lower_rad, l.upper_rad);
        }
        limit.push_str("/>");
        let _ = writeln!(
            out,
            "  <joint name=\"{}\" type=\"{}\">\n    <parent link=\"{}\"/>\n    <child link=\"{}\"/>\n    {}\n    <axis xyz=\"{}\"/>\n    {limit}\n  </joint>",
            xml(&joint.name),
            if bounded { "revolute" } else { "continuous" },
            xml(parent),
            xml(&joint.link_name),
            origin(&joint.placement),
            triple([joint.axis.x, joint.axis.y, joint.axis.z]),
        );
    }
    for frame in &model.frames {
        let parent = frame.joint.map_or(&model.base_link, |k| &model.joints[k].link_name);
        let _ = writeln!(out, "  <link name=\"{}\"/>", xml(&frame.name));
        let _ = writeln!(
            out,
            "  <joint name=\"{}_fixed\" type=\"fixed\">\n    <parent link=\"{}\"/>\n    <child link=\"{}\"/>\n    {}\n  </joint>",
            xml(&frame.name),
            xml(parent),
            xml(&frame.name),
            origin(&frame.placement)
        );
    }
    out.push_str("</robot>\n");
    out
}

/// The points a link carries, in its frame: the origins of the joints and frames attached to it.
fn children_of(model: &RobotModel, link: Option<usize>) -> Vec<Vec3> {
    let next = match link {
        None => model.joints.first(),
        Some(i) => model.joints.get(i + 1),
    };
    next.map(|j| j.placement.translation)
        .into_iter()
        .chain(model.frames.iter().filter(|f| f.joint == link).map(|f| f.placement.translation))
        .collect()
}

/// A radius for the housings that suits the arm's size: a tenth of its mean segment, within
/// 5 mm to 6 cm.
fn housing_radius_m(model: &RobotModel) -> f64 {
    let lengths: Vec<f64> = model.joints.iter().map(|j| j.placement.translation.norm()).filter(|l| *l > 1e-6).collect();
    let mean = if lengths.is_empty() { 0.3 } else { lengths.iter().sum::<f64>() / lengths.len() as f64 };
    (0.1 * mean).clamp(0.005, 0.06)
}

/// A link cylinder from the link's origin to `to`.
fn segment(out: &mut String, to: &Vec3, radius: f64) {
    let length = to.norm();
    if length < 1e-6 {
        return;
    }
    let pose = Pose { rotation: rotation_z_to(&(to / length)), translation: to / 2.0 };
    visual(out, &pose, &format!("<cylinder radius=\"{}\" length=\"{length}\"/>", 0.55 * radius), LINK_RGBA);
}

fn visual(out: &mut String, pose: &Pose, geometry: &str, rgba: &str) {
    let _ = writeln!(
        out,
        "    <visual>\n      {}\n      <geometry>{geometry}</geometry>\n      <material name=\"\"><color rgba=\"{rgba}\"/></material>\n    </visual>",
        origin(pose)
    );
}

fn origin(pose: &Pose) -> String {
    let t = &pose.translation;
    format!("<origin xyz=\"{}\" rpy=\"{}\"/>", triple([t.x, t.y, t.z]), triple(rpy_of(&pose.rotation)))
}

fn triple(v: [f64; 3]) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

fn finite_or(x: f64, other: f64) -> f64 {
    if x.is_finite() { x } else { other }
}

/// The URDF angles of a rotation: `R = Rz(yaw) Ry(pitch) Rx(roll)`, the inverse of
/// [`plant_sim::model::rpy_to_matrix`].
pub fn rpy_of(r: &Mat3) -> [f64; 3] {
    let sin_pitch = (-r[(2, 0)]).clamp(-1.0, 1.0);
    let pitch = sin_pitch.asin();
    if sin_pitch.abs() > 1.0 - 1e-12 {
        // Gimbal lock: roll and yaw share one axis; put it all in yaw.
        let yaw = (-r[(0, 1)]).atan2(r[(1, 1)]);
        return [0.0, pitch, yaw];
    }
    [r[(2, 1)].atan2(r[(2, 2)]), pitch, r[(1, 0)].atan2(r[(0, 0)])]
}

/// Escapes text for an XML attribute.
fn xml(s: &str) -> String {
    s.replace('&', "&amp;").replace('"', "&quot;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use plant_sim::model::rpy_to_matrix;

    #[test]
    fn rpy_of_inverts_the_urdf_convention() {
        let mut worst: f64 = 0.0;
        for k in 0..500 {
            let f = k as f64;
            let rpy = [(f * 0.37).sin() * 3.1, (f * 0.11).cos() * 1.5, (f * 0.73).sin() * 3.1];
            let r = rpy_to_matrix(rpy);
            let back = rpy_to_matrix(rpy_of(&r));
            worst = worst.max((back - r).abs().max());
        }
        // Gimbal lock.
        let r = rpy_to_matrix([0.3, std::f64::consts::FRAC_PI_2, -0.4]);
        worst = worst.max((rpy_to_matrix(rpy_of(&r)) - r).abs().max());
        assert!(worst < 1e-12, "worst {worst}");
    }

    #[test]
    fn a_cylinder_is_turned_onto_its_segment() {
        for u in [Vec3::x(), -Vec3::z(), Vec3::z(), Vec3::new(0.3, -0.4, 0.5).normalize()] {
            let r = rotation_z_to(&u);
            assert!((r * Vec3::z() - u).norm() < 1e-12, "{u:?}");
        }
    }
}
