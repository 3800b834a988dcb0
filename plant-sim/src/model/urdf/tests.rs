//! Reader tests: what is read, what is refused and how it is reported.

use super::*;

fn parse(text: &str) -> Result<RobotModel, UrdfError> {
    parse_urdf(text, Path::new("test.urdf"))
}

const TWO_LINK: &str = r#"<?xml version="1.0"?>
<robot name="r">
  <link name="world"/>
  <joint name="world_to_base" type="fixed"><parent link="world"/><child link="base"/><origin xyz="0 0 0.5"/></joint>
  <link name="base"><inertial><mass value="3"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
<visual><geometry><mesh filename="package://x/base.dae"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 2"/>
<limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
  <link name="l1"><inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/></joint>
  <link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="tool" type="fixed"><parent link="l2"/><child link="tool0"/><origin xyz="0.1 0 0"/></joint>
  <link name="tool0"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type></transmission>
  <gazebo reference="l1"><material>Gazebo/Orange</material></gazebo>
</robot>"#;

#[test]
fn fixed_joints_are_merged_and_kept_as_frames() {
    let m = parse(TWO_LINK).unwrap();
    assert_eq!(m.dof(), 2);
    assert_eq!(m.base_link, "world");
    // world -> base fixed: joint 1 sits 0.5 m up.
    assert!((m.joints[0].placement.translation - Vec3::new(0.0, 0.0, 0.5)).norm() < 1e-15);
    assert!((m.joints[0].axis - Vec3::z()).norm() < 1e-15, "axis is normalised");
    // tool0 (1 kg at 0.1 m) merged into l2 (1 kg at 0): 2 kg at 0.05 m.
    let b = &m.joints[1].body;
    assert!((b.mass - 2.0).abs() < 1e-15);
    assert!((b.com - Vec3::new(0.05, 0.0, 0.0)).norm() < 1e-15);
    assert!((b.inertia_com[(1, 1)] - (0.02 + 2.0 * 0.05 * 0.05)).abs() < 1e-15);
    assert!(m.frame("tool0").is_some());
    assert_eq!(m.frame("base").unwrap().joint, None);
    assert!(m.joints[1].limits.upper_rad.is_infinite(), "continuous joints have no position limit");
    assert_eq!(m.joints[0].limits.effort_nm, 10.0);
}

fn expect_err(text: &str, needles: &[&str]) -> UrdfError {
    let e = parse(text).expect_err("must be refused");
    let msg = e.to_string();
    for n in needles {
        assert!(msg.contains(n), "message `{msg}` lacks `{n}`");
    }
    e
}

#[test]
fn a_malformed_number_is_an_error_not_a_zero() {
    let e = expect_err(
        &TWO_LINK.replace(r#"<mass value="1"/><inertia ixx="0.01""#, r#"<mass value="1.0kg"/><inertia ixx="0.01""#),
        &["mass", "value", "1.0kg", "link 'l1'"],
    );
    assert!(e.location().unwrap().line >= 8);
}

#[test]
fn a_vector_with_a_trailing_garbage_token_is_an_error() {
    expect_err(
        &TWO_LINK.replace(r#"<origin xyz="0.2 0 0"/>"#, r#"<origin xyz="0.2 0 0 x"/>"#),
        &["origin", "xyz", "4 components"],
    );
    expect_err(&TWO_LINK.replace(r#"<origin xyz="0.2 0 0"/>"#, r#"<origin xyz="0.2 zero 0"/>"#), &["xyz", "zero"]);
    expect_err(&TWO_LINK.replace(r#"<origin xyz="0.2 0 0"/>"#, r#"<origin xyz="0.2 nan 0"/>"#), &["xyz", "nan"]);
}

#[test]
fn a_missing_inertial_is_zero_mass_as_the_specification_says() {
    // l2 has no <inertial>; tool0 (1 kg) is merged into it, so joint j2 still moves mass.
    let text = TWO_LINK.replace(
        r#"<link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
        r#"<link name="l2"/>"#,
    );
    let m = parse(&text).unwrap();
    assert!((m.joints[1].body.mass - 1.0).abs() < 1e-15);
    assert!((m.joints[1].body.com - Vec3::new(0.1, 0.0, 0.0)).norm() < 1e-15);
}

#[test]
fn a_joint_that_moves_no_inertia_makes_the_mass_matrix_singular_and_is_named() {
    let text = TWO_LINK
        .replace(
            r#"<link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
            r#"<link name="l2"/>"#,
        )
        .replace(
            r#"<link name="tool0"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
            r#"<link name="tool0"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
        );
    let e = expect_err(&text, &["singular", "joint 'j2'", "no inertia about its axis", "l2 without <inertial>", "locked_joints"]);
    assert!(matches!(e, UrdfError::SingularMassMatrix { .. }));
    // A point mass on the axis of j2 carries no inertia about it either.
    let on_axis = text.replace(r#"<mass value="0"/><inertia ixx="0""#, r#"<mass value="2"/><inertia ixx="0""#).replace(
        r#"<joint name="tool" type="fixed"><parent link="l2"/><child link="tool0"/><origin xyz="0.1 0 0"/></joint>"#,
        r#"<joint name="tool" type="fixed"><parent link="l2"/><child link="tool0"/><origin xyz="0 0.1 0"/></joint>"#,
    );
    expect_err(&on_axis, &["joint 'j2'", "no inertia about its axis"]);
}

#[test]
fn xacro_is_elements_in_its_namespace_or_expressions_not_comments_or_declarations() {
    // What every xacro-generated file carries: a comment and a namespace declaration.
    let generated = TWO_LINK.replace(
        r#"<robot name="r">"#,
        r#"<!-- generated by xacro from r.urdf.xacro: ${prefix} -->
<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">"#,
    );
    assert!(parse(&generated).is_ok());
    let macro_ = generated.replace("<transmission", r#"<xacro:property name="l" value="0.2"/><transmission"#);
    expect_err(&macro_, &["<xacro:property>", "unexpanded xacro"]);
    let expr = TWO_LINK.replace(r#"<origin xyz="0.2 0 0"/>"#, r#"<origin xyz="${l} 0 0"/>"#);
    let e = expect_err(&expr, &["`xyz`", "${l} 0 0", "xacro"]);
    assert_eq!(e.location().unwrap().line, 10, "the j2 origin line");
    expect_err(&TWO_LINK.replace("package://x/base.dae", "$(find x)/base.dae"), &["filename", "$(find x)", "xacro"]);
}

const GRIPPER: &str = r#"<joint name="finger_l" type="prismatic"><parent link="l2"/><child link="fl"/><origin xyz="0 0.01 0"/>
<axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>
  <link name="fl"><inertial><mass value="0.1"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="finger_r" type="prismatic"><parent link="l2"/><child link="fr"/><origin xyz="0 -0.01 0"/>
<axis xyz="0 -1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/><mimic joint="finger_l" multiplier="1" offset="0"/></joint>
  <link name="fr"><inertial><mass value="0.1"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <transmission"#;

fn with_options(text: &str, locked: &[(&str, f64)]) -> Result<RobotModel, UrdfError> {
    let options = UrdfOptions { locked_joints: locked.iter().map(|(k, v)| (k.to_string(), *v)).collect(), ..Default::default() };
    parse_urdf_with(text, Path::new("test.urdf"), &options)
}

#[test]
fn locked_joints_become_fixed_at_their_position_and_mimic_joints_follow() {
    let text = TWO_LINK.replacen("<transmission", GRIPPER, 1);
    let e = parse(&text).expect_err("unlocked prismatic fingers");
    assert!(e.to_string().contains("finger_l") && e.to_string().contains("locked_joints"), "{e}");
    // Locking the leader locks its mimic joint at multiplier * value + offset.
    let m = with_options(&text, &[("finger_l", 0.03)]).unwrap();
    assert_eq!(m.dof(), 2);
    // l2 (1 kg at 0) + tool0 (1 kg at x 0.1) + fingers (0.1 kg at y +-(0.01 + 0.03)).
    let b = &m.joints[1].body;
    assert!((b.mass - 2.2).abs() < 1e-14);
    assert!((b.com - Vec3::new(0.1 / 2.2, 0.0, 0.0)).norm() < 1e-15, "symmetric fingers: {:?}", b.com);
    let ixx_fingers = 2.0 * 0.1 * 0.04f64.powi(2);
    assert!((b.inertia_com[(0, 0)] - (0.02 + 2e-5 + ixx_fingers)).abs() < 1e-12, "{}", b.inertia_com);
    assert!(m.frame("fl").is_some() && m.frame("fr").is_some());
    // A revolute joint locked at an angle rotates what it carries.
    let m = with_options(TWO_LINK, &[("j2", std::f64::consts::FRAC_PI_2)]).unwrap();
    assert_eq!(m.dof(), 1);
    let tool = m.frame("tool0").unwrap();
    assert!((tool.placement.translation - Vec3::new(0.2, 0.0, -0.1)).norm() < 1e-15, "{:?}", tool.placement);
}

#[test]
fn locking_is_checked() {
    let text = TWO_LINK.replacen("<transmission", GRIPPER, 1);
    let e = with_options(&text, &[("finger_x", 0.0)]).unwrap_err();
    assert!(matches!(&e, UrdfError::UnknownLockedJoint { joint, .. } if joint == "finger_x"), "{e}");
    assert!(e.to_string().contains("finger_l"), "lists the joints: {e}");
    let e = with_options(&text, &[("finger_l", 0.05)]).unwrap_err();
    assert!(e.to_string().contains("outside the joint's limits [0, 0.04]"), "{e}");
    let e = with_options(&text, &[("finger_l", 0.01), ("tool", 0.0)]).unwrap_err();
    assert!(e.to_string().contains("fixed already"), "{e}");
    // The mimic joint alone: its leader is still free.
    let e = with_options(&text, &[("finger_r", 0.01)]).unwrap_err();
    assert!(e.to_string().contains("finger_l") && e.to_string().contains("prismatic"), "{e}");
    let mimic_rev = TWO_LINK.replace(r#"<axis xyz="0 1 0"/></joint>"#, r#"<axis xyz="0 1 0"/><mimic joint="j1"/></joint>"#);
    let e = parse(&mimic_rev).unwrap_err();
    assert!(e.to_string().contains("mimic joint following 'j1'") && e.to_string().contains("locked_joints"), "{e}");
}

#[test]
fn a_floating_base_is_refused_unless_bolted_down() {
    let floating =
        TWO_LINK.replace(r#"<joint name="world_to_base" type="fixed">"#, r#"<joint name="world_to_base" type="floating">"#);
    let e = expect_err(&floating, &["floating base", "fixed-base", "world_to_base = 0.0"]);
    assert_eq!(e.location().unwrap().line, 4);
    let m = with_options(&floating, &[("world_to_base", 0.0)]).unwrap();
    assert!((m.joints[0].placement.translation - Vec3::new(0.0, 0.0, 0.5)).norm() < 1e-15);
    let e = with_options(&floating, &[("world_to_base", 0.3)]).unwrap_err();
    assert!(e.to_string().contains("only be locked at its <origin>"), "{e}");
}

#[test]
fn other_tools_elements_and_attributes_are_ignored() {
    let drake = TWO_LINK
        .replace(r#"<robot name="r">"#, r#"<robot name="r" xmlns:drake="http://drake.mit.edu">"#)
        .replace(r#"effort="10" velocity="2"/>"#, r#"effort="10" velocity="2" drake:acceleration="8.57"/>"#)
        .replace(
            "<transmission",
            r#"<frame link="tool0" name="tcp" rpy="0 0 0" xyz="0.09 0 0"/><ros2_control name="x" type="system"><hardware/></ros2_control><transmission"#,
        );
    assert_eq!(parse(&drake).unwrap(), parse(TWO_LINK).unwrap());
}

#[test]
fn unsupported_joint_types_and_branches_are_refused() {
    let prismatic = TWO_LINK.replace(
        r#"type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>"#,
        r#"type="prismatic"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="0.1" effort="1" velocity="1"/>"#,
    );
    expect_err(&prismatic, &["type", "prismatic", "not supported", "locked_joints"]);
    let branch = TWO_LINK.replace(
        "<transmission",
        r#"<joint name="j3" type="revolute"><parent link="l1"/><child link="l3"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
           <link name="l3"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link><transmission"#,
    );
    expect_err(&branch, &["several branches", "j2", "j3"]);
}

#[test]
fn a_revolute_joint_without_limit_is_refused_as_the_specification_and_urdfdom_do() {
    let text = TWO_LINK.replace(
        r#"
<limit lower="-1" upper="1" effort="10" velocity="2"/></joint>"#,
        "</joint>",
    );
    expect_err(&text, &["joint 'j1'", "needs a <limit>", "continuous"]);
}

#[test]
fn a_second_root_and_loops_are_refused() {
    let second_root = TWO_LINK.replace("<transmission", r#"<link name="stray"/><transmission"#);
    expect_err(&second_root, &["second root", "stray"]);
    let looped = TWO_LINK.replace(
        "<transmission",
        r#"<joint name="back" type="fixed"><parent link="l2"/><child link="l1"/></joint><transmission"#,
    );
    expect_err(&looped, &["loop", "l1"]);
}

#[test]
fn xml_syntax_errors_carry_a_position() {
    let e = expect_err("<robot name=\"r\">\n  <link name=\"a\">\n</robot>", &["test.urdf:"]);
    assert!(matches!(e, UrdfError::Xml { .. }));
}

#[test]
fn a_joint_naming_a_missing_link_is_refused() {
    expect_err(&TWO_LINK.replace(r#"<child link="l2"/>"#, r#"<child link="l9"/>"#), &["no link named 'l9'"]);
}

/// A link whose inertia violates the triangle inequality (I1 + I2 - I3 = -1/3 of I3, in rotated
/// axes): refused with the way out named; with `balance_inertia`, loaded with the two smaller
/// principal moments raised to I1 + I2 = I3, the largest, the principal axes, the mass and the
/// centre of mass kept, and the change reported.
#[test]
fn a_triangle_inequality_violation_is_refused_or_balanced_on_request() {
    let bad = r#"<link name="l2"><inertial><origin xyz="0 0 0" rpy="0.3 -0.2 0.5"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>"#;
    let text = TWO_LINK.replacen(
        r#"<link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
        bad,
        1,
    );
    assert_ne!(text, TWO_LINK);
    let e = parse(&text).expect_err("refused by default");
    assert!(e.to_string().contains("triangle inequality") && e.to_string().contains("balance_inertia = true"), "{e}");
    let options = UrdfOptions { balance_inertia: true, ..Default::default() };
    let m = parse_urdf_with(&text, Path::new("test.urdf"), &options).unwrap();
    assert_eq!(m.balanced_inertias.len(), 1, "{:?}", m.balanced_inertias);
    assert!(m.balanced_inertias[0].contains("link 'l2'"), "{:?}", m.balanced_inertias);
    // The link's own balanced tensor: l2 carries the merged tool0, so balance the file's tensor
    // independently here and compare principal moments and axes.
    let rot = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.5);
    let tensor =
        rot.matrix() * nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(0.01, 0.01, 0.03)) * rot.matrix().transpose();
    let body = crate::model::BodyInertia { mass: 1.0, com: nalgebra::Vector3::zeros(), inertia_com: tensor };
    let balanced = body.balanced().expect("needs balancing");
    let moments = balanced.principal_moments();
    for (got, want) in moments.iter().zip([0.015, 0.015, 0.03]) {
        assert!((got - want).abs() < 1e-14, "{moments:?}");
    }
    // The largest principal axis is the file's z axis, rotated: unchanged.
    let axis = rot * nalgebra::Vector3::z();
    assert!(((balanced.inertia_com * axis) - 0.03 * axis).norm() < 1e-14);
    assert!(balanced.validate().is_ok());
    assert!(body.balanced().unwrap().balanced().is_none(), "a balanced body needs nothing more");
}
