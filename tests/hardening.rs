//! Hardening: a corpus of broken configurations and URDFs, each refused by `mrm run`
//! with exit code 2 within a second, a message naming the file and the line/column or key path,
//! no process spawned and no run directory left behind.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::*;

/// One broken input: the files to write into a fresh directory (the first is the config), extra
/// `mrm run` arguments, and the fragments the error message must contain.
struct Case {
    name: &'static str,
    files: Vec<(&'static str, String)>,
    extra: Vec<&'static str>,
    expect: Vec<&'static str>,
}

fn paper() -> String {
    std::fs::read_to_string(repo().join("configs/paper_2dof.toml")).unwrap()
}

fn three_dof() -> String {
    std::fs::read_to_string(repo().join("configs/three_dof.toml"))
        .unwrap()
        .replace("urdf = \"robots/three_dof_mixed.urdf\"", "urdf = \"robot.urdf\"")
}

fn urdf() -> String {
    std::fs::read_to_string(repo().join("configs/robots/three_dof_mixed.urdf")).unwrap()
}

/// `text` with `from` replaced by `to` exactly once (the corpus must change what it says).
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "corpus edit {from:?} must match exactly once");
    text.replacen(from, to, 1)
}

fn config_case(name: &'static str, text: String, expect: Vec<&'static str>) -> Case {
    Case { name, files: vec![("config.toml", text)], extra: vec![], expect }
}

fn urdf_case(name: &'static str, urdf_text: String, expect: Vec<&'static str>) -> Case {
    Case { name, files: vec![("config.toml", three_dof()), ("robot.urdf", urdf_text)], extra: vec![], expect }
}

fn with_fault(fault: &str) -> String {
    format!("{}\n[[fault]]\n{fault}\n", paper())
}

fn corpus() -> Vec<Case> {
    let p = paper();
    let first_joint_module = "name = \"joint1\"\nmodule = \"paper_module\"";
    vec![
        // TOML syntax, keys, types.
        config_case("toml_syntax_error", edit(&p, "seed = 1\n", "seed = = 1\n"), vec!["config.toml:13:", "TOML syntax error"]),
        config_case(
            "unknown_key_with_hint",
            edit(&p, "duration_s = 20.0", "duraton_s = 20.0"),
            vec!["config.toml:11:1", "run.duraton_s", "did you mean `duration_s`?"],
        ),
        config_case(
            "unknown_table_with_hint",
            format!("{p}\n[plnt]\nsubsteps = 2\n"),
            vec!["config.toml:", "plnt", "did you mean `plant`?"],
        ),
        config_case(
            "wrong_type",
            edit(&p, "gear_ratio = 100.0", "gear_ratio = \"100\""),
            vec!["config.toml:27:14", "modules.paper_module.gear_ratio", "invalid type"],
        ),
        config_case(
            "missing_required_key",
            edit(&p, first_joint_module, "name = \"joint1\""),
            vec!["config.toml:", "joint[0]", "missing field `module`"],
        ),
        config_case(
            "unknown_variant_with_hint",
            edit(&p, "rotor_model = \"exact\"", "rotor_model = \"exakt\""),
            vec!["config.toml:18:15", "plant.rotor_model", "did you mean `exact`?"],
        ),
        config_case(
            "unknown_module_with_hint",
            edit(&p, first_joint_module, "name = \"joint1\"\nmodule = \"paper_modul\""),
            vec!["config.toml:", "joint[0].module", "did you mean `paper_module`?"],
        ),
        config_case("unknown_link", edit(&p, "link = \"link_250\"", "link = \"link_25\""), vec!["config.toml:", "joint[0].link"]),
        config_case(
            "unknown_reference_kind",
            edit(&p, "kind = \"cosine\", amplitude_rad = 0.5", "kind = \"cosin\", amplitude_rad = 0.5"),
            vec!["config.toml:", "joint[0].reference", "cosin"],
        ),
        config_case(
            "unknown_controller_variant",
            edit(
                &p,
                "controller = { profile = \"paper_1khz_safe\", variant = \"full\" }\n\n[[joint]]\nname = \"joint2\"",
                "controller = { profile = \"paper_1khz_safe\", variant = \"fulll\" }\n\n[[joint]]\nname = \"joint2\"",
            ),
            vec!["config.toml:", "joint[0].controller.variant", "did you mean `full`?"],
        ),
        config_case(
            "unknown_compression_with_hint",
            format!("{p}\n[record]\ncompression = \"zstdd\"\n"),
            vec!["config.toml:", "record.compression", "did you mean `zstd`?"],
        ),
        config_case(
            "zstd_level_out_of_range",
            format!("{p}\n[record]\ncompression = \"zstd\"\nzstd_level = 40\n"),
            vec!["config.toml:", "record.zstd_level", "must be in [1, 19], got 40"],
        ),
        // Non-physical values.
        config_case("zero_mass", edit(&p, "mass_kg = 1.2", "mass_kg = 0.0"), vec!["config.toml:", "links.link_250.mass_kg"]),
        config_case(
            "negative_rotor_inertia",
            edit(&p, "rotor_inertia_kgm2 = 1.2e-5", "rotor_inertia_kgm2 = -1.2e-5"),
            vec!["config.toml:26:22", "modules.paper_module.rotor_inertia_kgm2"],
        ),
        config_case(
            "nan_gear_ratio",
            edit(&p, "gear_ratio = 100.0", "gear_ratio = nan"),
            vec!["config.toml:27:14", "modules.paper_module.gear_ratio"],
        ),
        config_case(
            "inertia_violating_the_triangle_inequality",
            edit(&p, "ixx = 1.0e-4, iyy = 0.00625", "ixx = 0.02, iyy = 0.00625"),
            vec!["config.toml:", "links.link_250.inertia_kgm2", "triangle"],
        ),
        config_case(
            "torque_limit_below_the_gravity_load",
            edit(&p, "motor_torque_limit_nm = 0.5", "motor_torque_limit_nm = 0.001"),
            vec!["config.toml:", "modules.paper_module.motor_torque_limit_nm", "gravity load"],
        ),
        config_case(
            "negative_duration",
            edit(&p, "duration_s = 20.0", "duration_s = -1.0"),
            vec!["config.toml:11:14", "run.duration_s"],
        ),
        config_case(
            "zero_control_rate",
            edit(&p, "control_rate_hz = 1000.0", "control_rate_hz = 0.0"),
            vec!["config.toml:12:19", "run.control_rate_hz"],
        ),
        config_case(
            "zero_substeps",
            edit(&p, "integrator = \"rk4_adaptive\"", "substeps = 0"),
            vec!["config.toml:17:12", "plant.substeps"],
        ),
        config_case(
            "unknown_integrator",
            edit(&p, "integrator = \"rk4_adaptive\"", "substeps = 5\nintegrator = \"rk5\""),
            vec!["config.toml:18:14", "plant.integrator", "rk4", "ros34pw2"],
        ),
        config_case(
            "negative_tolerance",
            edit(&p, "integrator = \"rk4_adaptive\"", "substeps = 5\nintegrator = \"ros34pw2\"\ntolerance = -1.0"),
            vec!["config.toml:19:13", "plant.tolerance", "> 0"],
        ),
        config_case(
            "contact_substeps_below_substeps",
            edit(&p, "integrator = \"rk4_adaptive\"", "substeps = 5\nintegrator = \"rk4_adaptive\"\ncontact_substeps = 4"),
            vec!["config.toml:19:20", "plant.contact_substeps", "[plant.substeps = 5, 10000], got 4"],
        ),
        config_case(
            "nan_gravity",
            edit(&p, "gravity_m_s2 = [0.0, 0.0, -9.81]", "gravity_m_s2 = [0.0, 0.0, nan]"),
            vec!["config.toml:", "plant.gravity_m_s2"],
        ),
        config_case(
            "negative_controller_weight",
            edit(
                &p,
                "controller = { profile = \"paper_1khz_safe\", variant = \"full\" }\n\n[[joint]]\nname = \"joint2\"",
                "controller = { profile = \"paper_1khz_safe\", variant = \"full\", r_weight = -1.0 }\n\n[[joint]]\nname = \"joint2\"",
            ),
            vec!["config.toml:", "joint[0].controller.r_weight"],
        ),
        config_case(
            "kappa_out_of_range",
            edit(&p, "measured_fraction = 0.7", "measured_fraction = 1.5"),
            vec!["config.toml:", "collision[0].measured_fraction"],
        ),
        // Joint counts and names that do not match.
        config_case(
            "initial_positions_for_the_wrong_joint_count",
            edit(&p, "integrator = \"rk4_adaptive\"", "substeps = 5\ninitial_q_rad = [0.0]"),
            vec!["config.toml:", "plant.initial_q_rad", "2"],
        ),
        config_case(
            "collision_on_a_joint_that_does_not_exist",
            edit(&p, "link = \"joint2\"", "link = \"joint9\""),
            vec!["config.toml:", "collision[0].link", "joint9"],
        ),
        config_case(
            "collision_after_the_end_of_the_run",
            edit(&p, "start_s = 10.0", "start_s = 25.0"),
            vec!["config.toml:", "collision[0].start_s"],
        ),
        // Faults.
        config_case(
            "fault_on_a_joint_index_that_does_not_exist",
            with_fault("kind = \"kill\"\njoint = 5\nat_s = 3.0"),
            vec!["config.toml:", "fault[0].joint"],
        ),
        config_case(
            "fault_on_a_joint_name_that_does_not_exist",
            with_fault("kind = \"kill\"\njoint = \"joint7\"\nat_s = 3.0"),
            vec!["config.toml:", "fault[0].joint", "joint7"],
        ),
        config_case(
            "overlapping_fault_windows",
            with_fault(
                "kind = \"stall\"\njoint = 0\nstart_s = 3.0\nend_s = 5.0\n\n[[fault]]\nkind = \"stall\"\njoint = 0\nstart_s = 4.0\nend_s = 6.0",
            ),
            vec!["config.toml:", "fault[1]", "overlap"],
        ),
        config_case(
            "fault_window_past_the_end_of_the_run",
            with_fault("kind = \"stall\"\njoint = 0\nstart_s = 15.0\nend_s = 25.0"),
            vec!["config.toml:", "fault[0]"],
        ),
        config_case(
            "reversed_fault_window",
            with_fault("kind = \"drop\"\njoint = 1\nstart_s = 5.0\nend_s = 3.0\nprobability = 0.2"),
            vec!["config.toml:", "fault[0]"],
        ),
        config_case(
            "delay_fault_without_a_delay",
            with_fault("kind = \"delay\"\njoint = 0\nstart_s = 3.0\nend_s = 4.0"),
            vec!["config.toml:", "fault[0]", "delay_ms"],
        ),
        config_case(
            "drop_probability_above_one",
            with_fault("kind = \"drop\"\njoint = 0\nstart_s = 3.0\nend_s = 4.0\nprobability = 1.5"),
            vec!["config.toml:", "fault[0].probability"],
        ),
        Case {
            name: "command_line_fault_on_a_joint_that_does_not_exist",
            files: vec![("config.toml", paper())],
            extra: vec!["--fault", "kill:joint=9@3s"],
            expect: vec!["--fault", "kill:joint=9@3s", "joint"],
        },
        // URDFs.
        urdf_case(
            "urdf_malformed_number",
            edit(&urdf(), "<mass value=\"1.5\"/>", "<mass value=\"1.5kg\"/>"),
            vec!["robot.urdf:18:13", "<mass>", "`value`"],
        ),
        // An absent <inertial> is zero mass (the URDF specification); on the tip link nothing
        // is left for joint3 to move, and the mass matrix is singular.
        urdf_case(
            "urdf_tip_link_without_inertial_makes_the_mass_matrix_singular",
            {
                let u = urdf();
                let start = u.find("  <link name=\"link3\">").unwrap();
                let end = start + u[start..].find("</link>").unwrap();
                format!("{}  <link name=\"link3\">\n  {}", &u[..start], &u[end..])
            },
            vec!["robot.urdf:45:3", "singular", "joint 'joint3'", "link3, ee_link without <inertial>", "locked_joints"],
        ),
        urdf_case(
            "urdf_triangle_inequality_beyond_rounding",
            edit(&urdf(), "ixx=\"0.0006\" iyy=\"0.0072\" izz=\"0.007\"", "ixx=\"0.0006\" iyy=\"0.0072\" izz=\"0.0079\""),
            vec!["robot.urdf:34:7", "link2", "triangle inequality", "tolerance"],
        ),
        urdf_case(
            "urdf_unexpanded_xacro_expression",
            edit(&urdf(), "<origin xyz=\"0.26 -0.015 0.01\"", "<origin xyz=\"${l2} -0.015 0.01\""),
            vec!["robot.urdf:40:13", "joint 'joint3'", "`xyz`", "${l2}", "xacro"],
        ),
        urdf_case(
            "urdf_unlocked_mimic_joint",
            edit(
                &urdf(),
                "<dynamics damping=\"0.0\" friction=\"0.0\"/>\n  </joint>\n  <link name=\"link3\">",
                "<mimic joint=\"joint2\"/>\n  </joint>\n  <link name=\"link3\">",
            ),
            vec!["robot.urdf:43:5", "mimic joint following 'joint2'", "locked_joints"],
        ),
        urdf_case(
            "urdf_floating_base",
            edit(
                &urdf(),
                "  <link name=\"base_link\"/>\n",
                "  <link name=\"world\"/>\n  <joint name=\"free\" type=\"floating\"><parent link=\"world\"/><child link=\"base_link\"/></joint>\n  <link name=\"base_link\"/>\n",
            ),
            vec!["robot.urdf:7:", "floating base", "fixed-base", "locked_joints"],
        ),
        Case {
            name: "locked_joint_that_does_not_exist",
            files: vec![
                (
                    "config.toml",
                    edit(&three_dof(), "urdf = \"robot.urdf\"", "urdf = \"robot.urdf\"\nlocked_joints = { joint_9 = 0.0 }"),
                ),
                ("robot.urdf", urdf()),
            ],
            extra: vec![],
            expect: vec!["config.toml:15:", "robot.locked_joints.joint_9", "no joint `joint_9`"],
        },
        urdf_case(
            "urdf_negative_inertia",
            edit(&urdf(), "ixx=\"0.0021\"", "ixx=\"-0.0021\""),
            vec!["robot.urdf:19:7", "link1", "inertia"],
        ),
        urdf_case(
            "urdf_negative_mass",
            edit(&urdf(), "<mass value=\"1.1\"/>", "<mass value=\"-1.1\"/>"),
            vec!["robot.urdf:", "<mass>", "link2"],
        ),
        urdf_case(
            "urdf_second_root",
            edit(&urdf(), "  <link name=\"ee_link\"/>", "  <link name=\"ee_link\"/>\n  <link name=\"orphan\"/>"),
            vec!["robot.urdf:", "orphan", "root"],
        ),
        urdf_case(
            "urdf_kinematic_loop",
            edit(
                &urdf(),
                "  <link name=\"ee_link\"/>",
                "  <link name=\"ee_link\"/>\n  <joint name=\"back\" type=\"fixed\">\n    <parent link=\"link3\"/>\n    <child link=\"link1\"/>\n  </joint>",
            ),
            vec!["robot.urdf:", "link1"],
        ),
        urdf_case(
            "urdf_fixed_link_merged_into_an_implausible_body",
            edit(
                &edit(
                    &urdf(),
                    "<origin xyz=\"0.21 0.0 0.0\" rpy=\"0.0 0.0 0.0\"/>",
                    "<origin xyz=\"1e150 0.0 0.0\" rpy=\"0.0 0.0 0.0\"/>",
                ),
                "  <link name=\"ee_link\"/>",
                "  <link name=\"ee_link\"><inertial><mass value=\"0.1\"/><inertia ixx=\"1e-4\" iyy=\"1e-4\" izz=\"1e-4\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>",
            ),
            vec!["robot.urdf:52:", "merging fixed link 'ee_link'", "joint3"],
        ),
        urdf_case(
            "urdf_unsupported_joint_type",
            edit(&urdf(), "<joint name=\"joint2\" type=\"revolute\">", "<joint name=\"joint2\" type=\"prismatic\">"),
            vec!["robot.urdf:22:24", "prismatic"],
        ),
        urdf_case(
            "urdf_not_well_formed",
            edit(&urdf(), "    </inertial>\n  </link>\n  <joint name=\"joint2\"", "  </link>\n  <joint name=\"joint2\""),
            vec!["robot.urdf:", "not well-formed XML"],
        ),
        Case {
            name: "urdf_missing_file",
            files: vec![("config.toml", three_dof().replace("urdf = \"robot.urdf\"", "urdf = \"nope.urdf\""))],
            extra: vec![],
            expect: vec!["nope.urdf", "cannot read"],
        },
        Case {
            name: "urdf_joint_count_does_not_match",
            files: vec![
                ("config.toml", {
                    let t = three_dof();
                    let cut = t.rfind("[[joint]]").unwrap();
                    t[..cut].to_string()
                }),
                ("robot.urdf", urdf()),
            ],
            extra: vec![],
            expect: vec!["config.toml:", "2 [[joint]] entries", "3 moving joints"],
        },
        Case { name: "missing_config_file", files: vec![], extra: vec![], expect: vec!["config.toml", "No such file"] },
        Case {
            name: "realtime_in_process",
            files: vec![("config.toml", p.clone())],
            extra: vec!["--in-process", "--mode", "realtime"],
            expect: vec!["config.toml", "run.mode", "lockstep only", "drop `--in-process`"],
        },
    ]
}

/// What is wrong with how `case` was refused, if anything.
fn failure_of(case: &Case, dir: &Path) -> Option<String> {
    for (name, text) in &case.files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let cfg = dir.join("config.toml");
    let out = dir.join("run");
    let mut args = vec!["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"];
    args.extend(case.extra.iter().copied());
    let start = Instant::now();
    let o = run(&args);
    let elapsed = start.elapsed();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    let mut problems = Vec::new();
    if o.status.code() != Some(2) {
        problems.push(format!("exit code {:?}, expected 2", o.status.code()));
    }
    if elapsed > Duration::from_secs(1) {
        problems.push(format!("took {elapsed:?}"));
    }
    for needle in &case.expect {
        if !err.contains(needle) {
            problems.push(format!("message lacks {needle:?}"));
        }
    }
    if out.exists() {
        problems.push(format!("a run directory was left: {:?}", std::fs::read_dir(&out).map(|d| d.count())));
    }
    if !processes_mentioning(dir.to_str().unwrap()).is_empty() {
        problems.push("a process was spawned".into());
    }
    (!problems.is_empty()).then(|| format!("{}: {}\n--- stderr:\n{err}", case.name, problems.join("; ")))
}

#[test]
fn every_broken_input_of_the_corpus_is_refused_clearly_and_quickly() {
    // Not beside the live run of the other test: the 1 s limit is for an unloaded machine.
    let _serial = serial();
    let corpus = corpus();
    assert!(corpus.len() >= 30, "the corpus has {} cases", corpus.len());
    let mut failures = Vec::new();
    for case in &corpus {
        let dir = temp_dir(case.name);
        if let Some(e) = failure_of(case, &dir) {
            failures.push(e);
        }
    }
    assert!(failures.is_empty(), "{} of {} cases failed:\n\n{}", failures.len(), corpus.len(), failures.join("\n\n"));
}

/// A process of the same user that is not the joint's agent cannot take over a live run's
/// services: it can open them (same uid: the trust boundary, docs/protocol.md) but the command
/// service of every joint accepts one publisher and has it, the measurement services have the
/// plant's, and creating any of them again is refused (`AlreadyExists`). The run is unaffected.
/// Every shared-memory file of the run is owner-only while it is live.
#[test]
fn a_second_publisher_cannot_take_over_a_live_run_and_its_files_are_owner_only() {
    use mrm_protocol::ipc::{self, PubSubQos};
    use mrm_protocol::{JointCommand, JointMeasurement, RunIdentity};
    use std::os::unix::fs::PermissionsExt;

    let _serial = serial();
    let out = temp_dir("intruder");
    let cfg = repo().join("configs/paper_2dof.toml");
    let mut child = std::process::Command::new(mrm())
        .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--mode", "realtime", "--duration", "3"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(10)), "the run did not get ready");
    let spec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("spec/plant.json")).unwrap()).unwrap();
    let run = RunIdentity::parse(spec["run_id"].as_str().unwrap()).unwrap();

    // Owner-only files, checked while the run is live and before this process opens a node of
    // its own (which would close the node counter itself).
    let files = resources_of(run.id());
    let shm: Vec<_> = files.iter().filter(|f| f.starts_with("/dev/shm")).collect();
    assert!(shm.len() > 10, "{shm:?}");
    for f in &shm {
        let mode = std::fs::metadata(f).map(|m| m.permissions().mode()).unwrap_or(0);
        assert_eq!(mode & 0o077, 0, "{} is accessible to group or others: {:o}", f.display(), mode & 0o777);
    }
    let node = ipc::node(&run, "intruder").expect("the same user may open the run's node");

    for j in 0..2 {
        let name = RunIdentity::command_service(j);
        let service = ipc::open_pubsub::<JointCommand>(&node, &run, &name, Duration::from_secs(1)).expect("open");
        let Err(e) = ipc::publisher(&service, &name) else { panic!("a second command publisher was accepted") };
        assert!(e.to_string().contains("ExceedsMaxSupportedPublishers"), "{e}");
        let qos = PubSubQos { max_publishers: 1, max_subscribers: 2, buffer: 16, history: 0 };
        let Err(e) = ipc::create_pubsub::<JointCommand>(&node, &run, &name, qos) else { panic!("re-creating a live service") };
        assert!(e.to_string().contains("already exists"), "{e}");
        let name = RunIdentity::measurement_service(j);
        let service = ipc::open_pubsub::<JointMeasurement>(&node, &run, &name, Duration::from_secs(1)).expect("open");
        let Err(e) = ipc::publisher(&service, &name) else { panic!("a second measurement publisher was accepted") };
        assert!(e.to_string().contains("ExceedsMaxSupportedPublishers"), "{e}");
    }
    drop(node);

    let status = child.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(status.success(), "{stderr}");
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["ticks"], 3000);
    for j in s["joints"].as_array().unwrap() {
        assert_eq!(j["rejected_commands"], 0, "{j}");
        assert_eq!(j["restarts"], 0, "{j}");
    }
    assert_nothing_left(&out);
}

/// `mrm validate CONFIG | head` and `mrm dynamics ... | head`: a reader that goes away ends the
/// command quietly (exit 0, no panic), it does not crash it.
#[test]
fn a_closed_stdout_ends_a_command_quietly() {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let config = repo().join("configs/six_dof.toml");
    for args in [vec!["validate", config.to_str().unwrap()], vec!["dynamics", "--config", config.to_str().unwrap()]] {
        let mut child =
            Command::new(mrm()).args(&args).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        // Close our end of stdout before the command writes anything.
        drop(child.stdout.take());
        if let Some(mut stdin) = child.stdin.take() {
            let line = "{\"q\":[0,0,0,0,0,0],\"qd\":[0,0,0,0,0,0],\"tau\":[0,0,0,0,0,0]}\n".repeat(2000);
            let _ = stdin.write_all(line.as_bytes());
        }
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "mrm {args:?}: {:?}\n{stderr}", out.status);
        assert!(!stderr.contains("panicked"), "mrm {args:?}: {stderr}");
    }
}
