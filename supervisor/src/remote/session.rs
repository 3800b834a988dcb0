//! The zenoh sessions of a run: the supervisor's router listens on one endpoint
//! (`runtime.listen`); host daemons and remote agents are clients connecting to it.
//!
//! What a session proves and trusts are its [`Credentials`]:
//! - `--certs DIR` (`[runtime.zenoh] certs`): an identity written by `mrm certs`
//!   ([`super::certs`]). The session speaks mutual TLS with it, and the supervisor's router
//!   adds an access control built from the run ([`AccessPlan`]): each host's certificate may
//!   publish only its own hello and reports, its liveliness token and the commands of its own
//!   joints, and may subscribe only to its own orders and its joints' measurements; nothing else
//!   reaches a remote peer, and no remote peer may publish an order or a measurement.
//! - a user's zenoh configuration (`[runtime.zenoh] config`, `--zenoh-config`) is the base:
//!   TLS and mTLS (`transport/link/tls/...`), access control, timeouts are kept as written.
//! - plain TCP is accepted on a loopback address only, or with `--insecure` (`[runtime.zenoh]
//!   insecure`), which is said at every run and recorded (docs/multi-host.md, "Secure by
//!   default").
//!
//! On top of them mrm sets what it owns: `mode`, the endpoints, and no scouting (multicast
//! discovery would listen on UDP port 7446 of every interface, and gossip would advertise other
//! addresses): nothing listens beyond the configured endpoint.

use std::path::{Path, PathBuf};

use zenoh::{Session, Wait};

/// A failure of the zenoh side of a run.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    /// The user's zenoh configuration file cannot be read or is not valid.
    #[error("{file}: invalid zenoh configuration: {message}")]
    Config {
        /// The file.
        file: PathBuf,
        /// zenoh's message.
        message: String,
    },
    /// An endpoint is not of the form `tcp/ADDR:PORT` (or another zenoh locator).
    #[error("endpoint `{endpoint}`: {message}")]
    Endpoint {
        /// The endpoint.
        endpoint: String,
        /// Why.
        message: String,
    },
    /// The session could not be opened (nothing to connect to, the address is taken...).
    #[error("zenoh session on {endpoint}: {message}")]
    Open {
        /// The endpoint.
        endpoint: String,
        /// zenoh's message.
        message: String,
    },
    /// A publisher, subscriber or token could not be declared.
    #[error("zenoh: cannot declare {what}: {message}")]
    Declare {
        /// What.
        what: String,
        /// zenoh's message.
        message: String,
    },
    /// A module program of the host's allow list could not be started or ended.
    #[error("{0}")]
    Module(String),
    /// The endpoint would let anyone who reaches it in: plain TCP on an address other hosts
    /// reach, without `--insecure`; or TLS without certificates.
    #[error("endpoint `{endpoint}`: {message}")]
    Unprotected {
        /// The endpoint.
        endpoint: String,
        /// Why, and what to do.
        message: String,
    },
    /// The certificates of `--certs` cannot be used.
    #[error(transparent)]
    Certs(#[from] super::certs::CertsError),
    /// A remote joint's spawn order (its whole agent spec) is larger than a zenoh message may
    /// be ([`MAX_MESSAGE_BYTES`]): its host would never receive it.
    #[error(
        "joint {joint}: its spawn order is {bytes} bytes, over the {limit} bytes a zenoh message to a host may carry \
         (the module's `params` are {params_bytes} bytes of it, its {faults} fault(s) the rest beside the controller's \
         settings): keep large data (trained weights, tables) in a file on the host and name the file in `params`"
    )]
    SpawnOrderTooLarge {
        /// The joint.
        joint: usize,
        /// The order's size, bytes.
        bytes: usize,
        /// [`MAX_MESSAGE_BYTES`].
        limit: usize,
        /// The size of its module's `params` as JSON, bytes.
        params_bytes: usize,
        /// The faults its spec carries.
        faults: usize,
    },
}

/// What a session proves and trusts.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Credentials {
    /// A zenoh configuration file of the user's (the base of the session's configuration).
    pub zenoh_config: Option<PathBuf>,
    /// An identity directory of `mrm certs` (the supervisor's: the whole directory or its
    /// `supervisor/`; a host's: `DIR/NAME`).
    pub certs: Option<PathBuf>,
    /// Accept plain TCP on an address other machines reach.
    pub insecure: bool,
}

/// How a session's endpoint is protected, as the run's `listening` event records it.
pub use mrm_protocol::events::LinkProtection as Protection;

/// How `endpoint` is protected with `credentials`, or why it may not be used.
pub fn protection(endpoint: &str, credentials: &Credentials) -> Result<Protection, RemoteError> {
    let refuse = |message: String| Err(RemoteError::Unprotected { endpoint: endpoint.into(), message });
    let Some((protocol, address)) = endpoint.split_once('/') else {
        return Err(RemoteError::Endpoint {
            endpoint: endpoint.into(),
            message: "expected a zenoh locator such as tls/10.0.0.1:7447".into(),
        });
    };
    let tls = matches!(protocol, "tls" | "quic");
    if credentials.certs.is_some() {
        if !tls {
            return refuse(format!("--certs gives mutual TLS, which needs a `tls/` (or `quic/`) endpoint: use tls/{address}"));
        }
        return Ok(Protection::MutualTls);
    }
    if tls {
        if credentials.zenoh_config.is_none() {
            return refuse(
                "TLS needs certificates: make them with `mrm certs --out DIR --host NAME` and pass `--certs DIR` \
                 (or give a zenoh configuration with `transport/link/tls`)"
                    .into(),
            );
        }
        return Ok(Protection::UserTls);
    }
    if is_loopback(address) {
        return Ok(Protection::Loopback);
    }
    if credentials.insecure {
        return Ok(Protection::Insecure);
    }
    refuse(format!(
        "plain {protocol} on an address other machines reach has no authentication: anyone who reaches the port \
         can pose as a host, read every order and steer the joints. Make certificates with `mrm certs --out DIR \
         --host NAME` and use `tls/{address}` with `--certs DIR` (docs/multi-host.md, \"Secure by default\"), or \
         pass `--insecure` to accept the risk"
    ))
}

/// Whether the address of a locator (`HOST:PORT`, `[V6]:PORT`, with `#...` options) is a
/// loopback address (`localhost`, 127.0.0.0/8, ::1).
fn is_loopback(address: &str) -> bool {
    let address = address.split(['#', '?']).next().unwrap_or_default();
    let host = match address.strip_prefix('[') {
        Some(rest) => rest.split(']').next().unwrap_or_default(),
        None => address.rsplit_once(':').map_or(address, |(h, _)| h),
    };
    host.eq_ignore_ascii_case("localhost") || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// The run whose access control the supervisor's router enforces: which host's certificate
/// may reach which keys.
#[derive(Clone, Debug, PartialEq)]
pub struct AccessPlan {
    /// The run (`None`: any run, as the `zenoh.json5` of `mrm certs` says).
    pub run_id: Option<String>,
    /// Each host and its joint modules (`None`: any joint's, in either slot).
    pub hosts: Vec<(String, Option<Vec<super::ModuleId>>)>,
}

impl AccessPlan {
    /// Every host of `hosts` on any run and joint.
    pub fn any_run(hosts: &[String]) -> AccessPlan {
        AccessPlan { run_id: None, hosts: hosts.iter().map(|h| (h.clone(), None)).collect() }
    }

    /// zenoh's `access_control` section: everything denied but what each host's keys need.
    pub fn access_control(&self) -> serde_json::Value {
        use serde_json::json;
        let run = self.run_id.as_deref().unwrap_or("*");
        let mut rules = Vec::new();
        let mut subjects = Vec::new();
        let mut policies = Vec::new();
        for (host, joints) in &self.hosts {
            let joint_keys = |leg: &str| -> Vec<String> {
                match joints {
                    Some(ms) => ms.iter().map(|m| format!("mrm/run/{run}/joint/{}/{leg}", m.chunk())).collect(),
                    None => vec![format!("mrm/run/{run}/joint/*/{leg}")],
                }
            };
            // What the host sends, and what it receives.
            let mut sends = vec![super::report_key(host), super::pong_key(host)];
            sends.extend(joint_keys("up"));
            let mut receives = vec![format!("mrm/host/{host}/order/*"), super::ping_key(host)];
            receives.extend(joint_keys("down"));
            let alive = vec![format!("mrm/host/{host}/alive/*")];
            let supervisor = vec!["mrm/run/*/supervisor".to_string()];
            let id = |what: &str| format!("{host}-{what}");
            let mut rule = |what: &str, flow: &str, messages: &[&str], keys: &[String]| {
                rules.push(json!({
                    "id": id(what), "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": keys,
                }));
                id(what)
            };
            let names = vec![
                rule("send", "ingress", &["put"], &sends),
                rule("alive", "ingress", &["liveliness_token"], &alive),
                rule("subscribe", "ingress", &["declare_subscriber"], &receives),
                rule("watch", "ingress", &["declare_liveliness_subscriber", "liveliness_query"], &supervisor),
                rule("receive", "egress", &["put"], &receives),
                rule("supervisor", "egress", &["liveliness_token", "reply"], &supervisor),
                rule("subscribers", "egress", &["declare_subscriber"], &sends),
                rule("watchers", "egress", &["declare_liveliness_subscriber"], &alive),
            ];
            subjects.push(json!({ "id": format!("host-{host}"), "cert_common_names": [host] }));
            policies.push(json!({ "rules": names, "subjects": [format!("host-{host}")] }));
        }
        json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        })
    }
}

/// The TLS settings of `identity` as zenoh's `transport/link/tls` section.
fn tls_section(identity: &super::certs::Identity) -> serde_json::Value {
    let side = if identity.is_supervisor() { "listen" } else { "connect" };
    let path = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf()).display().to_string();
    serde_json::json!({
        "root_ca_certificate": path(&identity.ca),
        format!("{side}_certificate"): path(&identity.cert),
        format!("{side}_private_key"): path(&identity.key),
        "enable_mtls": true,
        "verify_name_on_connect": true,
    })
}

/// A zenoh configuration file with what `--certs` applies for `identity` (and, for the
/// supervisor, `plan`'s access control), as `mrm certs` writes it beside the certificates.
pub fn zenoh_file_text(identity: &super::certs::Identity, plan: Option<&AccessPlan>) -> String {
    let mut c = serde_json::json!({ "transport": { "link": { "tls": tls_section(identity) } } });
    if let Some(plan) = plan {
        c["access_control"] = plan.access_control();
    }
    let body = serde_json::to_string_pretty(&c).expect("a JSON value serialises");
    let acl = if plan.is_some() {
        "// and an access control for the hosts certified so far (`mrm run --certs` builds a tighter one per run).\n"
    } else {
        ""
    };
    format!(
        "// Written by `mrm certs` for `{}`: the TLS settings `--certs` applies,\n{acl}\
         // for zenoh's own tools (`--zenoh-config`); the paths are those of the directory when it was written.\n{body}\n",
        identity.name
    )
}

/// The role of a session.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Role {
    /// The supervisor: a router listening on the endpoint.
    Listen,
    /// A host daemon or a remote agent: a client connecting to it.
    Connect,
}

/// The configuration of a session: the user's file (if any) with mrm's settings over it, the
/// certificates of `credentials` and, for the supervisor's router with certificates, `plan`'s
/// access control (without a plan, nothing remote is allowed).
pub fn config(
    role: Role,
    endpoint: &str,
    credentials: &Credentials,
    plan: Option<&AccessPlan>,
) -> Result<zenoh::Config, RemoteError> {
    if endpoint.contains('"') || !endpoint.contains('/') {
        return Err(RemoteError::Endpoint {
            endpoint: endpoint.into(),
            message: "expected a zenoh locator such as tls/10.0.0.1:7447".into(),
        });
    }
    protection(endpoint, credentials)?;
    let mut c = match &credentials.zenoh_config {
        Some(f) => zenoh::Config::from_file(f).map_err(|e| RemoteError::Config { file: f.clone(), message: e.to_string() })?,
        None => zenoh::Config::default(),
    };
    let set = |c: &mut zenoh::Config, key: &str, value: &str| {
        c.insert_json5(key, value)
            .map_err(|e| RemoteError::Endpoint { endpoint: endpoint.into(), message: format!("{key}: {e}") })
    };
    let list = format!("[\"{endpoint}\"]");
    match role {
        Role::Listen => {
            set(&mut c, "mode", "\"router\"")?;
            set(&mut c, "listen/endpoints", &list)?;
            set(&mut c, "connect/endpoints", "[]")?;
        }
        Role::Connect => {
            set(&mut c, "mode", "\"client\"")?;
            set(&mut c, "connect/endpoints", &list)?;
            set(&mut c, "listen/endpoints", "[]")?;
        }
    }
    if let Some(dir) = &credentials.certs {
        let identity = super::certs::Identity::open_as_supervisor(dir, role == Role::Listen)?;
        set(&mut c, "transport/link/tls", &tls_section(&identity).to_string())?;
        if role == Role::Listen {
            let plan = plan.cloned().unwrap_or(AccessPlan { run_id: None, hosts: Vec::new() });
            set(&mut c, "access_control", &plan.access_control().to_string())?;
        }
    }
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "scouting/gossip/enabled", "false")?;
    // zenoh accepts messages of up to 1 GiB by default, which every side would then parse.
    set(&mut c, "transport/link/rx/max_message_size", &MAX_MESSAGE_BYTES.to_string())?;
    Ok(c)
}

/// The largest zenoh message a session accepts, bytes. The largest message mrm sends is a
/// spawn order (the agent's whole spec): about 1.6 kB for the shipped configurations (the
/// test `every_shipped_configuration_spawns_within_a_quarter_of_the_message_bound` measures
/// them); a larger one is refused before the run starts ([`RemoteError::SpawnOrderTooLarge`],
/// [`check_spawn_order`]). Frames are at most 953 bytes.
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024;

/// The size of joint `joint`'s spawn order for `spec`, bytes (with the longest token and key).
pub fn spawn_order_bytes(joint: usize, spec: &joint_agent::agent::AgentSpec, bare: bool) -> usize {
    let order = super::Order::Spawn {
        joint,
        slot: spec.module_slot,
        token: u64::MAX,
        key: "f".repeat(64),
        spec: Box::new(spec.clone()),
        bare,
    };
    serde_json::to_vec(&order).map_or(usize::MAX, |v| v.len())
}

/// Refuses a spawn order that a host could not receive ([`MAX_MESSAGE_BYTES`]).
pub fn check_spawn_order(joint: usize, spec: &joint_agent::agent::AgentSpec, bare: bool) -> Result<usize, RemoteError> {
    let bytes = spawn_order_bytes(joint, spec, bare);
    if bytes <= MAX_MESSAGE_BYTES {
        return Ok(bytes);
    }
    Err(RemoteError::SpawnOrderTooLarge {
        joint,
        bytes,
        limit: MAX_MESSAGE_BYTES,
        params_bytes: serde_json::to_vec(&spec.controller_params).map_or(0, |v| v.len()),
        faults: spec.faults.len(),
    })
}

/// Opens a session of `role` on `endpoint` (`plan`: the router's access control with
/// certificates).
///
/// A listening session retries for up to [`LISTEN_RETRY`] while its port is still in use: a
/// closed session's QUIC endpoint keeps its UDP socket until its connections have drained, so a
/// second run in the same process (`mrm bench latency` runs several) would otherwise find the
/// port taken.
pub fn open(role: Role, endpoint: &str, credentials: &Credentials, plan: Option<&AccessPlan>) -> Result<Session, RemoteError> {
    let start = std::time::Instant::now();
    loop {
        let c = config(role, endpoint, credentials, plan)?;
        match zenoh::open(c).wait() {
            Ok(s) => return Ok(s),
            Err(e) => {
                let message = e.to_string();
                if role == Role::Listen && message.contains("Address already in use") && start.elapsed() < LISTEN_RETRY {
                    std::thread::sleep(std::time::Duration::from_millis(100));
                    continue;
                }
                return Err(RemoteError::Open { endpoint: endpoint.into(), message });
            }
        }
    }
}

/// How long a listening session waits for its port to be free (see [`open`]).
pub const LISTEN_RETRY: std::time::Duration = std::time::Duration::from_secs(10);

/// A `RemoteError::Declare` for `what`.
pub fn declare_error(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> RemoteError {
    let what = what.into();
    move |e| RemoteError::Declare { what, message: e.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every joint's spawn order of every shipped configuration (faults included), bytes.
    fn shipped_spawn_orders() -> Vec<(String, usize)> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let mut sizes = Vec::new();
        for e in std::fs::read_dir(&dir).unwrap().flatten().filter(|e| e.path().extension().is_some_and(|x| x == "toml")) {
            let loaded = crate::config::load(&e.path()).unwrap();
            let run = mrm_protocol::names::RunIdentity::unique();
            let specs = crate::run::specs(&loaded, &run, &std::env::temp_dir(), false);
            for (j, spec) in specs.agents.iter().enumerate() {
                sizes.push((format!("{} joint {j}", e.file_name().to_string_lossy()), spawn_order_bytes(j, spec, false)));
            }
        }
        sizes
    }

    #[test]
    fn every_shipped_configuration_spawns_within_a_quarter_of_the_message_bound() {
        let sizes = shipped_spawn_orders();
        assert!(sizes.len() >= 18, "{sizes:?}");
        let (min, max) = (sizes.iter().map(|s| s.1).min().unwrap(), sizes.iter().map(|s| s.1).max().unwrap());
        println!("spawn orders of the shipped configurations: {min} to {max} bytes (bound {MAX_MESSAGE_BYTES})");
        assert!(max < MAX_MESSAGE_BYTES / 4, "{sizes:?}");
    }

    #[test]
    fn a_spawn_order_over_the_message_bound_is_refused_with_what_makes_it_large() {
        let loaded = crate::config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/paper_2dof.toml")).unwrap();
        let run = mrm_protocol::names::RunIdentity::unique();
        let mut spec = crate::run::specs(&loaded, &run, &std::env::temp_dir(), false).agents[1].clone();
        assert!(check_spawn_order(1, &spec, false).is_ok());
        // Trained weights inlined in a module's `params`: 10 000 numbers.
        spec.controller_params = serde_json::json!({ "weights": vec![0.123_456_789_f64; 10_000] });
        let e = check_spawn_order(1, &spec, false).unwrap_err().to_string();
        assert!(e.starts_with("joint 1: its spawn order is 1"), "{e}");
        assert!(e.contains(&format!("over the {MAX_MESSAGE_BYTES} bytes")) && e.contains("`params` are 120013 bytes"), "{e}");
        assert!(e.contains("in a file on the host"), "{e}");
    }

    #[test]
    fn a_user_file_keeps_its_settings_and_mrm_owns_mode_endpoints_and_scouting() {
        let dir = std::env::temp_dir().join(format!("mrm-zenoh-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("z.json5");
        std::fs::write(&f, r#"{ mode: "peer", listen: { endpoints: ["tcp/0.0.0.0:1"] }, transport: { unicast: { lowlatency: true, qos: { enabled: false } } } }"#).unwrap();
        let user = Credentials { zenoh_config: Some(f.clone()), ..Credentials::default() };
        let c = config(Role::Listen, "tcp/127.0.0.1:7447", &user, None).unwrap();
        let json = |k: &str| c.get_json(k).unwrap();
        assert_eq!(json("mode"), "\"router\"");
        assert_eq!(json("listen/endpoints"), r#"["tcp/127.0.0.1:7447"]"#);
        assert_eq!(json("scouting/multicast/enabled"), "false");
        assert_eq!(json("transport/link/rx/max_message_size"), MAX_MESSAGE_BYTES.to_string(), "bounded messages");
        assert_eq!(json("transport/unicast/lowlatency"), "true", "the user's own setting is kept");
        std::fs::write(&f, "{ mode: ").unwrap();
        let e = config(Role::Connect, "tcp/127.0.0.1:7447", &user, None).unwrap_err();
        assert!(e.to_string().starts_with(&format!("{}: invalid zenoh configuration", f.display())), "{e}");
        let none = Credentials::default();
        assert!(matches!(config(Role::Connect, "127.0.0.1:7447", &none, None), Err(RemoteError::Endpoint { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn plain_tcp_is_refused_where_other_machines_reach_it_unless_the_risk_is_accepted() {
        let none = Credentials::default();
        for local in
            ["tcp/127.0.0.1:7447", "tcp/127.1.2.3:1", "tcp/localhost:7447", "tcp/[::1]:7447", "tcp/127.0.0.1:7447#iface=lo"]
        {
            assert_eq!(protection(local, &none).unwrap(), Protection::Loopback, "{local}");
        }
        for exposed in ["tcp/10.0.0.1:7447", "tcp/0.0.0.0:7447", "tcp/[::]:7447", "udp/192.168.1.2:7447", "tcp/arm.lab:7447"] {
            let e = protection(exposed, &none).unwrap_err();
            assert!(matches!(e, RemoteError::Unprotected { .. }), "{exposed}: {e}");
            assert!(e.to_string().contains("mrm certs") && e.to_string().contains("--insecure"), "{e}");
            let insecure = Credentials { insecure: true, ..Credentials::default() };
            assert_eq!(protection(exposed, &insecure).unwrap(), Protection::Insecure, "{exposed}");
            assert!(!Protection::Insecure.authenticates());
        }
        let certs = Credentials { certs: Some("c".into()), ..Credentials::default() };
        assert_eq!(protection("tls/10.0.0.1:7447", &certs).unwrap(), Protection::MutualTls);
        assert_eq!(protection("quic/10.0.0.1:7447", &certs).unwrap(), Protection::MutualTls);
        assert!(protection("quic/10.0.0.1:7447", &none).unwrap_err().to_string().contains("mrm certs"));
        assert!(protection("tcp/10.0.0.1:7447", &certs).unwrap_err().to_string().contains("use tls/10.0.0.1:7447"));
        assert!(protection("tls/10.0.0.1:7447", &none).unwrap_err().to_string().contains("mrm certs"));
        let user = Credentials { zenoh_config: Some("z.json5".into()), ..Credentials::default() };
        assert_eq!(protection("tls/10.0.0.1:7447", &user).unwrap(), Protection::UserTls);
        assert!(protection("tcp/10.0.0.1:7447", &user).is_err(), "a user file does not make plain TCP safe");
    }

    #[test]
    fn the_access_control_lets_each_host_reach_only_its_own_keys() {
        use super::super::ModuleId;
        let twin_of_0 = ModuleId { joint: 0, slot: mrm_protocol::ModuleSlot::B };
        let plan = AccessPlan {
            run_id: Some("r1".into()),
            hosts: vec![
                ("b".into(), Some(vec![ModuleId::a(1), ModuleId::a(2)])),
                ("c".into(), Some(vec![ModuleId::a(0), twin_of_0])),
            ],
        };
        let acl = plan.access_control();
        assert_eq!(acl["default_permission"], "deny");
        let rule = |id: &str| acl["rules"].as_array().unwrap().iter().find(|r| r["id"] == id).unwrap().clone();
        assert_eq!(
            rule("b-send")["key_exprs"],
            serde_json::json!(["mrm/host/b/report", "mrm/host/b/pong", "mrm/run/r1/joint/1/up", "mrm/run/r1/joint/2/up"])
        );
        assert_eq!(rule("b-send")["flows"], serde_json::json!(["ingress"]));
        // Orders and measurements only ever leave the router towards a host.
        for r in acl["rules"].as_array().unwrap() {
            let keys = r["key_exprs"].to_string();
            if r["flows"] == serde_json::json!(["ingress"]) && r["messages"].to_string().contains("\"put\"") {
                assert!(!keys.contains("/order/") && !keys.contains("/down"), "{r}");
            }
        }
        assert_eq!(
            rule("c-subscribe")["key_exprs"],
            serde_json::json!(["mrm/host/c/order/*", "mrm/host/c/ping", "mrm/run/r1/joint/0/down", "mrm/run/r1/joint/0b/down"])
        );
        assert_eq!(acl["subjects"][1], serde_json::json!({ "id": "host-c", "cert_common_names": ["c"] }));
        // zenoh takes it.
        let dir = std::env::temp_dir().join(format!("mrm-acl-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        super::super::certs::write(&super::super::certs::CertsRequest {
            out: dir.clone(),
            hosts: vec!["b".into(), "c".into()],
            addresses: vec![],
            days: 1,
        })
        .unwrap();
        let supervisor = Credentials { certs: Some(dir.clone()), ..Credentials::default() };
        let c = config(Role::Listen, "tls/localhost:7447", &supervisor, Some(&plan)).unwrap();
        assert_eq!(c.get_json("access_control/default_permission").unwrap(), "\"deny\"");
        assert_eq!(c.get_json("transport/link/tls/enable_mtls").unwrap(), "true");
        let host = Credentials { certs: Some(dir.join("b")), ..Credentials::default() };
        assert!(config(Role::Connect, "tls/localhost:7447", &host, None).is_ok());
        let e = config(Role::Listen, "tls/localhost:7447", &host, None).unwrap_err();
        assert!(e.to_string().contains("the supervisor's"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
