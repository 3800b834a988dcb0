//! Hosts no one can join unauthenticated (docs/multi-host.md, "Secure by default"), end to end:
//! certificates of `mrm certs`, mutual TLS, the supervisor's access control per run, and plain
//! TCP refused where other machines reach it.
//!
//! Traffic stays on loopback and on the namespaces' own 10.213.x.0/24 addresses.

mod common;
#[path = "multi_host/support.rs"]
mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use common::*;
use supervisor::remote::session::{self, Credentials, Role};
use supervisor::remote::{Hello, Report, down_key, report_key, up_key};
use support::*;
use zenoh::Wait;

/// `mrm certs --out dir --host h ...`.
fn certs(dir: &Path, hosts: &[&str]) {
    let mut c = Command::new(mrm());
    c.args(["certs", "--out", dir.to_str().unwrap(), "--days", "1"]);
    for h in hosts {
        c.args(["--host", h]);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "mrm certs: {}", String::from_utf8_lossy(&o.stderr));
}

fn run_with(out: &Path, args: &[&str]) -> std::process::Output {
    let cfg = repo().join("configs/paper_2dof.toml");
    Command::new(mrm()).args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]).args(args).output().unwrap()
}

fn host_with(args: &[&str]) -> std::process::Output {
    let mut c = Command::new(mrm());
    c.arg("host").args(args).stdin(Stdio::null());
    // A daemon that is not refused would wait for its supervisor forever.
    let mut child = c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn plain_tcp_where_other_machines_reach_it_and_unusable_certificates_are_refused_before_anything_is_written() {
    let root = temp_dir("refusals");
    let d = root.join("certs");
    certs(&d, &["b"]);
    let d = d.to_str().unwrap().to_string();
    let remote = ["--set", "joint[1].host=b"];
    for listen in ["tcp/10.213.251.1:7447", "tcp/0.0.0.0:7447", "tcp/[::]:7447"] {
        let out = root.join("run-plain");
        let o = run_with(&out, &[&["--listen", listen][..], &remote].concat());
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{listen}: {err}");
        assert!(err.contains("runtime.listen") && err.contains("mrm certs") && err.contains("--insecure"), "{err}");
        assert!(!out.exists(), "nothing written for a refused run");
    }
    let out = root.join("run-tcp-certs");
    let o = run_with(&out, &[&["--listen", "tcp/127.0.0.1:7447", "--certs", &d][..], &remote].concat());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("needs a `tls/` (or `quic/`) endpoint"), "{}", stderr(&o));
    let o = run_with(&out, &[&["--listen", "tls/127.0.0.1:7447"][..], &remote].concat());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("TLS needs certificates"), "{}", stderr(&o));
    let o = run_with(&out, &[&["--listen", "tls/127.0.0.1:7447", "--certs", &format!("{d}/b")][..], &remote].concat());
    assert_eq!(o.status.code(), Some(2), "a host's identity is not the supervisor's: {}", stderr(&o));
    assert!(stderr(&o).contains("runtime.zenoh.certs"), "{}", stderr(&o));
    assert!(!out.exists());

    // The daemon: the same rule, and the certificate's name is the host's.
    let o = host_with(&["--connect", "tcp/10.213.251.1:7447", "--name", "b"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--insecure"), "{}", stderr(&o));
    let o = host_with(&["--connect", "tls/localhost:7447", "--certs", &format!("{d}/b"), "--name", "c"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("names host `b`"), "{}", stderr(&o));
    let o = host_with(&["--connect", "tls/localhost:7447", "--certs", &d]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("the supervisor's identity"), "{}", stderr(&o));

    // `mrm certs` itself: names that would be paths, and nothing overwritten.
    for bad in ["..", "a/b", "supervisor"] {
        let o = Command::new(mrm()).args(["certs", "--out", &d, "--host", bad]).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", stderr(&o));
    }
    let key = std::fs::read(format!("{d}/b/key.pem")).unwrap();
    let o = Command::new(mrm()).args(["certs", "--out", &d, "--host", "b"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("exists already"), "{}", stderr(&o));
    assert_eq!(std::fs::read(format!("{d}/b/key.pem")).unwrap(), key, "b's key is untouched");
}

/// A subscriber of the rogue session that counts what it receives (a callback: a full channel
/// would stall the session).
fn counting(rogue: &zenoh::Session, key: &str) -> (zenoh::pubsub::Subscriber<()>, std::sync::Arc<AtomicUsize>) {
    let n = std::sync::Arc::new(AtomicUsize::new(0));
    let m = n.clone();
    let s = rogue
        .declare_subscriber(key.to_string())
        .callback(move |_| {
            m.fetch_add(1, Ordering::Relaxed);
        })
        .wait()
        .unwrap();
    (s, n)
}

#[test]
fn with_certificates_each_host_reaches_only_its_own_keys_and_a_stranger_nothing() {
    let _serial = serial();
    let root = temp_dir("acl");
    let d: PathBuf = root.join("certs");
    certs(&d, &["b", "c"]);
    // Another installation's authority: its "b" is a stranger here.
    let other = root.join("other");
    certs(&other, &["b"]);
    let endpoint = format!("tls/localhost:{}", port());
    let p = |dir: &Path, sub: &str| dir.join(sub).display().to_string();
    let _stranger = daemon_with(&endpoint, "b", &p(&root, "work-stranger"), &["--certs", &p(&other, "b")]);
    std::thread::sleep(Duration::from_millis(500));
    let _b = daemon_with(&endpoint, "b", &p(&root, "work-b"), &["--certs", &p(&d, "b")]);
    let _c = daemon_with(&endpoint, "c", &p(&root, "work-c"), &["--certs", &p(&d, "c")]);
    let out = temp_dir("acl-run");
    let cfg = repo().join("configs/paper_2dof.toml");
    let run = Command::new(mrm())
        .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--listen", &endpoint])
        .args(["--certs", d.to_str().unwrap(), "--mode", "realtime", "--duration", "3"])
        .args(["--set", "joint[0].host=c", "--set", "joint[1].host=b", "--set", "runtime.startup_timeout_s=30"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(40)), "the run started");
    let id = run_id(&out);

    // Host c turned rogue: its own certificate, a session of its own, aiming at host b.
    let c = Credentials { certs: Some(d.join("c")), ..Credentials::default() };
    let rogue = session::open(Role::Connect, &endpoint, &c, None).unwrap();
    let (_everything, everything) = counting(&rogue, "mrm/**");
    let (_b_orders, b_orders) = counting(&rogue, "mrm/host/b/order/*");
    let (_b_measurements, b_measurements) = counting(&rogue, &down_key(&id, 1));
    // Its own joint's measurements: the positive control (the session is connected and allowed).
    let (_own, own_measurements) = counting(&rogue, &down_key(&id, 0));
    std::thread::sleep(Duration::from_millis(300));
    let commands = rogue.declare_publisher(up_key(&id, 1)).wait().unwrap();
    let mut buf = [0u8; mrm_protocol::wire::MAX_FRAME];
    let hello = Hello {
        name: "b".into(),
        fingerprint: format!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT),
        version: "mrm".into(),
        pid: 1,
        hostname: "rogue".into(),
        boot_id: String::new(),
        instance: "00000000feedf00d".into(),
    };
    for k in 0..200u64 {
        let c = mrm_protocol::JointCommand { tick: 1500 + k, joint: 1, torque_nm: 1e3, ..Default::default() };
        commands.put(mrm_protocol::wire::encode(&c, &mut buf)).attachment(&7u64.to_le_bytes()[..]).wait().unwrap();
        if k % 20 == 0 {
            let _ = rogue.put(report_key("b"), serde_json::to_string(&Report::Hello(hello.clone())).unwrap()).wait();
            let exited =
                Report::Exited { joint: 1, slot: mrm_protocol::ModuleSlot::A, token: k, status: 9, log_tail: String::new() };
            let _ = rogue.put(report_key("b"), serde_json::to_string(&exited).unwrap()).wait();
            let m = mrm_protocol::JointMeasurement { tick: 1500 + k, joint: 1, ..Default::default() };
            let _ = rogue.put(down_key(&id, 1), mrm_protocol::wire::encode(&m, &mut buf).to_vec()).wait();
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let o = run.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // Counted once the run is over (no more measurements come).
    std::thread::sleep(Duration::from_millis(200));
    let n = |c: &AtomicUsize| c.load(Ordering::Relaxed);
    let own = n(&own_measurements);
    // The session delivers what it receives, and what it publishes itself, to every subscriber
    // of its own that matches: `mrm/**` sees its own joint's measurements and its 230 forged
    // publications (200 commands, 10 hellos, 10 exits, 10 measurements), b's measurement key
    // its 10 forged measurements. Anything beyond came from host b's keys.
    let (all, orders, theirs) = (n(&everything) - own - 230, n(&b_orders), n(&b_measurements) - 10);
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert!(own > 100, "the rogue session was connected and reached its own joint: {own} measurements");
    assert_eq!((all, orders, theirs), (0, 0, 0), "nothing of host b's (or anything through `mrm/**`) reached host c");
    let b = s["hosts"].as_array().unwrap().iter().find(|h| h["name"] == "b").unwrap().clone();
    assert_eq!(b["protection"], "mutual_tls");
    assert_eq!(b["refused_commands"], 0, "the forged commands never reached the gateway (plain TCP counts them)");
    assert_eq!(b["losses"], 0);
    assert_eq!(s["joints"][1]["restarts"], 0, "forged exit reports restarted nothing");
    assert!(s["joints"][1]["peak_torque_nm"].as_f64().unwrap() < 10.0);
    assert!(
        !has_event(&out, |e| matches!(e, RunEvent::HostRefused { .. })),
        "neither the stranger nor the forged hello got as far as a refusal"
    );
    let connected: Vec<String> = events(&out)
        .into_iter()
        .filter_map(|e| match e {
            RunEvent::HostConnected { host, machine, .. } => Some(format!("{host}@{machine}")),
            _ => None,
        })
        .collect();
    assert_eq!(connected.len(), 2, "b and c, once each: {connected:?}");
    assert!(!connected.iter().any(|h| h.ends_with("@rogue")), "{connected:?}");
}

#[test]
fn across_namespaces_plain_tcp_runs_only_with_insecure_and_says_so() {
    let _serial = serial();
    let Some(mut ns) = Namespaces::create() else { return };
    ns.insecure = true;
    let work = format!("/tmp/mrm-host-b-{}", unique());
    let _b = ns.daemon_b(&work);
    let out = temp_dir("ns-insecure");
    let o = ns.run_in_a("paper_2dof.toml", &out, &["--duration", "1", "--set", "joint[1].host=b"]).output().unwrap();
    ok(&o);
    assert!(stderr(&o).contains("warning: tcp/") && stderr(&o).contains("--insecure"), "{}", stderr(&o));
    assert_eq!(summary(&out)["hosts"][0]["protection"], "insecure");
    // Without --insecure the same endpoint is refused before anything is written.
    let refused = temp_dir("ns-refused");
    let _ = std::fs::remove_dir_all(&refused);
    let cfg = repo().join("configs/paper_2dof.toml");
    let o = Command::new("ip")
        .args(["netns", "exec", &ns.a, mrm(), "run", cfg.to_str().unwrap(), "--out", refused.to_str().unwrap(), "-q"])
        .args(["--listen", &ns.endpoint(), "--set", "joint[1].host=b"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!refused.exists());
}

#[test]
fn a_flood_of_10000_hellos_is_refused_with_a_bounded_record_and_memory_and_the_run_goes_on() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let root = temp_dir("flood");
    let _b = daemon(&endpoint, "b", &root.join("b").display().to_string());
    let cfg = repo().join("configs/paper_2dof.toml");
    let start = |out: &Path| {
        Command::new(mrm())
            .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--listen", &endpoint])
            .args(["--set", "joint[1].host=b", "--mode", "realtime", "--duration", "3"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let peak_rss_kb = |out: &Path| summary(out)["resources"]["supervisor_peak_rss_kb"].as_u64().unwrap();
    // The same run without a flood: the supervisor's memory to compare with.
    let quiet = temp_dir("flood-quiet");
    let o = start(&quiet).wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let out = temp_dir("flood-run");
    let run = start(&out);
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(20)));
    let rogue = session::open(Role::Connect, &endpoint, &Credentials::default(), None).unwrap();
    // 5000 daemons "b" of different pids, and as many hellos that name another host than
    // their key: 10 000 hellos in a burst.
    for pid in 0..5000u32 {
        let hello = Hello {
            name: "b".into(),
            fingerprint: format!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT),
            version: "mrm".into(),
            pid,
            hostname: "flood".into(),
            boot_id: String::new(),
            instance: format!("{:016x}", 0xf00d_0000_u64 + u64::from(pid)),
        };
        let _ = rogue.put(report_key("b"), serde_json::to_string(&Report::Hello(hello.clone())).unwrap()).wait();
        let elsewhere = Hello { name: "c".into(), ..hello };
        let _ = rogue.put(report_key("b"), serde_json::to_string(&Report::Hello(elsewhere)).unwrap()).wait();
    }
    let o = run.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["joints"][1]["restarts"], 0);
    let refused = events(&out).iter().filter(|e| matches!(e, RunEvent::HostRefused { .. })).count();
    // Each new pid is said once, up to 64 per name; the rest are refused without a record.
    assert!((1..=64).contains(&refused), "{refused} host_refused events for 10 000 hellos");
    let connected = events(&out).iter().filter(|e| matches!(e, RunEvent::HostConnected { .. })).count();
    assert_eq!(connected, 1, "the real daemon only");
    let (flooded, calm) = (peak_rss_kb(&out), peak_rss_kb(&quiet));
    println!("supervisor peak RSS: {calm} kB without the flood, {flooded} kB with 10 000 hellos");
    assert!(flooded < calm + 16 * 1024, "the flood grew the supervisor by {} kB", flooded.saturating_sub(calm));
}

#[test]
fn a_killed_supervisor_stops_the_remote_agents_and_the_daemon_waits_for_the_next_run() {
    let _serial = serial();
    let root = temp_dir("orphan");
    let d = root.join("certs");
    certs(&d, &["b"]);
    let endpoint = format!("tls/localhost:{}", port());
    let work = root.join("work-b");
    // The daemon's own output is kept (in the test's directory, kept when it fails).
    let daemon_log = std::fs::File::create(root.join("daemon.log")).unwrap();
    let _b = Daemon(
        Command::new(mrm())
            .args(["host", "--connect", &endpoint, "--work-dir", work.to_str().unwrap()])
            .args(["--certs", d.join("b").to_str().unwrap()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(daemon_log)
            .spawn()
            .unwrap(),
    );
    let run_remote = |out: &Path, duration: &str| {
        let cfg = repo().join("configs/paper_2dof.toml");
        Command::new(mrm())
            .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--listen", &endpoint])
            .args(["--certs", d.to_str().unwrap(), "--set", "joint[1].host=b", "--mode", "realtime", "--duration", duration])
            .args(["--set", "runtime.startup_timeout_s=20"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let out = temp_dir("orphan-run");
    let mut run = run_remote(&out, "30");
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(30)));
    let work_dir = work.to_str().unwrap();
    let pid = remote_agent_pid(work_dir, 1).expect("the remote agent runs");
    // SIGKILL: the supervisor says nothing to anyone. Its router's session ends with it.
    let killed = Instant::now();
    run.kill().unwrap();
    run.wait().unwrap();
    let deadline = Instant::now() + Duration::from_secs(15);
    let gone = || !Path::new(&format!("/proc/{pid}/cmdline")).exists() || remote_agent_pid(work_dir, 1).is_none();
    while !gone() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    let stopped_after = killed.elapsed();
    assert!(gone(), "the orphaned agent {pid} was stopped");
    println!("the orphaned agent was gone {:.0} ms after the supervisor's SIGKILL", stopped_after.as_secs_f64() * 1e3);
    // Within the plant's watchdog time (runtime.watchdog_ms, 2000 ms by default): an orphan is
    // gone before a live supervisor would have declared its joint down.
    assert!(stopped_after < Duration::from_millis(2000), "{stopped_after:?}");
    // The daemon is still there and serves the next run.
    let out2 = temp_dir("orphan-next");
    let next = run_remote(&out2, "1");
    let o = next.wait_with_output().unwrap();
    assert!(o.status.success());
    assert_eq!(summary(&out2)["status"], "completed");
}

#[test]
fn crafted_down_and_up_frames_are_refused_and_counted_and_a_lockstep_run_under_attack_stays_byte_identical() {
    use mrm_protocol::wire::{MAX_FRAME, encode};
    use mrm_protocol::{JointCommand, JointMeasurement, JointRestore, MAX_CHECKPOINT, RESTORE_WARM, RunControl, control};
    let _serial = serial();
    // Loopback plain TCP: any local peer may publish on the run's keys (no access control), so
    // only the seal stands between it and the joint.
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let root = temp_dir("forged-frames");
    let work = root.join("work-b");
    let _b = daemon(&endpoint, "b", work.to_str().unwrap());
    let extra = ["--duration", "6", "--seed", "3", "--no-reference"];
    let out = temp_dir("forged-run");
    let cfg = repo().join("configs/paper_2dof.toml");
    let mut command = Command::new(mrm());
    command.args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--listen", &endpoint]);
    command.args(extra).args(["--set", "joint[1].host=b"]);
    let (run, id) = start_run(&mut command, &out, Duration::from_secs(20));
    let rogue = session::open(Role::Connect, &endpoint, &Credentials::default(), None).unwrap();
    // Genuine down frames with their seals, captured to be replayed.
    let captured = std::sync::Arc::new(std::sync::Mutex::new(Vec::<(Vec<u8>, Vec<u8>)>::new()));
    let sink = captured.clone();
    let capture = rogue
        .declare_subscriber(down_key(&id, 1))
        .callback(move |s| {
            let mut c = sink.lock().unwrap();
            if c.len() < 40 {
                let seal = s.attachment().map(|a| a.to_bytes().into_owned()).unwrap_or_default();
                c.push((s.payload().to_bytes().into_owned(), seal));
            }
        })
        .wait()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while captured.lock().unwrap().len() < 40 {
        assert!(Instant::now() < deadline, "no genuine down frames seen: the run is not going on");
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(capture);
    let replays = captured.lock().unwrap().clone();
    let down = rogue.declare_publisher(down_key(&id, 1)).congestion_control(zenoh::qos::CongestionControl::Block).wait().unwrap();
    let up = rogue.declare_publisher(up_key(&id, 1)).congestion_control(zenoh::qos::CongestionControl::Block).wait().unwrap();
    let mut buf = [0u8; MAX_FRAME];
    let forged_seal = |k: u64| {
        let mut s = [0xa5u8; 24];
        s[..8].copy_from_slice(&(1_000_000 + k).to_le_bytes());
        s
    };
    let (mut unsealed, mut bad_seal) = (0u64, 0u64);
    for k in 0..25u64 {
        // A tick near u64::MAX (taken, it would make every later measurement stale).
        let m = JointMeasurement { tick: u64::MAX - 1 - k, joint: 1, ..Default::default() };
        down.put(encode(&m, &mut buf)).wait().unwrap();
        unsealed += 1;
        down.put(encode(&m, &mut buf)).attachment(&forged_seal(k)[..]).wait().unwrap();
        bad_seal += 1;
        // A warm restore of NaNs.
        let r = JointRestore {
            tick: 0,
            joint: 1,
            flags: RESTORE_WARM,
            checkpoint_len: MAX_CHECKPOINT as u32,
            checkpoint: [f64::NAN; MAX_CHECKPOINT],
            ..Default::default()
        };
        down.put(encode(&r, &mut buf)).attachment(&forged_seal(k)[..]).wait().unwrap();
        bad_seal += 1;
        // A shutdown for this joint, and for all.
        for joint in [1, -1] {
            let c = RunControl { seq: k, command: control::SHUTDOWN, joint };
            down.put(encode(&c, &mut buf)).wait().unwrap();
            unsealed += 1;
            down.put(encode(&c, &mut buf)).attachment(&forged_seal(k)[..]).wait().unwrap();
            bad_seal += 1;
        }
        // An absurd torque for the plant.
        let c = JointCommand { tick: 2000 + k, joint: 1, torque_nm: 1e3, ..Default::default() };
        up.put(encode(&c, &mut buf)).attachment(&forged_seal(k)[..]).wait().unwrap();
        std::thread::sleep(Duration::from_millis(4));
    }
    for (frame, seal) in &replays {
        down.put(frame.clone()).attachment(seal.clone()).wait().unwrap();
    }
    // A genuine measurement's seal on a frame that says something else.
    let (frame, seal) = &replays[replays.len() - 1];
    let mut altered = frame.clone();
    altered[9] ^= 1;
    down.put(altered).attachment(seal.clone()).wait().unwrap();
    bad_seal += 1;
    let o = run.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["joints"][1]["restarts"], 0, "no forged shutdown ended the agent");
    assert_eq!(s["hosts"][0]["refused_commands"], 25, "every forged command refused at the gateway");
    // The remote joint saw the same measurements and answered with the same commands as an
    // all-local run: nothing forged was taken.
    same_log(&out, &local_reference("paper_2dof.toml", &extra));
    let log = work.join(&id).join("logs/agent-1.log");
    let deadline = Instant::now() + Duration::from_secs(10);
    let counted = loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if let Some(line) = text.lines().find(|l| l.contains("down frames (unsealed")) {
            break line.to_string();
        }
        assert!(Instant::now() < deadline, "the agent did not count its refusals: {text}");
        std::thread::sleep(Duration::from_millis(50));
    };
    let total = unsealed + bad_seal + replays.len() as u64;
    let expected = format!(
        "refused {total} down frames (unsealed {unsealed}, bad seal {bad_seal}, replayed {}, malformed 0)",
        replays.len()
    );
    assert!(counted.ends_with(&expected), "{counted}\nexpected: {expected}");
}

#[test]
fn across_namespaces_a_killed_supervisor_leaves_nothing_running_on_the_host_and_its_daemon_serves_the_next_run() {
    let _serial = serial();
    let Some(ns) = Namespaces::create() else { return };
    // Mutual TLS between the namespaces, in lockstep (see tests/multi_host.rs on realtime over
    // zenoh's TLS link).
    let work = format!("/tmp/mrm-host-b-{}", unique());
    let mut b = ns.daemon_b(&work);
    let out = temp_dir("ns-orphan");
    let mut run = ns
        .run_in_a("paper_2dof.toml", &out, &["--duration", "600", "--set", "joint[1].host=b"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(30)), "the run started");
    std::thread::sleep(Duration::from_millis(500));
    let pid = remote_agent_pid(&work, 1).expect("the remote agent of joint 1 runs in namespace b");
    let killed = Instant::now();
    run.kill().unwrap();
    run.wait().unwrap();
    let deadline = Instant::now() + Duration::from_secs(15);
    let gone = || remote_agent_pid(&work, 1).is_none();
    while !gone() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    let stopped_after = killed.elapsed();
    assert!(gone(), "the orphaned agent {pid} in namespace b was stopped");
    println!(
        "across namespaces, the orphaned agent was gone {:.0} ms after the supervisor's SIGKILL",
        stopped_after.as_secs_f64() * 1e3
    );
    assert!(stopped_after < Duration::from_millis(2000), "within the watchdog time: {stopped_after:?}");
    // The daemon (its pid is the one started: `ip netns exec`, `unshare` and `sh -c 'exec'`
    // exec in place) is the only process left that names its work directory.
    assert_eq!(processes_mentioning(&work), vec![b.0.id()], "nothing of the run is left on host b");
    assert!(b.0.try_wait().unwrap().is_none(), "the daemon itself goes on");
    let next = temp_dir("ns-orphan-next");
    let o = ns.run_in_a("paper_2dof.toml", &next, &["--duration", "1", "--set", "joint[1].host=b"]).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&next)["status"], "completed");
}

/// `examples/multi-host/rogue_peer.py` (eclipse-zenoh) inside namespace b, against the run's
/// supervisor in namespace a: what it opened and received (its JSON).
fn rogue_peer_in_b(ns: &Namespaces, run_id: &str, identity: Option<&Path>) -> serde_json::Value {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", &ns.b, "python3"]).arg(repo().join("examples/multi-host/rogue_peer.py"));
    c.args(["--connect", &ns.endpoint(), "--run-id", run_id, "--target-host", "b", "--target-joint", "1"]);
    c.args(["--own-joint", "0", "--seconds", "1.5"]);
    if let Some(dir) = identity {
        c.arg("--identity").arg(dir);
    }
    let o = c.stdin(Stdio::null()).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "rogue_peer.py: {text}\n{}", stderr(&o));
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("rogue_peer.py printed {text}: {e}"))
}

#[test]
fn across_namespaces_a_zenoh_peer_on_the_host_machine_reaches_nothing_without_our_certificate_and_only_its_own_host_with_one() {
    let _serial = serial();
    if !python_has("zenoh") {
        return;
    }
    let Some(ns) = Namespaces::create() else { return };
    // Hosts b and c on the module machine (namespace b), each with its own certificate; the
    // supervisor in namespace a listens on tls/ at its veth address. Lockstep: zenoh's TLS link
    // is not safe under a realtime load (tests/multi_host.rs).
    let (work_b, work_c) = (format!("/tmp/mrm-host-b-{}", unique()), format!("/tmp/mrm-host-c-{}", unique()));
    let _b = ns.daemon_in_b("b", &work_b);
    let _c = ns.daemon_in_b("c", &work_c);
    let out = temp_dir("ns-rogue");
    let placed = ["--duration", "600", "--set", "joint[0].host=c", "--set", "joint[1].host=b"];
    let mut command = ns.run_in_a("paper_2dof.toml", &out, &placed);
    command.args(["--set", "runtime.startup_timeout_s=30"]);
    let (run, id) = start_run(&mut command, &out, Duration::from_secs(40));

    // Strangers: no certificate at all, and another installation's host `b`.
    let none = rogue_peer_in_b(&ns, &id, None);
    let other = temp_dir("ns-rogue-other");
    certs(&other, &["b"]);
    let foreign = rogue_peer_in_b(&ns, &id, Some(&other.join("b")));
    for (who, r) in [("no certificate", &none), ("another authority's b", &foreign)] {
        assert_eq!(r["connected"], false, "{who}: the TLS handshake fails, no session: {r}");
        assert_eq!(r["received"], serde_json::json!({}), "{who}: {r}");
    }
    // Host c's own certificate, turned against host b from c's machine.
    let c = rogue_peer_in_b(&ns, &id, Some(&ns.certs.join("c")));
    println!("with c's certificate, the rogue peer: {c}");
    assert_eq!(c["connected"], true, "{c}");
    let received = |k: &str| c["received"][k].as_u64().unwrap_or(0);
    assert!(received("own_down") > 100, "the positive control: c's identity reaches c's joint: {c}");
    assert_eq!(
        (received("target_host"), received("target_joint"), received("other")),
        (0, 0, 0),
        "nothing of host b's, nor anything else, reached c's identity: {c}"
    );
    assert!(c["forged"].as_u64().unwrap() > 1000, "the forgeries were sent (and dropped by the router): {c}");

    // SIGTERM: the run ends as interrupted, with its summary.
    // SAFETY: kill has no memory preconditions; the pid is the run's (`ip netns exec` execs).
    unsafe { libc::kill(run.id() as i32, libc::SIGTERM) };
    let o = run.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    let s = summary(&out);
    assert_eq!(s["status"], "interrupted");
    for h in s["hosts"].as_array().unwrap() {
        assert_eq!(h["protection"], "mutual_tls", "{h}");
        assert_eq!((h["losses"].as_u64(), h["refused_commands"].as_u64()), (Some(0), Some(0)), "{h}");
    }
    for j in 0..2 {
        assert_eq!(s["joints"][j]["restarts"], 0, "forged exit reports and kill orders restarted nothing");
        assert_eq!(s["joints"][j]["fallback_ticks"], 0, "forged measurements and end-run orders reached no agent");
    }
    assert!(s["joints"][1]["peak_torque_nm"].as_f64().unwrap() < 10.0, "the forged 1 kN m commands were never applied");
    assert!(!has_event(&out, |e| matches!(e, RunEvent::HostRefused { .. })), "no forged hello got as far as a refusal");
    let connected = events(&out).iter().filter(|e| matches!(e, RunEvent::HostConnected { .. })).count();
    assert_eq!(connected, 2, "b and c, once each");
}
