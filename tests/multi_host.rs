//! Joints on other hosts (docs/multi-host.md), end to end.
//!
//! - Loopback (no namespaces): host daemons on 127.0.0.1; a lockstep run with remote joints is
//!   byte-identical to the all-local run; another build's daemon is refused; commands from a
//!   second publisher are refused.
//! - Two network namespaces joined by a veth pair: the supervisor and the plant in one, a host
//!   daemon in the other under its own mount namespace with fresh tmpfs over `/dev/shm` and
//!   `/tmp` (nothing can pass through shared memory). Determinism, a remote agent SIGKILLed, the
//!   daemon killed and started again, the link down for 200 ms, and what listens. These need
//!   root and `ip`/`unshare` (as CI has); elsewhere they say so and pass.
//!
//! Traffic stays on the namespaces' own 10.213.x.0/24 addresses and on loopback.

mod common;
#[path = "multi_host/support.rs"]
mod support;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use mrm_protocol::ModuleSlot;
use mrm_protocol::events::TakeoverCause;
use supervisor::remote::session::{self, Credentials, Role};
use supervisor::remote::{Hello, Order, Report, order_key, report_key, supervisor_key, up_key};
use support::*;
use zenoh::Wait;

#[test]
fn loopback_lockstep_with_joints_on_two_hosts_and_planned_faults_is_byte_identical_to_the_all_local_run() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let work = temp_dir("hosts");
    let (wb, wc) = (work.join("b"), work.join("c"));
    let _b = daemon(&endpoint, "b", wb.to_str().unwrap());
    let _c = daemon(&endpoint, "c", wc.to_str().unwrap());
    let out = temp_dir("remote");
    // Planned faults on the remote joints go through their daemons and keep the run
    // deterministic, as locally.
    let extra =
        ["--duration", "2", "--seed", "5", "--fault", "kill:joint=1@0.6s", "--fault", "stall:joint=2@1s..1.2s", "--no-reference"];
    let mut args = extra.to_vec();
    args.extend(["--listen", &endpoint, "--set", "joint[1].host=b", "--set", "joint[2].host=c"]);
    ok(&run_config("three_dof.toml", &out, &args));
    let local = local_reference("three_dof.toml", &extra);
    same_log(&out, &local);
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["deterministic"], true);
    let hosts = s["hosts"].as_array().unwrap();
    assert_eq!(hosts.len(), 2);
    assert_eq!(
        (hosts[0]["name"].as_str(), hosts[0]["joints"][0].as_u64(), hosts[0]["losses"].as_u64()),
        (Some("b"), Some(1), Some(0))
    );
    assert_eq!((hosts[1]["name"].as_str(), hosts[1]["joints"][0].as_u64()), (Some("c"), Some(2)));
    assert!(has_event(&out, |e| matches!(e, RunEvent::HostConnected { host, pid, .. } if host == "b" && *pid > 0)));
    assert!(has_event(
        &out,
        |e| matches!(e, RunEvent::ProcessStarted { joint: Some(2), command, .. } if command.contains("on host c"))
    ));
    assert!(has_event(&out, |e| matches!(e,
        RunEvent::SignalSent { joint: 1, process, signal: AgentSignal::Kill, .. } if process == "agent-1")));
    assert!(has_event(
        &out,
        |e| matches!(e, RunEvent::ProcessKilled { joint: 1, place: Some(p), .. } if p.contains("on host b"))
    ));
    assert!(has_event(&out, |e| matches!(e, RunEvent::SignalSent { joint: 2, signal: AgentSignal::Stop, .. })));
    assert_eq!(s["joints"][1]["restarts"], 1);
    // The remote agents ran from the daemons' work directories, with the spec sent over zenoh.
    assert!(std::fs::read_dir(&wb).unwrap().flatten().any(|run| run.path().join("joint_1.json").is_file()));
}

#[test]
fn loopback_a_twin_on_another_host_than_its_joints_module_takes_over_at_the_kills_tick_as_a_local_twin_does() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let work = temp_dir("twin-hosts");
    let (wb, wc) = (work.join("b"), work.join("c"));
    let _b = daemon(&endpoint, "b", wb.to_str().unwrap());
    let _c = daemon(&endpoint, "c", wc.to_str().unwrap());
    let out = temp_dir("twin-remote");
    let args = [
        "--duration",
        "2",
        "--no-csv",
        "--no-reference",
        "--listen",
        &endpoint,
        "--set",
        "runtime.standby=hot",
        "--set",
        "joint[1].host=b",
        "--set",
        "joint[1].standby_host=c",
        "--fault",
        "kill:joint=joint2@1s",
    ];
    ok(&run_config("paper_2dof.toml", &out, &args));
    assert_eq!(
        trajectory(&out),
        fault_free("twin-ref", "2").1,
        "q, qd and the applied torque of every tick are the fault-free run's"
    );
    let s = summary(&out);
    let fault = &s["faults"][0];
    assert_eq!((fault["takeover_ticks"].as_u64(), fault["fallback_ticks"].as_u64()), (Some(0), Some(0)), "{fault}");
    assert!(fault["standby_restored_ms"].as_f64().is_some(), "the restarted module on b is in step: {fault}");
    let hosts = s["hosts"].as_array().unwrap();
    assert_eq!((hosts[0]["name"].as_str(), hosts[0]["joints"].clone()), (Some("b"), serde_json::json!([1])));
    assert_eq!((hosts[1]["name"].as_str(), hosts[1]["standby_joints"].clone()), (Some("c"), serde_json::json!([1])));
    assert!(has_event(&out, |e| matches!(e,
        RunEvent::ProcessStarted { process, command, .. } if process == "agent-1b" && command.contains("on host c"))));
    // The twin took over at the kill's tick; the killed module's restart on b became the twin,
    // warm from the twin's state, and stayed equal to it (no standby_diverged).
    assert_eq!(
        standby_events(&out),
        vec![
            (1000, RunEvent::StandbyTakeover { joint: 1, slot: ModuleSlot::B, cause: TakeoverCause::Kill }),
            (1100, RunEvent::StandbyUp { joint: 1, slot: ModuleSlot::A }),
        ]
    );
    assert!(wc.read_dir().unwrap().flatten().any(|run| run.path().join("joint_1b.json").is_file()), "the twin ran on c");
}

#[test]
fn a_run_with_a_remote_joint_and_no_listen_endpoint_is_refused_at_the_joints_host_key() {
    let out = temp_dir("nolisten");
    let o = run_config("paper_2dof.toml", &out, &["--set", "joint[1].host=b"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("joint[1].host") && err.contains("runtime.listen") && err.contains("--listen"), "{err}");
    let o = run_config("paper_2dof.toml", &out, &["--set", "joint[1].host=a/b", "--listen", "tcp/127.0.0.1:1"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("a host name is 1 to 64"), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `mrm run configs/paper_2dof.toml --listen ENDPOINT extra...` in the background.
fn spawn_run(endpoint: &str, out: &Path, extra: &[&str]) -> Child {
    let cfg = repo().join("configs/paper_2dof.toml");
    Command::new(mrm())
        .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--listen", endpoint])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Says hello as `hello` until the supervisor refuses it; returns the refusal's reason and
/// whether it may retry.
fn await_refusal(s: &zenoh::Session, orders: &FakeOrders, hello: &Hello) -> (String, bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let _ = s.put(report_key(&hello.name), serde_json::to_string(&Report::Hello(hello.clone())).unwrap()).wait();
        if let Ok(Some(sample)) = orders.recv_timeout(Duration::from_millis(200))
            && let Ok(Order::Refused { reason, retry }) = serde_json::from_slice::<Order>(&sample.payload().to_bytes())
        {
            return (reason, retry);
        }
        assert!(Instant::now() < deadline, "no refusal");
    }
}

type FakeOrders = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// Plays a daemon from this test: a client session that sends hellos as `name`.
fn fake_host(
    endpoint: &str,
    name: &str,
    fingerprint: &str,
) -> (zenoh::Session, zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>, Hello) {
    fake_host_with(endpoint, name, fingerprint, &Credentials::default())
}

/// [`fake_host`] with `credentials`.
fn fake_host_with(
    endpoint: &str,
    name: &str,
    fingerprint: &str,
    credentials: &Credentials,
) -> (zenoh::Session, zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>, Hello) {
    let deadline = Instant::now() + Duration::from_secs(10);
    let s = loop {
        match session::open(Role::Connect, endpoint, credentials, None) {
            Ok(s) => break s,
            Err(e) if Instant::now() > deadline => panic!("{e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    };
    let instance = "00000000feedf00d";
    let orders = s.declare_subscriber(order_key(name, instance)).wait().unwrap();
    let hello = Hello {
        name: name.into(),
        fingerprint: fingerprint.into(),
        version: "mrm 0.0.9".into(),
        pid: 4242,
        hostname: "elsewhere".into(),
        boot_id: "x".into(),
        instance: instance.into(),
    };
    (s, orders, hello)
}

#[test]
fn a_daemon_of_another_build_is_refused_with_both_fingerprints_and_the_run_says_so() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let out = temp_dir("refused");
    let run = spawn_run(&endpoint, &out, &["--set", "joint[1].host=b"]);
    let (s, orders, hello) = fake_host(&endpoint, "b", "0123456789abcdef");
    let (reason, retry) = await_refusal(&s, &orders, &hello);
    assert!(!retry, "another build cannot come back");
    let mine = format!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT);
    assert!(reason.contains("0123456789abcdef (mrm 0.0.9)") && reason.contains(&mine), "{reason}");
    let o = run.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("host `b` was refused: protocol fingerprint 0123456789abcdef"), "{err}");
    assert!(has_event(&out, |e| matches!(e,
        RunEvent::HostRefused { host, reason } if host == "b" && reason.contains("protocol fingerprint 0123456789abcdef"))));
    assert_eq!(summary(&out)["status"], "failed");
}

#[test]
fn commands_from_a_second_publisher_of_a_remote_joint_are_refused_and_counted() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let work = temp_dir("intruder");
    let _b = daemon(&endpoint, "b", work.join("b").to_str().unwrap());
    let out = temp_dir("intruded");
    let run = spawn_run(&endpoint, &out, &["--set", "joint[1].host=b", "--mode", "realtime", "--duration", "2"]);
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(15)));
    let id = run_id(&out);
    let (s, _orders, _) = fake_host(&endpoint, "intruder", "");
    let intruder = s.declare_publisher(up_key(&id, 1)).wait().unwrap();
    let mut buf = [0u8; mrm_protocol::wire::MAX_FRAME];
    for k in 0..200u64 {
        // An absurd torque for every tick, without the incarnation's token (or with a wrong one).
        let c = mrm_protocol::JointCommand { tick: 500 + k, joint: 1, torque_nm: 1e3, ..Default::default() };
        let frame = mrm_protocol::wire::encode(&c, &mut buf);
        if k % 2 == 0 {
            intruder.put(frame).wait().unwrap();
        } else {
            intruder.put(frame).attachment(&7u64.to_le_bytes()[..]).wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(run.wait_with_output().unwrap().status.success());
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["hosts"][0]["refused_commands"], 200);
    assert_eq!(s["joints"][1]["rejected_commands"], 0, "none reached the plant");
    assert!(s["joints"][1]["peak_torque_nm"].as_f64().unwrap() < 10.0);
}

// ---- two network namespaces ----

/// Realtime namespace tests run over zenoh's QUIC link (`quic/`, mutual TLS with the same
/// certificates) or plain TCP, not over `tls/`: zenoh 1.10.2's TLS link reads and writes one rustls stream from two tasks at
/// once (eclipse-zenoh/zenoh#2557), and under CPU load a realtime run over `tls/` has aborted
/// ("memory allocation of 140585755421792 bytes failed" in `rustls::Error::clone`, from
/// `LinkUnicastTls::write_all`): once in a full `.ci/run`, twice in about 40 runs of the
/// link-down test beside two busy loops. The lockstep test below and `tests/secure_hosts.rs`
/// cover `tls/`.
const REALTIME_OVER_QUIC: bool = true;

#[test]
fn across_namespaces_a_lockstep_run_with_every_joint_remote_is_byte_identical() {
    let _serial = serial();
    let Some(ns) = Namespaces::create() else { return };
    let work = format!("/tmp/mrm-host-b-{}", unique());
    let _b = ns.daemon_b(&work);
    let out = temp_dir("ns-remote");
    let extra = ["--duration", "2", "--set", "joint[0].host=b", "--set", "joint[1].host=b"];
    ok(&ns.run_in_a("paper_2dof.toml", &out, &extra).output().unwrap());
    let local = local_reference("paper_2dof.toml", &["--duration", "2"]);
    same_log(&out, &local);
    assert_eq!(summary(&out)["deterministic"], true);
    assert_eq!(summary(&out)["hosts"][0]["protection"], "mutual_tls", "the namespaces speak mutual TLS");
    // The daemon's /tmp is its own tmpfs: its work directory is not on this side.
    assert!(!Path::new(&work).exists());
}

#[test]
fn across_namespaces_a_twin_on_the_other_host_is_restarted_there_and_takes_over_a_killed_local_module_at_the_same_tick() {
    let _serial = serial();
    let Some(ns) = Namespaces::create() else { return };
    let work = format!("/tmp/mrm-host-b-{}", unique());
    let _b = ns.daemon_b(&work);
    let out = temp_dir("ns-twin");
    // Joint 1's module runs beside the plant in namespace a, its twin on host b: first the
    // twin is killed (its daemon restarts it, warm from the module's state), then the module.
    let extra = [
        "--duration",
        "2",
        "--no-csv",
        "--no-reference",
        "--set",
        "runtime.standby=hot",
        "--set",
        "joint[1].standby_host=b",
        "--fault",
        "kill:joint=joint2@0.5s,target=standby",
        "--fault",
        "kill:joint=joint2@1s",
    ];
    ok(&ns.run_in_a("paper_2dof.toml", &out, &extra).output().unwrap());
    assert_eq!(
        trajectory(&out),
        fault_free("twin-ref", "2").1,
        "q, qd and the applied torque of every tick are the fault-free run's"
    );
    let s = summary(&out);
    assert_eq!(s["hosts"][0]["standby_joints"], serde_json::json!([1]), "{}", s["hosts"]);
    assert_eq!(s["hosts"][0]["protection"], "mutual_tls");
    assert_eq!(s["joints"][1]["fallback_ticks"], 0);
    assert_eq!(
        standby_events(&out),
        vec![
            (500, RunEvent::StandbyDown { joint: 1, slot: ModuleSlot::B, cause: TakeoverCause::Kill }),
            (600, RunEvent::StandbyUp { joint: 1, slot: ModuleSlot::B }),
            (1000, RunEvent::StandbyTakeover { joint: 1, slot: ModuleSlot::B, cause: TakeoverCause::Kill }),
            (1100, RunEvent::StandbyUp { joint: 1, slot: ModuleSlot::A }),
        ]
    );
    assert!(has_event(&out, |e| matches!(e,
        RunEvent::ProcessKilled { joint: 1, process, place: Some(p), .. } if process == "agent-1b" && p.contains("on host b"))));
}

#[test]
fn across_namespaces_a_sigkilled_remote_agent_falls_back_and_is_restarted_by_its_host() {
    let _serial = serial();
    let Some(mut ns) = Namespaces::create() else { return };
    ns.quic = REALTIME_OVER_QUIC;
    let work = format!("/tmp/mrm-host-b-{}", unique());
    let _b = ns.daemon_b(&work);
    let out = temp_dir("ns-kill");
    let run = ns.realtime_run_with_remote_joint_1(&out, "4");
    let pid = remote_agent_pid(&work, 1).expect("the remote agent of joint 1");
    // SAFETY: kill on a pid we just found.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let o = run.wait_with_output().unwrap();
    assert!(o.status.success(), "{:?}: {}", o.status, String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["joints"][1]["restarts"], 1);
    assert!(has_event(&out, |e| matches!(e,
        RunEvent::ProcessDied { joint: Some(1), status, place: Some(p), .. }
            if status.contains("killed by signal 9") && p.contains("on host b"))));
    assert!(has_event(&out, |e| matches!(e, RunEvent::ProcessRestarted { joint: 1, place, .. } if place.contains("on host b"))));
    assert!(has_event(&out, |e| matches!(e, RunEvent::JointUp { joint: 1, .. })), "joint 1 rejoined");
    assert!(s["joints"][1]["fallback_ticks"].as_u64().unwrap() > 0);
    assert_eq!(s["hosts"][0]["losses"], 0);
}

#[test]
fn across_namespaces_a_killed_daemon_is_a_lost_host_and_its_joints_rejoin_when_it_returns() {
    let _serial = serial();
    let Some(mut ns) = Namespaces::create() else { return };
    // Over QUIC (UDP) nothing tells the supervisor that a killed process's connection is gone
    // (a TCP one is closed by its kernel at once): it notices at zenoh's lease, 10 s by
    // default, longer than this run. A 2 s lease (keep-alives every 500 ms) on both sides.
    ns.quic = REALTIME_OVER_QUIC;
    ns.zenoh_config = Some("{ transport: { link: { tx: { lease: 2000, keep_alive: 4 } } } }");
    let work = format!("/tmp/mrm-host-b-{}", unique());
    let mut b = ns.daemon_b(&work);
    let out = temp_dir("ns-daemon");
    // 8 s: the kill falls at about 1 s and the loss is seen at about 3 s; the new daemon's QUIC
    // session, the agent's start and its READY then took more than the 1.7 s a 5 s run left in
    // one `.ci/run` (and in 1 of 23 loaded runs before).
    let run = ns.realtime_run_with_remote_joint_1(&out, "8");
    // SIGKILL the daemon itself (the `mrm host` that `sh` exec'd into); its agent dies with it.
    let _ = b.0.kill();
    let _ = b.0.wait();
    assert!(wait_for_event(&out, "host_lost", Duration::from_secs(5)), "the loss of host b is noticed");
    std::thread::sleep(Duration::from_millis(300));
    let _b2 = ns.daemon_b(&work);
    let o = run.wait_with_output().unwrap();
    assert!(o.status.success(), "{:?}: {}", o.status, String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert!(has_event(&out, |e| matches!(e, RunEvent::HostLost { host, joints } if host == "b" && joints == &[1])));
    assert!(has_event(&out, |e| matches!(e,
        RunEvent::ProcessDied { joint: Some(1), place: Some(p), .. } if p.contains("host `b` lost"))));
    let connected = events(&out).iter().filter(|e| matches!(e, RunEvent::HostConnected { .. })).count();
    assert_eq!(connected, 2, "connected, lost, connected again");
    assert!(has_event(&out, |e| matches!(e, RunEvent::JointUp { joint: 1, .. })), "joint 1 rejoined");
    assert_eq!(s["hosts"][0]["losses"], 1);
    assert_eq!(s["hosts"][0]["connected_at_end"], true);
    assert!(s["joints"][1]["fallback_ticks"].as_u64().unwrap() > 100);
}

/// A 4 s realtime run with joint 1 on host b whose link is taken down for 200 ms at 1 s:
/// the remote and the local joint's fallback ticks, and the summary. Over `quic/` (mutual TLS)
/// when `quic`, else plain TCP with `--insecure`.
fn link_down_for_200_ms(quic: bool) -> (u64, u64, serde_json::Value) {
    let Some(mut ns) = Namespaces::create() else { return (0, 0, serde_json::Value::Null) };
    ns.quic = quic;
    ns.insecure = !quic;
    let work = format!("/tmp/mrm-host-b-{}", unique());
    let _b = ns.daemon_b(&work);
    let out = temp_dir("ns-link");
    let run = ns.realtime_run_with_remote_joint_1(&out, "4");
    // What listens in namespace a while the run is up: the configured endpoint only.
    let ss = Command::new("ip").args(["netns", "exec", &ns.a, "ss", "-H", "-ltnup"]).output().unwrap();
    let listening = String::from_utf8_lossy(&ss.stdout).to_string();
    for line in listening.lines().filter(|l| !l.trim().is_empty()) {
        assert!(line.contains(&format!("{}:7447", ns.ip_a)), "something else listens: {line}");
    }
    ns.link(false);
    std::thread::sleep(Duration::from_millis(200));
    ns.link(true);
    let o = run.wait_with_output().unwrap();
    assert!(o.status.success(), "{:?}: {}", o.status, String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["hosts"][0]["protection"], if quic { "mutual_tls" } else { "insecure" });
    let remote = s["joints"][1]["fallback_ticks"].as_u64().unwrap();
    let local = s["joints"][0]["fallback_ticks"].as_u64().unwrap();
    eprintln!("fallback ticks over the outage ({}): remote joint {remote}, local joint {local}", ns.endpoint());
    assert!(remote >= 150, "the remote joint held its fallback through the outage: {remote} ticks");
    assert_eq!(s["hosts"][0]["losses"], 0, "200 ms is within zenoh's lease: the session survives");
    // The outage's fallback ended (joint 1 was served again after the link came back), and the
    // joint was served at the end of the run: its last fallback event is an end. (Which tick
    // the outage falls on depends on when the run's ticks began before `all_ready` was read.)
    let fallback: Vec<(u64, bool, u64)> = mrm_protocol::events::read_events(&out)
        .iter()
        .filter_map(|e| match e.event {
            RunEvent::FallbackStart { joint: 1 } => Some((e.tick?, true, 0)),
            RunEvent::FallbackEnd { joint: 1, ticks } => Some((e.tick?, false, ticks)),
            _ => None,
        })
        .collect();
    let outage = fallback.iter().filter(|f| !f.1).max_by_key(|f| f.2);
    assert!(outage.is_some_and(|f| f.2 >= 150), "the outage's fallback ended: {fallback:?}");
    assert!(fallback.last().is_some_and(|f| !f.1), "joint 1 was served at the end of the run: {fallback:?}");
    (remote, local, s)
}

#[test]
fn across_namespaces_a_link_down_for_200_ms_falls_back_for_the_remote_joint_only_and_it_rejoins() {
    let _serial = serial();
    let (remote, local, s) = link_down_for_200_ms(false);
    if s.is_null() {
        return;
    }
    // Taken down with it, the local joint would count as many as the remote one. Here, 4 pairs
    // over mutual TLS and 4 over plain TCP gave 11 to 45 local against 242 to 696 remote; a full
    // .ci/run on the loaded machine once gave 107 against 410. Over QUIC beside two busy loops
    // the local joint fell back too (next test), so this bound is plain TCP's.
    assert!(local * 2 < remote, "the local joint was not taken down with it: {local} against {remote}");
}

#[test]
fn across_namespaces_a_link_down_for_200_ms_over_quic_with_certificates_keeps_the_session_and_the_remote_joint_rejoins() {
    let _serial = serial();
    // The same outage over mutual TLS (zenoh's QUIC link; its TLS link is unsafe under a
    // realtime load, REALTIME_OVER_QUIC). The local joint's bound is not asserted: zenoh's
    // QUIC link does its work in user-space threads, and beside two busy loops on a 2-core
    // machine both joints fell back for most of the run (2042-2265 local and 2480-2743 remote
    // fallback ticks of 4000, 8 of 8 runs; unloaded: 26 local, 315 remote).
    let (remote, local, s) = link_down_for_200_ms(true);
    if !s.is_null() {
        println!("over quic/: remote joint {remote}, local joint {local} fallback ticks");
    }
}

#[test]
fn the_bare_zenoh_round_trip_to_a_loopback_daemon_is_measured() {
    let _serial = serial();
    let endpoint = std::env::var("PING_EP").unwrap_or_else(|_| format!("tcp/127.0.0.1:{}", port()));
    let work = temp_dir("ping");
    let _b = (std::env::var("PING_EP").is_err()).then(|| daemon(&endpoint, "b", work.join("b").to_str().unwrap()));
    let p = supervisor::remote::ping::bare_round_trip(&endpoint, "b", &Credentials::default(), Some(1000.0), 300).unwrap();
    assert_eq!(p.count, 300);
    assert!(p.p50_us > 1.0 && p.p50_us < 50_000.0, "{p:?}");
}

#[test]
fn mutual_tls_from_the_users_zenoh_files_carries_a_remote_joint_and_refuses_a_daemon_without_a_certificate() {
    if !sh(&["openssl", "version"]) {
        eprintln!("skipped: the TLS test needs openssl");
        return;
    }
    let _serial = serial();
    let d = temp_dir("tls");
    certificates(&d);
    let p = |f: &str| d.join(f).display().to_string();
    let server = format!(
        r#"{{ transport: {{ link: {{ tls: {{ root_ca_certificate: "{}", listen_certificate: "{}", listen_private_key: "{}", enable_mtls: true }} }} }} }}"#,
        p("ca.pem"),
        p("server.pem"),
        p("server-key.pem")
    );
    let client = format!(
        r#"{{ transport: {{ link: {{ tls: {{ root_ca_certificate: "{}", connect_certificate: "{}", connect_private_key: "{}", enable_mtls: true }} }} }} }}"#,
        p("ca.pem"),
        p("client.pem"),
        p("client-key.pem")
    );
    let no_certificate = format!(r#"{{ transport: {{ link: {{ tls: {{ root_ca_certificate: "{}" }} }} }} }}"#, p("ca.pem"));
    std::fs::write(d.join("server.json5"), server).unwrap();
    std::fs::write(d.join("client.json5"), client).unwrap();
    std::fs::write(d.join("anonymous.json5"), no_certificate).unwrap();
    let endpoint = format!("tls/localhost:{}", port());
    // A daemon without a client certificate cannot join; the one with it can.
    let _anonymous = daemon_with(&endpoint, "b", &p("anon"), &["--zenoh-config", &p("anonymous.json5")]);
    let _c = daemon_with(&endpoint, "c", &p("work"), &["--zenoh-config", &p("client.json5")]);
    let out = temp_dir("tls-run");
    let zenoh_config = format!("runtime.zenoh.config={}", p("server.json5"));
    let o = run_config(
        "paper_2dof.toml",
        &out,
        // A generous start-up: under the full suite's load the remote agent's own TLS session
        // once took longer than the default 10 s to report ready (the claim here is that TLS
        // carries the joint, not how fast it starts).
        &[
            "--duration",
            "1",
            "--listen",
            &endpoint,
            "--set",
            "joint[1].host=c",
            "--set",
            &zenoh_config,
            "--set",
            "runtime.startup_timeout_s=30",
        ],
    );
    ok(&o);
    let s = summary(&out);
    assert_eq!((s["status"].as_str(), s["ticks"].as_u64()), (Some("completed"), Some(1000)));
    assert!(has_event(&out, |e| matches!(e, RunEvent::HostConnected { host, .. } if host == "c")));
    // The anonymous daemon's run: nobody named b ever got through.
    let out2 = temp_dir("tls-anon");
    let o = run_config(
        "paper_2dof.toml",
        &out2,
        &[
            "--duration",
            "1",
            "--listen",
            &endpoint,
            "--set",
            "joint[1].host=b",
            "--set",
            &zenoh_config,
            "--set",
            "runtime.startup_timeout_s=3",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("host(s) b did not connect"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_second_daemon_taking_a_connected_hosts_name_is_refused_as_a_standby_and_the_run_goes_on() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let work = temp_dir("twin");
    let _b = daemon(&endpoint, "b", work.join("b").to_str().unwrap());
    let out = temp_dir("twin-run");
    let run = spawn_run(&endpoint, &out, &["--set", "joint[1].host=b", "--mode", "realtime", "--duration", "2"]);
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(15)));
    let (s, orders, hello) = fake_host(&endpoint, "b", &format!("{:016x}", mrm_protocol::PROTOCOL_FINGERPRINT));
    let (reason, retry) = await_refusal(&s, &orders, &hello);
    assert!(retry, "a standby may come back");
    assert!(reason.contains("a daemon named `b` is already connected") && reason.contains("pid 4242 on elsewhere"), "{reason}");
    assert!(run.wait_with_output().unwrap().status.success());
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["joints"][1]["restarts"], 0);
    assert!(has_event(&out, |e| matches!(e, RunEvent::HostRefused { reason, .. } if reason.contains("already connected"))));
}

#[test]
fn a_standby_daemon_of_the_same_name_takes_over_when_the_first_one_is_killed() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let work = temp_dir("standby");
    let mut first = daemon(&endpoint, "b", work.join("b1").to_str().unwrap());
    let mut second = daemon(&endpoint, "b", work.join("b2").to_str().unwrap());
    let out = temp_dir("standby-run");
    let run = spawn_run(&endpoint, &out, &["--set", "joint[1].host=b", "--mode", "realtime", "--duration", "4"]);
    assert!(wait_for_event(&out, "all_ready", Duration::from_secs(15)));
    std::thread::sleep(Duration::from_millis(800));
    // Kill the daemon that was welcomed (the other one waits as a standby).
    let welcomed = events(&out)
        .iter()
        .find_map(|e| match e {
            RunEvent::HostConnected { pid, .. } => Some(*pid),
            _ => None,
        })
        .unwrap();
    let victim = if first.0.id() == welcomed { &mut first } else { &mut second };
    assert_eq!(victim.0.id(), welcomed);
    let _ = victim.0.kill();
    let _ = victim.0.wait();
    assert!(run.wait_with_output().unwrap().status.success());
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["hosts"][0]["losses"], 1);
    assert_eq!(s["hosts"][0]["connected_at_end"], true);
    let connected: Vec<u32> = events(&out)
        .iter()
        .filter_map(|e| match e {
            RunEvent::HostConnected { pid, .. } => Some(*pid),
            _ => None,
        })
        .collect();
    assert_eq!(connected.len(), 2, "{connected:?}");
    assert_ne!(connected[1], welcomed, "the standby took over: {connected:?}");
    assert!(has_event(&out, |e| matches!(e, RunEvent::JointUp { joint: 1, .. })));
}

/// The Rust PD module, built by the workspace beside `mrm`.
fn rust_pd() -> String {
    std::path::Path::new(mrm()).with_file_name("rust_pd").to_string_lossy().into_owned()
}

/// `mrm run` of examples/controllers/paper_2dof_rust_pd.toml with joint 0's PD local, joint 1
/// on host `b` with `controller`.
fn pd_run(out: &Path, endpoint: &str, controller: &str) -> std::process::Output {
    let cfg = repo().join("examples/controllers/paper_2dof_rust_pd.toml");
    let local = format!("joint[0].controller.command=[\"{}\"]", rust_pd());
    let remote = format!("joint[1].controller={controller}");
    run(&[
        "run",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
        "--duration",
        "11",
        "--no-reference",
        "--listen",
        endpoint,
        "--set",
        &local,
        "--set",
        "joint[1].host=b",
        "--set",
        &remote,
    ])
}

#[test]
fn loopback_a_module_program_of_a_hosts_allow_list_gives_the_all_local_log() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let work = temp_dir("allow");
    let allow = format!("pd={}", rust_pd());
    let _b = daemon_with(&endpoint, "b", work.to_str().unwrap(), &["--allow", &allow]);
    let out = temp_dir("remote-pd");
    ok(&pd_run(&out, &endpoint, r#"{program="pd",terms=["e","e_dot"],params={kp=2.0,kd=0.08}}"#));
    let local = temp_dir("local-pd");
    let cfg = repo().join("examples/controllers/paper_2dof_rust_pd.toml");
    let all = format!("joint.controller.command=[\"{}\"]", rust_pd());
    ok(&run(&[
        "run",
        cfg.to_str().unwrap(),
        "--out",
        local.to_str().unwrap(),
        "-q",
        "--duration",
        "11",
        "--no-reference",
        "--set",
        &all,
    ]));
    same_log(&out, &local);
    assert!(has_event(
        &out,
        |e| matches!(e, RunEvent::ProcessStarted { joint: Some(1), command, .. } if command.contains("on host b"))
    ));
}

#[test]
fn loopback_a_program_outside_a_hosts_allow_list_or_declaring_other_terms_is_refused_and_never_run() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let work = temp_dir("allow-refused");
    let allow = format!("pd={}", rust_pd());
    let _b = daemon_with(&endpoint, "b", work.to_str().unwrap(), &["--allow", &allow]);
    let cases = [
        (r#"{program="sh",terms=[]}"#, "host b has no module program `sh` in its allow list (allowed: pd)"),
        (
            r#"{program="pd",terms=["e"],params={kp=2.0,kd=0.08}}"#,
            "module program `pd` of host b: declares the terms [e, e_dot] where the configuration lists [e]",
        ),
    ];
    for (controller, expected) in cases {
        let out = temp_dir("refused-pd");
        let o = pd_run(&out, &endpoint, controller);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{controller}: the run must fail");
        assert!(err.contains(expected), "{controller}: expected `{expected}` in:\n{err}");
    }
    // Nothing but the allowed program's declaration ran on the host: no module log anywhere.
    let logs: Vec<_> = walk(&work).into_iter().filter(|p| p.to_string_lossy().contains("module-")).collect();
    assert!(logs.is_empty(), "{logs:?}");
}

#[test]
fn a_command_on_a_remote_joint_is_refused_at_load_with_the_allow_list_way() {
    let cfg = repo().join("examples/controllers/paper_2dof_rust_pd.toml");
    let out = temp_dir("command-remote");
    let o = run(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--set", "joint[1].host=b"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("joint[1].controller.command") && err.contains("never runs a command sent over the network"), "{err}");
    assert!(err.contains("mrm host --allow NAME=COMMAND"), "{err}");
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// A rogue supervisor (this test, on the daemon's endpoint) orders a daemon around with run ids
/// that are paths: nothing is created outside the daemon's work directory, and a spawn that
/// cannot be carried out is reported instead of dropped.
#[test]
fn crafted_welcome_and_spawn_orders_with_path_run_ids_create_nothing_outside_the_work_directory() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let root = temp_dir("crafted");
    let work = root.join("work");
    let rogue = session::open(Role::Listen, &endpoint, &Credentials::default(), None).unwrap();
    let reports = rogue.declare_subscriber(report_key("b")).wait().unwrap();
    let _b = daemon(&endpoint, "b", work.to_str().unwrap());
    let next_report = || -> Report {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Ok(Some(s)) = reports.recv_timeout(Duration::from_millis(100))
                && let Ok(r) = serde_json::from_slice::<Report>(&s.payload().to_bytes())
            {
                return r;
            }
            assert!(Instant::now() < deadline, "no report from the daemon");
        }
    };
    let next_spawn_failure = || loop {
        if let Report::SpawnFailed { error, .. } = next_report() {
            break error;
        }
    };
    let instance = loop {
        if let Report::Hello(h) = next_report() {
            break h.instance;
        }
    };
    let order = |o: &Order| rogue.put(order_key("b", &instance), serde_json::to_string(o).unwrap()).wait().unwrap();
    let outside = root.join("escaped");
    let absolute = std::env::temp_dir().join(format!("mrm-crafted-{}", std::process::id()));
    let long = "a".repeat(300);
    let spec = |run_id: &str| joint_agent::agent::AgentSpec {
        run_id: run_id.into(),
        joint: 0,
        name: "j".into(),
        params: joint_agent::ControllerParams::profile(joint_agent::Profile::Paper1khzSafe, 1.2e-5, 100.0),
        variant: joint_agent::Variant::Full,
        control_period_s: 1e-3,
        wait: mrm_protocol::wait::WaitStrategy::Block,
        spin_us: 0,
        startup_timeout_s: 1.0,
        faults: vec![],
        timestamps: true,
        rt: Default::default(),
        controller_params: serde_json::Value::Null,
        protocol_fingerprint: String::new(),
        module_program: None,
        module_terms: vec![],
        module_slot: Default::default(),
        await_restore: false,
    };
    // Each welcome is refused, so the spawn that follows it finds no run: refused and reported.
    for (k, run_id) in [format!("../{}", outside.file_name().unwrap().to_string_lossy()), absolute.display().to_string(), long]
        .into_iter()
        .enumerate()
    {
        order(&Order::Welcome { run_id: run_id.clone() });
        std::thread::sleep(Duration::from_millis(200));
        order(&Order::Spawn {
            joint: 0,
            slot: mrm_protocol::ModuleSlot::A,
            token: 5 + k as u64,
            key: "0".repeat(64),
            spec: Box::new(spec(&run_id)),
            bare: true,
        });
        let refused = next_spawn_failure();
        assert!(refused.contains("not in a run"), "{run_id}: {refused}");
    }
    // A welcome into a run whose supervisor's liveliness token is not there is refused.
    order(&Order::Welcome { run_id: "okrun2".into() });
    std::thread::sleep(Duration::from_millis(200));
    order(&Order::Spawn {
        joint: 0,
        slot: mrm_protocol::ModuleSlot::A,
        token: 8,
        key: "0".repeat(64),
        spec: Box::new(spec("okrun2")),
        bare: true,
    });
    let refused = next_spawn_failure();
    assert!(refused.contains("not in a run"), "a welcome without its supervisor's token: {refused}");
    // Welcomed into a run with a supervisor token, a spawn for another run id is refused too.
    let _supervisor = rogue.liveliness().declare_token(supervisor_key("okrun1")).wait().unwrap();
    order(&Order::Welcome { run_id: "okrun1".into() });
    std::thread::sleep(Duration::from_millis(300));
    order(&Order::Spawn {
        joint: 0,
        slot: mrm_protocol::ModuleSlot::A,
        token: 9,
        key: "0".repeat(64),
        spec: Box::new(spec("../x")),
        bare: true,
    });
    let refused = next_spawn_failure();
    assert!(refused.contains("is for run ../x"), "{refused}");
    // A signal names its run: one for another run's agent is refused, the run's own is sent.
    order(&Order::Spawn {
        joint: 0,
        slot: mrm_protocol::ModuleSlot::A,
        token: 10,
        key: "0".repeat(64),
        spec: Box::new(spec("okrun1")),
        bare: true,
    });
    let pid = loop {
        match next_report() {
            Report::Spawned { pid, .. } => break pid,
            Report::SpawnFailed { error, .. } => panic!("{error}"),
            _ => {}
        }
    };
    let alive = || std::path::Path::new(&format!("/proc/{pid}")).exists();
    order(&Order::Signal {
        run_id: "okrun9".into(),
        joint: 0,
        slot: mrm_protocol::ModuleSlot::A,
        token: 10,
        signal: libc::SIGKILL,
    });
    std::thread::sleep(Duration::from_millis(300));
    assert!(alive(), "a signal for another run reached the agent");
    order(&Order::Signal {
        run_id: "okrun1".into(),
        joint: 0,
        slot: mrm_protocol::ModuleSlot::A,
        token: 10,
        signal: libc::SIGKILL,
    });
    let status = loop {
        if let Report::Exited { status, .. } = next_report() {
            break status;
        }
    };
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(std::process::ExitStatus::from_raw(status).signal(), Some(libc::SIGKILL), "the run's own signal");
    assert!(!outside.exists() && !absolute.exists(), "a path run id created a directory");
    let inside: Vec<String> =
        std::fs::read_dir(&work).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(inside.iter().all(|n| n == "okrun1"), "{inside:?}");
    use std::os::unix::fs::PermissionsExt;
    assert_eq!(std::fs::metadata(&work).unwrap().permissions().mode() & 0o777, 0o700, "the work directory is private");
}
