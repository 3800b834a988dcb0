//! A user's controller as a joint module: the Rust PD (examples/controllers/rust_pd) and the
//! Python PD (examples/controllers/pd.py through python/mrm_agent) run the paper's experiment
//! under the supervisor, log their own terms, give the same ticks.bin as each other, take the
//! same faults as a built-in module, and every way a module program can be wrong is refused
//! with the joint, the key and the file. The Python cases are skipped (with a note) when
//! `mrm_agent` is not installed, unless MRM_REQUIRE_PYTHON=1 (CI installs it and sets it).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::*;

/// The Rust PD module, built by the workspace beside `mrm`.
fn rust_pd() -> PathBuf {
    Path::new(mrm()).with_file_name("rust_pd")
}

fn python_has_mrm_agent() -> bool {
    let ok = Command::new("python3").args(["-c", "import mrm_agent"]).output().map(|o| o.status.success()).unwrap_or(false);
    if !ok {
        assert!(std::env::var("MRM_REQUIRE_PYTHON").is_err(), "MRM_REQUIRE_PYTHON is set but `import mrm_agent` fails");
        eprintln!("skipped: the Python package mrm_agent is not installed (pip install ./python)");
    }
    ok
}

fn example(name: &str) -> String {
    repo().join("examples/controllers").join(name).to_string_lossy().into_owned()
}

/// `mrm run CONFIG --out DIR -q extra...`.
fn run_with(config: &str, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["run", config, "--out", out.to_str().unwrap(), "-q"];
    args.extend_from_slice(extra);
    run(&args)
}

fn rust_pd_command() -> String {
    format!("joint.controller.command=[\"{}\"]", rust_pd().display())
}

fn assert_ok(o: &Output) {
    assert!(o.status.success(), "mrm failed:\n{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every row of ticks.csv as (column -> text).
fn csv_rows(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join("ticks.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    (header, lines.map(|l| l.split(',').map(String::from).collect()).collect())
}

/// The PD's arithmetic recomputed from the log: e = encoder - q_des, tau = -kp e - kd e_dot,
/// on every tick its command was applied.
#[test]
fn the_rust_pd_module_logs_its_terms_and_its_torque_is_its_law() {
    let _serial = serial();
    let out = temp_dir("rust-pd");
    let o = run_with(&example("paper_2dof_rust_pd.toml"), &out, &["--set", &rust_pd_command(), "--duration", "12"]);
    assert_ok(&o);
    let (header, rows) = csv_rows(&out);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    let (e, e_dot, enc, q_des, tau, status) =
        (col("e"), col("e_dot"), col("encoder"), col("q_des"), col("tau_cmd"), col("status"));
    assert_eq!(header.len(), 19, "12 common columns, tick/t/joint/joint_name, 2 terms, status: {header:?}");
    let f = |r: &Vec<String>, c: usize| r[c].parse::<f64>().unwrap();
    let mut checked = 0;
    for r in rows.iter().filter(|r| r[status] == "1") {
        assert_eq!(f(r, e), f(r, enc) - f(r, q_des), "e at tick {}", r[0]);
        assert_eq!(f(r, tau), -2.0 * f(r, e) - 0.08 * f(r, e_dot), "torque at tick {}", r[0]);
        checked += 1;
    }
    assert!(checked > 20_000, "{checked} applied records");
    // The collision-free twin ran the same module (as processes), not the built-in controller.
    let (twin_header, twin) = csv_rows(&out.join("collision_free"));
    assert_eq!(twin_header, header);
    assert!(twin.iter().filter(|r| r[status] == "1").count() > 20_000);
    assert_nothing_left(&out);
    // `mrm report` draws the PD's own terms and claims none of the paper's.
    assert_ok(&run(&["report", out.to_str().unwrap()]));
    assert!(out.join("controller_terms.png").is_file());
    assert!(!out.join("fig2b_critic_weights.png").exists() && !out.join("hji_residual.png").exists());
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let j = &m["joints"][0];
    assert!(j["critic_weights_end"].is_null() && j["rms_terms_nm"].is_null() && j["hji_rms_last_s"].is_null(), "{j}");
    assert!(j["peak_collision_deviation_rad"].as_f64().unwrap() > 0.0);
}

#[test]
fn lockstep_runs_of_a_module_program_are_identical_run_to_run() {
    let _serial = serial();
    let (a, b) = (temp_dir("pd-a"), temp_dir("pd-b"));
    for d in [&a, &b] {
        assert_ok(&run_with(
            &example("paper_2dof_rust_pd.toml"),
            d,
            &["--set", &rust_pd_command(), "--duration", "11", "--no-reference"],
        ));
    }
    assert_eq!(std::fs::read(a.join("ticks.bin")).unwrap(), std::fs::read(b.join("ticks.bin")).unwrap());
}

/// The Rust and the Python PD implement the same arithmetic: the same ticks.bin, byte for byte.
#[test]
fn the_python_pd_gives_the_rust_pd_ticks_bin_in_lockstep() {
    let _serial = serial();
    if !python_has_mrm_agent() {
        return;
    }
    let (rust, python) = (temp_dir("rust"), temp_dir("python"));
    assert_ok(&run_with(&example("paper_2dof_rust_pd.toml"), &rust, &["--set", &rust_pd_command(), "--no-reference"]));
    assert_ok(&run_with(&example("paper_2dof_python_pd.toml"), &python, &["--no-reference"]));
    let (r, p) = (std::fs::read(rust.join("ticks.bin")).unwrap(), std::fs::read(python.join("ticks.bin")).unwrap());
    assert!(r.len() > 1_000_000, "{} bytes", r.len());
    assert!(r == p, "the Rust and the Python PD logs differ");
    assert_nothing_left(&python);
}

/// A kill of a Python module and of a Rust one: the same fallback ticks, the same log.
#[test]
fn a_killed_python_module_falls_back_and_restarts_like_a_rust_one() {
    let _serial = serial();
    if !python_has_mrm_agent() {
        return;
    }
    let (rust, python) = (temp_dir("rust-kill"), temp_dir("python-kill"));
    let faults = ["--fault", "kill:joint=1@3s", "--duration", "6", "--no-reference"];
    let mut r_args = vec!["--set", "run.mode=lockstep"];
    let cmd = rust_pd_command();
    r_args.extend_from_slice(&["--set", &cmd]);
    r_args.extend_from_slice(&faults);
    assert_ok(&run_with(&example("paper_2dof_rust_pd.toml"), &rust, &r_args));
    assert_ok(&run_with(&example("paper_2dof_python_pd.toml"), &python, &faults));
    let fallback = |d: &Path| summary(d)["joints"][1]["fallback_ticks"].as_u64().unwrap();
    let restarts = |d: &Path| summary(d)["joints"][1]["restarts"].as_u64().unwrap();
    assert!(fallback(&rust) > 0, "the kill put joint 1 in fallback");
    assert_eq!(restarts(&rust), 1);
    assert_eq!(restarts(&python), 1);
    assert!(
        fallback(&rust).abs_diff(fallback(&python)) <= 1,
        "fallback ticks: Rust {}, Python {}",
        fallback(&rust),
        fallback(&python)
    );
}

#[test]
fn the_python_package_speaks_this_protocol_build() {
    let text = std::fs::read_to_string(repo().join("python/mrm_agent/messages.py")).unwrap();
    let line = text.lines().find(|l| l.starts_with("PROTOCOL_FINGERPRINT = ")).expect("PROTOCOL_FINGERPRINT in messages.py");
    let theirs = line.trim_start_matches("PROTOCOL_FINGERPRINT = ").trim_matches('"');
    let ours = format!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT);
    assert_eq!(
        theirs, ours,
        "python/mrm_agent/messages.py was written for another protocol build: update its layouts and fingerprint"
    );
}

/// A shell script that declares `declaration` and does `then` when started for a run.
fn script(dir: &Path, name: &str, declaration: &str, then: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(name);
    std::fs::write(&p, format!("#!/bin/sh\nif [ \"$MRM_AGENT_DECLARE\" = 1 ]; then echo '{declaration}'; exit 0; fi\n{then}\n"))
        .unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

fn declaration(terms: &[&str]) -> String {
    let terms: Vec<String> = terms.iter().map(|t| format!("{{\"name\":\"{t}\"}}")).collect();
    format!("{{\"protocol_fingerprint\":\"{:016x}\",\"terms\":[{}]}}", mrm_protocol::PROTOCOL_FINGERPRINT, terms.join(","))
}

/// A copy of the paper's config in `dir` whose joint 1 has `controller`.
fn config_with(dir: &Path, controller: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("configs/paper_2dof.toml")).unwrap();
    let first = "controller = { profile = \"paper_1khz_safe\", variant = \"full\" }";
    let text = text.replacen(first, &format!("controller = {controller}"), 1);
    let p = dir.join("arm.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn module_programs_that_cannot_run_are_refused_before_the_run() {
    let dir = temp_dir("bad-modules");
    std::fs::write(dir.join("plain.txt"), "not a program").unwrap();
    script(&dir, "dup.sh", &declaration(&["e", "e"]), "exit 0");
    script(&dir, "reserved.sh", &declaration(&["tau_s"]), "exit 0");
    let many: Vec<String> = (0..49).map(|k| format!("t{k}")).collect();
    script(&dir, "many.sh", &declaration(&many.iter().map(String::as_str).collect::<Vec<_>>()), "exit 0");
    script(&dir, "other.sh", r#"{"protocol_fingerprint":"0000000000000000","terms":[],"build":"an old build"}"#, "exit 0");
    std::fs::write(dir.join("silent.sh"), "#!/bin/sh\nexit 0\n").unwrap();
    std::fs::set_permissions(dir.join("silent.sh"), std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let cases: &[(&str, &str)] = &[
        (r#"{ command = ["./missing"] }"#, "does not exist"),
        (r#"{ command = ["no-such-program-anywhere"] }"#, "no program `no-such-program-anywhere` in PATH"),
        (r#"{ command = ["./plain.txt"] }"#, "is not an executable file"),
        (r#"{ command = ["./dup.sh"] }"#, "the term name 'e' is declared twice"),
        (r#"{ command = ["./reserved.sh"] }"#, "is a common column"),
        (r#"{ command = ["./many.sh"] }"#, "49 terms declared; at most 48"),
        (r#"{ command = ["./other.sh"] }"#, "speaks protocol 0000000000000000 (an old build)"),
        (r#"{ command = ["./silent.sh"] }"#, "printed no declaration"),
        (r#"{ command = [] }"#, "must name a program"),
        (r#"{ params = { kp = 1.0 } }"#, "needs `command` beside it"),
    ];
    for (controller, expected) in cases {
        let cfg = config_with(&dir, controller);
        let o = run(&["validate", cfg.to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{controller}: {err}");
        assert!(err.contains(expected), "{controller}: expected `{expected}` in:\n{err}");
        assert!(err.contains("arm.toml") && err.contains("joint[0].controller"), "{controller}: names the file and key:\n{err}");
    }
}

#[test]
fn a_module_program_is_refused_in_process() {
    let dir = temp_dir("in-process");
    script(&dir, "ok.sh", &declaration(&[]), "exit 0");
    let cfg = config_with(&dir, r#"{ command = ["./ok.sh"] }"#);
    let o = run_with(cfg.to_str().unwrap(), &dir.join("run"), &["--in-process"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("joint[0].controller.command") && stderr(&o).contains("drop `--in-process`"), "{}", stderr(&o));
}

#[test]
fn a_module_that_exits_at_start_ends_the_run_with_its_log() {
    let _serial = serial();
    let dir = temp_dir("exits");
    script(&dir, "exits.sh", &declaration(&[]), "echo 'cannot find my calibration' >&2\nexit 3");
    let cfg = config_with(&dir, r#"{ command = ["./exits.sh"] }"#);
    let out = dir.join("run");
    let o = run_with(cfg.to_str().unwrap(), &out, &["--duration", "11"]);
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(err.contains("agent-0 exited unexpectedly (exit code 3)") && err.contains("restart limit exceeded"), "{err}");
    assert!(err.contains("logs/agent-0.log") && err.contains("cannot find my calibration"), "{err}");
    assert_nothing_left(&out);
}

#[test]
fn a_module_that_never_connects_is_named_with_its_log_after_the_startup_timeout() {
    let _serial = serial();
    let dir = temp_dir("never");
    let sleeper = script(&dir, "never.sh", &declaration(&[]), "exec sleep 600");
    let cfg = config_with(&dir, r#"{ command = ["./never.sh"] }"#);
    let out = dir.join("run");
    let o = run_with(cfg.to_str().unwrap(), &out, &["--duration", "11", "--set", "runtime.startup_timeout_s=1.5"]);
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(err.contains("joints 0 (joint1) did not report ready within 1.5 s") && err.contains("logs/agent-0.log"), "{err}");
    assert!(processes_mentioning(sleeper.to_str().unwrap()).is_empty(), "the module was left running");
    assert_nothing_left(&out);
}

/// An exception in `step`: the traceback in the joint's log, the module treated as dead.
#[test]
fn a_python_module_that_raises_in_step_is_dead_and_its_traceback_is_in_its_log() {
    let _serial = serial();
    if !python_has_mrm_agent() {
        return;
    }
    let dir = temp_dir("raises");
    std::fs::write(
        dir.join("raises.py"),
        "import mrm_agent\n\nclass Bad:\n    terms = ()\n    def __init__(self, params):\n        pass\n    def step(self, obs):\n        if obs.t > 0.5:\n            raise ZeroDivisionError('the law divided by zero')\n        return 0.0\n\nmrm_agent.serve(Bad)\n",
    )
    .unwrap();
    let cfg = config_with(&dir, r#"{ command = ["python3", "raises.py"] }"#);
    let out = dir.join("run");
    let o = run_with(cfg.to_str().unwrap(), &out, &["--duration", "11", "--restart", "never"]);
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(err.contains("agent-0 exited unexpectedly (exit code 1)"), "{err}");
    let log = std::fs::read_to_string(out.join("logs/agent-0.log")).unwrap();
    assert!(log.contains("Traceback") && log.contains("ZeroDivisionError: the law divided by zero"), "{log}");
    assert_nothing_left(&out);
}

#[test]
fn a_python_module_without_mrm_agent_says_how_to_install_it() {
    if !python_has_mrm_agent() {
        return;
    }
    let dir = temp_dir("no-package");
    std::fs::copy(repo().join("examples/controllers/pd.py"), dir.join("pd.py")).unwrap();
    // -S: no site-packages, so no mrm_agent.
    let cfg = config_with(&dir, r#"{ command = ["python3", "-S", "pd.py"], params = { kp = 1.0, kd = 0.1 } }"#);
    let o = run(&["validate", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("pip install ./python"), "{}", stderr(&o));
}

/// `mrm compare`: the paper's law and a PD module in one table and one set of figures; runs of
/// different experiments are refused.
#[test]
fn compare_puts_the_paper_law_and_a_pd_module_side_by_side() {
    let _serial = serial();
    let dir = temp_dir("compare");
    let (paper, pd, other) = (dir.join("paper"), dir.join("pd"), dir.join("three"));
    assert_ok(&run_config("paper_2dof.toml", &paper, &["--duration", "11"]));
    assert_ok(&run_with(&example("paper_2dof_rust_pd.toml"), &pd, &["--set", &rust_pd_command(), "--duration", "11"]));
    let out = dir.join("cmp");
    let o = run(&["compare", paper.to_str().unwrap(), pd.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_ok(&o);
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| joint") && !l.starts_with("| joint |")).collect();
    assert_eq!(rows.len(), 4, "a row per joint and run:\n{md}");
    assert!(rows[0].contains("| paper | paper_1khz_safe / full |") && rows[1].contains("| pd | program rust_pd |"), "{md}");
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    let deviation = |run: usize| c["runs"][run]["metrics"][0]["peak_collision_deviation_rad"].as_f64().unwrap();
    assert!(deviation(0) > 0.0 && deviation(1) > 0.0, "both runs measured against their collision-free twins");
    for f in ["compare_position_error.png", "compare_torque.png", "compare_deviation.png"] {
        assert!(std::fs::metadata(out.join(f)).map(|m| m.len() > 10_000).unwrap_or(false), "{f}");
    }
    assert_ok(&run_config("three_dof.toml", &other, &["--duration", "1"]));
    let o = run(&["compare", paper.to_str().unwrap(), other.to_str().unwrap(), "--out", dir.join("cmp2").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is not of the experiment of") && stderr(&o).contains("joints"), "{}", stderr(&o));
}

#[test]
fn bench_latency_refuses_a_module_that_is_not_a_command_array() {
    let o = run(&["bench", "latency", "--module", "python3 pd.py", "--joints", "1", "--rates", "max"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--module python3 pd.py: must be a TOML array of strings"), "{}", stderr(&o));
}

/// A Python module file in `dir` whose class is `body` (indented by 4).
fn python_module(dir: &Path, name: &str, body: &str) {
    std::fs::write(dir.join(name), format!("import math, time\nimport mrm_agent\n\nclass M:\n{body}\n\nmrm_agent.serve(M)\n"))
        .unwrap();
}

/// A non-finite torque and a wrong number of term values are refused by the plant and counted,
/// and the fallback applies, as for a built-in module.
#[test]
fn a_python_modules_nan_torques_and_wrong_term_counts_are_rejected_and_counted() {
    let _serial = serial();
    if !python_has_mrm_agent() {
        return;
    }
    let dir = temp_dir("rejects");
    python_module(
        &dir,
        "bad.py",
        "    terms = ('a', 'b')\n    def __init__(self, params):\n        self.n = 0\n    def step(self, obs):\n        self.n += 1\n        if self.n % 2:\n            return math.nan, (1.0, 2.0)\n        return 0.0, (1.0,)\n",
    );
    let cfg = config_with(&dir, r#"{ command = ["python3", "bad.py"] }"#);
    let out = dir.join("run");
    assert_ok(&run_with(cfg.to_str().unwrap(), &out, &["--duration", "2", "--set", "collision.start_s=1", "--no-reference"]));
    let j = &summary(&out)["joints"][0];
    assert_eq!(j["rejected_commands"].as_u64(), Some(2000), "{j}");
    assert_eq!(j["applied_ticks"].as_u64(), Some(0), "{j}");
    assert!(j["fallback_ticks"].as_u64().unwrap() >= 1999, "{j}");
    let events = std::fs::read_to_string(out.join("events.jsonl")).unwrap();
    assert!(events.contains("wrong_term_count") || events.contains("rejected"), "the rejections are in the event log");
}

/// A module that hangs in `step`: the plant's watchdog declares it down and the fallback
/// applies; the run ends and leaves nothing running.
#[test]
fn a_python_module_that_hangs_in_step_is_declared_down_by_the_watchdog() {
    let _serial = serial();
    if !python_has_mrm_agent() {
        return;
    }
    let dir = temp_dir("hangs");
    python_module(
        &dir,
        "hangs.py",
        "    terms = ()\n    def __init__(self, params):\n        pass\n    def step(self, obs):\n        if obs.t > 0.5:\n            time.sleep(3600)\n        return 0.0\n",
    );
    let cfg = config_with(&dir, r#"{ command = ["python3", "hangs.py"] }"#);
    let out = dir.join("run");
    let o = run_with(cfg.to_str().unwrap(), &out, &["--duration", "2", "--set", "collision.start_s=1", "--no-reference"]);
    let events = std::fs::read_to_string(out.join("events.jsonl")).unwrap();
    assert!(events.contains("\"kind\":\"joint_down\""), "the watchdog declared the joint down:\n{events}\n{}", stderr(&o));
    let s = summary(&out);
    assert!(s["joints"][0]["fallback_ticks"].as_u64().unwrap() > 1000, "{s}");
    assert_eq!(s["deterministic"], false);
    assert_nothing_left(&out);
}

#[test]
fn a_hot_standby_needs_a_module_whose_checkpoint_is_complete() {
    let dir = temp_dir("standby-module");
    script(&dir, "ok.sh", &declaration(&[]), "exit 0");
    let cfg = config_with(&dir, r#"{ command = ["./ok.sh"] }"#);
    let o = run_with(cfg.to_str().unwrap(), &dir.join("run"), &["--set", "runtime.standby=hot"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("does not declare a complete checkpoint") && err.contains("runtime.standby"), "{err}");
    assert!(!dir.join("run").exists(), "nothing is started");
}

/// The Rust and the Python PD declare complete checkpoints: with a hot standby a kill of
/// either costs its joint no tick, and the run is the fault-free one to the bit.
#[test]
fn user_modules_run_with_a_hot_standby_and_a_kill_costs_no_tick() {
    let _serial = serial();
    let mut modules = vec![rust_pd_command()];
    if python_has_mrm_agent() {
        modules.push(format!("joint.controller.command=[\"python3\", \"{}\"]", example("pd.py")));
    }
    let cfg = example("paper_2dof_rust_pd.toml");
    for module in modules {
        let (free, killed) = (temp_dir("standby-pd-free"), temp_dir("standby-pd-kill"));
        assert_ok(&run_with(&cfg, &free, &["--duration", "3", "--no-csv", "--set", &module]));
        let extra = ["--duration", "3", "--no-csv", "--no-reference", "--set", &module, "--set", "runtime.standby=hot"];
        let mut with_kill = extra.to_vec();
        with_kill.extend_from_slice(&["--fault", "kill:joint=joint2@1.5s"]);
        assert_ok(&run_with(&cfg, &killed, &with_kill));
        let s = summary(&killed);
        assert_eq!(s["joints"][1]["fallback_ticks"], 0, "{module}: {s}");
        assert_eq!(s["faults"][0]["takeover_ticks"], 0, "{module}");
        let q = |d: &Path| -> Vec<u64> {
            let (_, records, _) = mrm_protocol::record::read_log(&d.join("ticks.bin")).unwrap();
            records.iter().flat_map(|r| r.joints.iter().map(|j| j.q.to_bits())).collect()
        };
        assert_eq!(q(&free), q(&killed), "{module}: the twin continues exactly");
    }
}

/// A module that says its checkpoint is complete but keeps state outside it: once a twin
/// restored from that checkpoint answers, its answers differ from the active module's, and the
/// plant reports it (`standby_diverged`). A corrupt fault on the twin is no divergence.
#[test]
fn a_twin_whose_checkpoint_misses_state_is_reported_diverged() {
    if !python_has_mrm_agent() {
        return;
    }
    let _serial = serial();
    let dir = temp_dir("standby-diverged");
    std::fs::write(
        dir.join("hidden.py"),
        "import mrm_agent\n\nclass Hidden:\n    terms = ()\n    checkpoint_complete = True  # not true: `steps` is not in it\n\n    def __init__(self, params):\n        self.steps = 0\n\n    def step(self, obs):\n        self.steps += 1\n        return 1e-5 * self.steps\n\n    def checkpoint(self):\n        return ()\n\n    def restore(self, values):\n        pass\n\nmrm_agent.serve(Hidden)\n",
    )
    .unwrap();
    let cfg = config_with(&dir, r#"{ command = ["python3", "hidden.py"] }"#);
    let run = |name: &str, faults: &[&str]| {
        let out = dir.join(name);
        let mut args = vec!["--duration", "2", "--no-csv", "--no-reference", "--set", "runtime.standby=hot"];
        for f in faults {
            args.extend_from_slice(&["--fault", f]);
        }
        assert_ok(&run_with(cfg.to_str().unwrap(), &out, &args));
        mrm_protocol::events::read_events(&out)
            .into_iter()
            .filter(|e| matches!(e.event, mrm_protocol::events::RunEvent::StandbyDiverged { .. }))
            .count()
    };
    assert_eq!(run("corrupt", &["corrupt:joint=0@0.5s..0.6s,value=absurd,target=standby"]), 0, "a corrupt twin is no divergence");
    assert_eq!(run("kill", &["kill:joint=0@1s"]), 1, "the restored twin starts its hidden count again");
}

/// A Python module whose twin (slot b) nudges its own state once at tick 500, as a module
/// that stepped over a measurement its partner took parts from it; `hide = True` leaves the
/// nudged sum out of the checkpoint, which then misses state.
fn nudged_module(hide: bool) -> String {
    format!(
        "import json, os\nimport mrm_agent\n\nHIDE = {}\n\nclass Nudged:\n    terms = ()\n    checkpoint_complete = True\n\n    def __init__(self, params):\n        spec = os.environ.get('MRM_AGENT_SPEC')\n        self.twin = bool(spec) and json.load(open(spec)).get('module_slot') == 'b'\n        self.total = 0.0\n        self.nudged = False\n\n    def step(self, obs):\n        if self.twin and not self.nudged and obs.tick >= 500:\n            self.nudged = True\n            self.total += 1.0\n        self.total += obs.q\n        return 1e-9 * self.total\n\n    def checkpoint(self):\n        return () if HIDE else (self.total,)\n\n    def restore(self, values):\n        if not HIDE:\n            (self.total,) = values\n\nmrm_agent.serve(Nudged)\n",
        if hide { "True" } else { "False" }
    )
}

/// Realtime: a twin that parts from the active module is resynchronised with the active
/// module's newest checkpoint (`standby_resynced`, `standby_resyncs` in the summary) and then
/// answers as it does: it is never reported diverged. A twin whose module's checkpoint misses
/// the part that differs is resynced three times (`RESYNC_ATTEMPTS`), then reported diverged
/// once and left so.
#[test]
fn a_realtime_twin_that_parts_is_resynced_from_the_active_modules_checkpoint() {
    if !python_has_mrm_agent() {
        return;
    }
    let _serial = serial();
    let dir = temp_dir("standby-resync");
    let events = |name: &str, hide: bool| {
        std::fs::write(dir.join(format!("{name}.py")), nudged_module(hide)).unwrap();
        let cfg = config_with(&dir, &format!(r#"{{ command = ["python3", "{name}.py"] }}"#));
        let out = dir.join(name);
        let args = ["--mode", "realtime", "--duration", "1.5", "--no-csv", "--no-reference", "--set", "runtime.standby=hot"];
        assert_ok(&run_with(cfg.to_str().unwrap(), &out, &args));
        let of = |want: fn(&mrm_protocol::events::RunEvent) -> bool| -> Vec<u64> {
            mrm_protocol::events::read_events(&out)
                .into_iter()
                .filter(|e| e.event.joint() == Some(0) && want(&e.event))
                .map(|e| e.tick.unwrap_or(0))
                .collect()
        };
        let resynced = of(|e| matches!(e, mrm_protocol::events::RunEvent::StandbyResynced { .. }));
        let diverged = of(|e| matches!(e, mrm_protocol::events::RunEvent::StandbyDiverged { .. }));
        (resynced, diverged, summary(&out))
    };
    let (resynced, diverged, s) = events("nudged", false);
    assert!(resynced.iter().any(|&k| k > 500), "the nudge at tick 500 is resynced: {resynced:?}");
    assert!(diverged.is_empty(), "each resync brought the twin in step: {diverged:?} (resyncs at {resynced:?})");
    assert_eq!(s["joints"][0]["standby_resyncs"].as_u64(), Some(resynced.len() as u64), "{s}");
    // (A measurement one module steps over before tick 500 parts them too: the attempts and
    // the report then come earlier.)
    let (resynced, diverged, _) = events("hidden", true);
    assert_eq!(diverged.len(), 1, "diverged, once: {diverged:?} (resyncs at {resynced:?})");
    assert!(resynced.len() >= 3, "three attempts first: {resynced:?}");
    assert!(resynced.iter().all(|&k| k <= diverged[0]), "none after it: {resynced:?}, diverged at {diverged:?}");
}
