//! The link between the supervisor and the hosts of remote joints, as runs record it.

use serde::{Deserialize, Serialize};

/// How the zenoh endpoint of a run with remote joints is protected (docs/multi-host.md,
/// "Secure by default").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LinkProtection {
    /// Mutual TLS with `mrm certs` certificates and the router's access control per run.
    MutualTls,
    /// TLS as the user's zenoh configuration sets it.
    UserTls,
    /// Plain transport on a loopback address: only this machine reaches it.
    Loopback,
    /// Plain transport that other machines reach, accepted with `--insecure`.
    Insecure,
}

impl LinkProtection {
    /// Whether a peer must prove who it is before it can send anything.
    pub fn authenticates(self) -> bool {
        matches!(self, LinkProtection::MutualTls | LinkProtection::UserTls)
    }
}
