//! `mrm validate`: the assembled robot and every joint's controller, as the run will see them.

use std::fmt::Write;

use plant_sim::model::RotorModel;

use crate::config::Loaded;

/// A human-readable description of a validated configuration.
pub fn describe(loaded: &Loaded) -> String {
    let mut out = String::new();
    let c = &loaded.config;
    let m = loaded.model();
    let _ = writeln!(
        out,
        "{}: {} ({}-DOF, {})",
        loaded.path.display(),
        c.name,
        m.dof(),
        if c.robot.urdf.is_some() { "URDF" } else { "module assembly" }
    );
    if !c.description.is_empty() {
        let _ = writeln!(out, "  {}", c.description.trim());
    }
    let _ = writeln!(
        out,
        "run: {} s at {} Hz ({} ticks), mode {}, seed {}; plant: {} x{} steps per tick, rotor model {}, gravity {:?} m/s^2",
        c.run.duration_s,
        c.run.control_rate_hz,
        (c.run.duration_s * c.run.control_rate_hz).round(),
        mrm_protocol::config_text(&c.run.mode),
        c.run.seed,
        mrm_protocol::config_text(&c.plant.integrator),
        c.plant.steps_per_period(),
        match m.rotor_model {
            RotorModel::None => "none",
            RotorModel::Armature => "armature (I_m gamma^2 on the diagonal)",
            RotorModel::Exact => "exact (rotor on the previous link, eq. 4 couplings)",
        },
        c.plant.gravity_m_s2
    );
    let _ = writeln!(out, "\njoints (base to tip):");
    let mut dynamics = plant_sim::dynamics::Dynamics::new(m.clone());
    let poses = dynamics.joint_poses(&loaded.plant.initial_q_rad).to_vec();
    for (i, j) in m.joints.iter().enumerate() {
        let world_axis = poses[i].rotation * j.axis;
        let jc = &c.joints[i];
        let _ = writeln!(
            out,
            "  [{i}] {} — module `{}`{}",
            j.name,
            jc.module,
            jc.link.as_ref().map(|l| format!(", link `{l}`")).unwrap_or_default()
        );
        let _ = writeln!(
            out,
            "      origin {:.4?} m, axis (world at q0) {:.4?}; mass {:.4} kg, COM {:.4?} m",
            [poses[i].translation.x, poses[i].translation.y, poses[i].translation.z],
            [world_axis.x, world_axis.y, world_axis.z],
            j.body.mass,
            [j.body.com.x, j.body.com.y, j.body.com.z]
        );
        let p = &loaded.plant.joints[i];
        let _ = writeln!(
            out,
            "      rotor I_m {:e} kg m^2, gear {}, armature {:.4} kg m^2; motor limit {} N m; q0 {:.4} rad",
            j.rotor.inertia_kgm2,
            j.rotor.gear_ratio,
            j.rotor.armature(),
            p.motor_torque_limit_nm,
            loaded.plant.initial_q_rad[i]
        );
        let module = &c.modules[&jc.module];
        let l = &j.limits;
        let show = |v: f64, unit: &str| if v.is_finite() { format!("{v:.4} {unit}") } else { "none".to_string() };
        let _ = writeln!(
            out,
            "      limits: position [{}, {}]; effort: URDF {} | module peak {:.4} N m{}; velocity: URDF {} | module {}",
            show(l.lower_rad, "rad"),
            show(l.upper_rad, "rad"),
            show(l.effort_nm, "N m"),
            p.motor_torque_limit_nm * j.rotor.gear_ratio,
            module.continuous_torque_nm.map(|c| format!(", continuous {c:.4} N m")).unwrap_or_default(),
            show(l.velocity_rad_s, "rad/s"),
            module.max_velocity_rad_s.map(|v| format!("{v:.4} rad/s")).unwrap_or_else(|| "not rated".into()),
        );
        let s = &loaded.joints[i];
        let _ = writeln!(out, "      controller: {}", controller_line(&jc.controller, s));
        let _ = writeln!(out, "      reference = {}", mrm_protocol::config_text(&s.reference));
    }
    let total: f64 = m.joints.iter().map(|j| j.body.mass).sum();
    let _ = writeln!(out, "  total moving mass {total:.3} kg");
    for note in &m.balanced_inertias {
        let _ = writeln!(out, "  [robot] balance_inertia: {note}");
    }
    for (k, p) in c.collisions.iter().enumerate() {
        let _ = writeln!(
            out,
            "collision[{k}]: {} N half-sine on {} at {:?} m ({} frame dir {:?}), {}..{} s, measured fraction {}",
            p.peak_n,
            p.link,
            p.point_m,
            mrm_protocol::config_text(&p.direction_frame),
            p.direction,
            p.start_s,
            p.start_s + p.duration_s,
            p.measured_fraction
        );
    }
    for (k, o) in c.obstacles.iter().enumerate() {
        let _ = writeln!(out, "obstacle[{k}] = {}", mrm_protocol::config_text(o));
    }
    out
}

/// What `validate` says of a joint's controller: the module program and its terms, or the
/// built-in law's profile, variant and overrides.
fn controller_line(config: &joint_agent::ControllerConfig, s: &crate::config::JointSetup) -> String {
    if let Some(program) = &s.program {
        let terms: Vec<&str> = program.declaration.terms.iter().map(|t| t.name.as_str()).collect();
        let what =
            if program.argv.is_empty() { program.declaration.build.clone() } else { format!("`{}`", program.argv.join(" ")) };
        return format!(
            "module program {what}, params {}; logs {} term(s): {}",
            program.params,
            terms.len(),
            if terms.is_empty() { "none".to_string() } else { terms.join(", ") }
        );
    }
    let overrides = config.overridden();
    format!(
        "profile {}, variant {}{}; B = {:.1} rad/s^2 per N m",
        mrm_protocol::config_text(&config.profile),
        mrm_protocol::config_text(&s.variant),
        if overrides.is_empty() { String::new() } else { format!(", overrides: {}", overrides.join(", ")) },
        s.params.input_gain(),
    )
}
