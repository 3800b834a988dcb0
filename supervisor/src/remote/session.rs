//! The zenoh sessions of a run: the supervisor's router listens on one endpoint
//! (`runtime.listen`); host daemons and remote agents are clients connecting to it.
//!
//! A user's zenoh configuration (`[runtime.zenoh] config`, `mrm host --zenoh-config`) is the
//! base: TLS and mTLS (`transport/link/tls/...`), access control, timeouts are kept as
//! written. On top of it mrm sets what it owns: `mode`, the endpoints, and no scouting
//! (multicast discovery would listen on UDP port 7446 of every interface, and gossip would
//! advertise other addresses): nothing listens beyond the configured endpoint.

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
}

/// The role of a session.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Role {
    /// The supervisor: a router listening on the endpoint.
    Listen,
    /// A host daemon or a remote agent: a client connecting to it.
    Connect,
}

/// The configuration of a session: the user's file (if any) with mrm's settings over it.
pub fn config(role: Role, endpoint: &str, user_file: Option<&Path>) -> Result<zenoh::Config, RemoteError> {
    let mut c = match user_file {
        Some(f) => {
            zenoh::Config::from_file(f).map_err(|e| RemoteError::Config { file: f.to_path_buf(), message: e.to_string() })?
        }
        None => zenoh::Config::default(),
    };
    if endpoint.contains('"') || !endpoint.contains('/') {
        return Err(RemoteError::Endpoint {
            endpoint: endpoint.into(),
            message: "expected a zenoh locator such as tcp/10.0.0.1:7447".into(),
        });
    }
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
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "scouting/gossip/enabled", "false")?;
    // zenoh accepts messages of up to 1 GiB by default, which every side would then parse:
    // nothing mrm sends is near this bound (a spawn order with its spec is a few kB).
    set(&mut c, "transport/link/rx/max_message_size", &MAX_MESSAGE_BYTES.to_string())?;
    Ok(c)
}

/// The largest zenoh message a session accepts, bytes.
pub const MAX_MESSAGE_BYTES: usize = 256 * 1024;

/// Opens a session of `role` on `endpoint`.
pub fn open(role: Role, endpoint: &str, user_file: Option<&Path>) -> Result<Session, RemoteError> {
    let c = config(role, endpoint, user_file)?;
    zenoh::open(c).wait().map_err(|e| RemoteError::Open { endpoint: endpoint.into(), message: e.to_string() })
}

/// A `RemoteError::Declare` for `what`.
pub fn declare_error(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> RemoteError {
    let what = what.into();
    move |e| RemoteError::Declare { what, message: e.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_user_file_keeps_its_settings_and_mrm_owns_mode_endpoints_and_scouting() {
        let dir = std::env::temp_dir().join(format!("mrm-zenoh-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("z.json5");
        std::fs::write(&f, r#"{ mode: "peer", listen: { endpoints: ["tcp/0.0.0.0:1"] }, transport: { unicast: { lowlatency: true, qos: { enabled: false } } } }"#).unwrap();
        let c = config(Role::Listen, "tcp/127.0.0.1:7447", Some(&f)).unwrap();
        let json = |k: &str| c.get_json(k).unwrap();
        assert_eq!(json("mode"), "\"router\"");
        assert_eq!(json("listen/endpoints"), r#"["tcp/127.0.0.1:7447"]"#);
        assert_eq!(json("scouting/multicast/enabled"), "false");
        assert_eq!(json("transport/link/rx/max_message_size"), MAX_MESSAGE_BYTES.to_string(), "bounded messages");
        assert_eq!(json("transport/unicast/lowlatency"), "true", "the user's own setting is kept");
        std::fs::write(&f, "{ mode: ").unwrap();
        let e = config(Role::Connect, "tcp/127.0.0.1:7447", Some(&f)).unwrap_err();
        assert!(e.to_string().starts_with(&format!("{}: invalid zenoh configuration", f.display())), "{e}");
        assert!(matches!(config(Role::Connect, "127.0.0.1:7447", None), Err(RemoteError::Endpoint { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
