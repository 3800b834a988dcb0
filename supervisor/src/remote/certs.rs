//! Certificates for runs across hosts: `mrm certs` writes a certificate authority and one
//! identity per side; `mrm run --certs DIR` and `mrm host --certs DIR/NAME` use them for
//! mutual TLS, and the supervisor's router lets each host's certificate reach its own keys only
//! ([`super::session`]; docs/multi-host.md, "Secure by default").
//!
//! # The directory `mrm certs --out DIR` writes
//!
//! | path | what | where it goes |
//! |---|---|---|
//! | `ca.pem` | the certificate authority of the installation | every side (a copy is in each identity directory) |
//! | `ca-key.pem` | its private key (mode 0600) | nowhere: it stays where certificates are made; `mrm certs --out DIR --host NEW` signs a new host with it |
//! | `supervisor/` | `ca.pem`, `cert.pem` (names every `--address`), `key.pem` (0600), `zenoh.json5` | the supervisor's machine: `mrm run --certs DIR` (or `DIR/supervisor`) |
//! | `NAME/` | the same for host NAME (the certificate's common name is NAME) | host NAME: `mrm host --certs DIR/NAME` |
//!
//! Each `zenoh.json5` holds the TLS settings `--certs` applies (and, the supervisor's, the
//! access control for the hosts certified so far, with every run and joint allowed): for
//! reading, and for zenoh's own tools. `mrm run --certs` builds a tighter access control per
//! run (each host reaches the keys of its own joints of this run only).
//!
//! Keys are ECDSA P-256; certificates are valid from the day before they are made for
//! `--days` days (default 365).

use std::path::{Path, PathBuf};

use rcgen::{BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose};

/// The identity directory of the supervisor under a `mrm certs` directory.
pub const SUPERVISOR_DIR: &str = "supervisor";

/// The common name of the supervisor's certificate.
pub const SUPERVISOR_NAME: &str = "mrm-supervisor";

/// Addresses the supervisor's certificate names when `mrm certs` is given none.
pub const DEFAULT_ADDRESSES: [&str; 3] = ["localhost", "127.0.0.1", "::1"];

/// Days a certificate is valid when `mrm certs` is given no `--days`.
pub const DEFAULT_DAYS: u32 = 365;

/// A failure to write or read certificates.
#[derive(Debug, thiserror::Error)]
pub enum CertsError {
    /// A file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// An identity exists already: certificates are never overwritten.
    #[error("{}: exists already (certificates are never overwritten: remove it to make a new one)", path.display())]
    Exists {
        /// The directory.
        path: PathBuf,
    },
    /// A host name that cannot name a certificate, a directory and a key expression.
    #[error("host name `{name}`: {why}")]
    BadName {
        /// The name.
        name: String,
        /// Why.
        why: String,
    },
    /// rcgen could not make a key or a certificate.
    #[error("cannot make {what}: {source}")]
    Generate {
        /// The key or certificate.
        what: String,
        /// rcgen's error.
        source: rcgen::Error,
    },
    /// A certificate or key of an identity directory is not what `mrm certs` writes.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// What `mrm certs` makes.
#[derive(Clone, Debug)]
pub struct CertsRequest {
    /// The directory (created; an existing one keeps its authority and gets new hosts).
    pub out: PathBuf,
    /// The hosts to certify.
    pub hosts: Vec<String>,
    /// The names and addresses the supervisor is reached at (`tls/ADDR:PORT`): DNS names or
    /// IP addresses. Used when the supervisor's identity is made (the first time).
    pub addresses: Vec<String>,
    /// Validity, days.
    pub days: u32,
}

/// What `mrm certs` wrote.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CertsWritten {
    /// Whether a new authority was made (else the directory's own signed the new identities).
    pub new_authority: bool,
    /// The identity directories made, the supervisor's first when it is new.
    pub identities: Vec<PathBuf>,
}

/// One side's identity: the files of `DIR/supervisor` or `DIR/NAME`.
#[derive(Clone, Debug, PartialEq)]
pub struct Identity {
    /// The directory.
    pub dir: PathBuf,
    /// The authority's certificate.
    pub ca: PathBuf,
    /// This side's certificate.
    pub cert: PathBuf,
    /// Its private key.
    pub key: PathBuf,
    /// The certificate's common name: a host's name, or [`SUPERVISOR_NAME`].
    pub name: String,
}

impl Identity {
    /// Reads the identity in `dir`; for the supervisor, `dir` may also be the whole `mrm
    /// certs` directory (its `supervisor/` is used).
    pub fn open(dir: &Path) -> Result<Identity, CertsError> {
        let dir = if dir.join(SUPERVISOR_DIR).join("cert.pem").is_file() { dir.join(SUPERVISOR_DIR) } else { dir.to_path_buf() };
        let (ca, cert, key) = (dir.join("ca.pem"), dir.join("cert.pem"), dir.join("key.pem"));
        for f in [&ca, &cert, &key] {
            if !f.is_file() {
                return Err(CertsError::Invalid {
                    path: f.clone(),
                    message: "missing: an identity directory holds ca.pem, cert.pem and key.pem (`mrm certs` writes them)".into(),
                });
            }
        }
        let mode = std::fs::metadata(&key).map_err(|source| CertsError::Io { path: key.clone(), source })?;
        use std::os::unix::fs::PermissionsExt;
        if mode.permissions().mode() & 0o077 != 0 {
            return Err(CertsError::Invalid {
                path: key.clone(),
                message: format!(
                    "the private key is readable by other users (mode {:03o}): `chmod 600` it",
                    mode.permissions().mode() & 0o777
                ),
            });
        }
        let name = common_name(&cert)?;
        Ok(Identity { dir, ca, cert, key, name })
    }

    /// Whether this is the supervisor's identity.
    pub fn is_supervisor(&self) -> bool {
        self.name == SUPERVISOR_NAME
    }

    /// [`Identity::open`], refusing the other side's identity: the supervisor's where a host's
    /// is needed, or a host's where the supervisor's is.
    pub fn open_as_supervisor(dir: &Path, supervisor: bool) -> Result<Identity, CertsError> {
        let identity = Identity::open(dir)?;
        if identity.is_supervisor() == supervisor {
            return Ok(identity);
        }
        let message = if supervisor {
            format!(
                "the identity of host `{}`, where the supervisor's is needed (the `mrm certs` directory or its supervisor/)",
                identity.name
            )
        } else {
            "the supervisor's identity, where a host's is needed (`mrm certs` DIR/NAME)".to_string()
        };
        Err(CertsError::Invalid { path: identity.cert, message })
    }
}

/// The common name of the certificate in `path`.
pub fn common_name(path: &Path) -> Result<String, CertsError> {
    let bytes = std::fs::read(path).map_err(|source| CertsError::Io { path: path.to_path_buf(), source })?;
    let invalid = |message: String| CertsError::Invalid { path: path.to_path_buf(), message };
    let (_, pem) = x509_parser::pem::parse_x509_pem(&bytes).map_err(|e| invalid(format!("not a PEM certificate: {e}")))?;
    let cert = pem.parse_x509().map_err(|e| invalid(format!("not an X.509 certificate: {e}")))?;
    let cn = cert.subject().iter_common_name().next().ok_or_else(|| invalid("the certificate has no common name".into()))?;
    cn.as_str().map(str::to_string).map_err(|e| invalid(format!("its common name is not text: {e}")))
}

/// Writes what `request` asks for.
pub fn write(request: &CertsRequest) -> Result<CertsWritten, CertsError> {
    for name in &request.hosts {
        check_host_name(name)?;
    }
    let out = &request.out;
    make_private_dir(out)?;
    let (ca_pem_path, ca_key_path) = (out.join("ca.pem"), out.join("ca-key.pem"));
    let mut written = CertsWritten::default();
    let (ca_pem, ca_key) = if ca_pem_path.is_file() {
        let ca_pem = read(&ca_pem_path)?;
        let key = KeyPair::from_pem(&read(&ca_key_path)?)
            .map_err(|e| CertsError::Invalid { path: ca_key_path.clone(), message: format!("not a private key: {e}") })?;
        (ca_pem, key)
    } else {
        let key = generate_key("the authority's key")?;
        let mut params = CertificateParams::default();
        params.distinguished_name.push(DnType::CommonName, "mrm certificate authority");
        params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        validity(&mut params, request.days);
        let cert = params.self_signed(&key).map_err(generate("the authority's certificate"))?;
        write_file(&ca_pem_path, cert.pem().as_bytes(), 0o644)?;
        write_file(&ca_key_path, key.serialize_pem().as_bytes(), 0o600)?;
        written.new_authority = true;
        (cert.pem(), key)
    };
    let issuer = Issuer::from_ca_cert_pem(&ca_pem, ca_key)
        .map_err(|e| CertsError::Invalid { path: ca_pem_path.clone(), message: format!("not a certificate: {e}") })?;
    let supervisor_dir = out.join(SUPERVISOR_DIR);
    if !supervisor_dir.exists() {
        let addresses: Vec<String> = if request.addresses.is_empty() {
            DEFAULT_ADDRESSES.iter().map(|a| a.to_string()).collect()
        } else {
            request.addresses.clone()
        };
        let mut params = CertificateParams::new(addresses).map_err(generate("the supervisor's certificate"))?;
        params.distinguished_name.push(DnType::CommonName, SUPERVISOR_NAME);
        params.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        write_identity(&supervisor_dir, params, &issuer, &ca_pem, request.days)?;
        written.identities.push(supervisor_dir);
    }
    for name in &request.hosts {
        let dir = out.join(name);
        if dir.exists() {
            return Err(CertsError::Exists { path: dir });
        }
        let mut params = CertificateParams::new(Vec::<String>::new()).map_err(generate("a host's certificate"))?;
        params.distinguished_name.push(DnType::CommonName, name.as_str());
        params.extended_key_usages = vec![ExtendedKeyUsagePurpose::ClientAuth];
        write_identity(&dir, params, &issuer, &ca_pem, request.days)?;
        written.identities.push(dir);
    }
    // The supervisor's zenoh file lists every host certified so far.
    let hosts = certified_hosts(out)?;
    let supervisor = Identity::open(&out.join(SUPERVISOR_DIR))?;
    let plan = super::session::AccessPlan::any_run(&hosts);
    write_file(&supervisor.dir.join("zenoh.json5"), super::session::zenoh_file_text(&supervisor, Some(&plan)).as_bytes(), 0o644)?;
    Ok(written)
}

/// The hosts with an identity directory under `out`, sorted.
pub fn certified_hosts(out: &Path) -> Result<Vec<String>, CertsError> {
    let entries = std::fs::read_dir(out).map_err(|source| CertsError::Io { path: out.to_path_buf(), source })?;
    let mut hosts: Vec<String> = entries
        .filter_map(Result::ok)
        .filter(|e| e.path().join("cert.pem").is_file())
        .filter_map(|e| e.file_name().to_str().map(str::to_string))
        .filter(|n| n != SUPERVISOR_DIR)
        .collect();
    hosts.sort();
    Ok(hosts)
}

fn check_host_name(name: &str) -> Result<(), CertsError> {
    let bad = |why: &str| Err(CertsError::BadName { name: name.into(), why: why.into() });
    if !super::valid_host_name(name) {
        return bad("use 1 to 64 of A-Z a-z 0-9 - _ . (not starting with `.`)");
    }
    if name == SUPERVISOR_DIR || name == SUPERVISOR_NAME {
        return bad("the supervisor's identity has this name");
    }
    Ok(())
}

fn write_identity(
    dir: &Path,
    mut params: CertificateParams,
    issuer: &Issuer<'_, KeyPair>,
    ca_pem: &str,
    days: u32,
) -> Result<(), CertsError> {
    validity(&mut params, days);
    params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    let key = generate_key("a key")?;
    let cert = params.signed_by(&key, issuer).map_err(generate("a certificate"))?;
    // Written into a temporary directory and renamed: an interrupted `mrm certs` leaves no
    // half identity behind.
    let partial = dir.with_extension("partial");
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(|source| CertsError::Io { path: partial.clone(), source })?;
    }
    make_private_dir(&partial)?;
    write_file(&partial.join("ca.pem"), ca_pem.as_bytes(), 0o644)?;
    write_file(&partial.join("cert.pem"), cert.pem().as_bytes(), 0o644)?;
    write_file(&partial.join("key.pem"), key.serialize_pem().as_bytes(), 0o600)?;
    std::fs::rename(&partial, dir).map_err(|source| CertsError::Io { path: dir.to_path_buf(), source })?;
    let identity = Identity::open(dir)?;
    if !identity.is_supervisor() {
        write_file(&dir.join("zenoh.json5"), super::session::zenoh_file_text(&identity, None).as_bytes(), 0o644)?;
    }
    Ok(())
}

fn validity(params: &mut CertificateParams, days: u32) {
    use chrono::Datelike;
    let day = |d: chrono::DateTime<chrono::Utc>| rcgen::date_time_ymd(d.year(), d.month() as u8, d.day() as u8);
    let now = chrono::Utc::now();
    params.not_before = day(now - chrono::Duration::days(1));
    params.not_after = day(now + chrono::Duration::days(i64::from(days.max(1))));
}

fn generate_key(what: &str) -> Result<KeyPair, CertsError> {
    KeyPair::generate_for(&rcgen::PKCS_ECDSA_P256_SHA256).map_err(generate(what))
}

fn generate(what: &str) -> impl FnOnce(rcgen::Error) -> CertsError + '_ {
    move |source| CertsError::Generate { what: what.into(), source }
}

fn read(path: &Path) -> Result<String, CertsError> {
    std::fs::read_to_string(path).map_err(|source| CertsError::Io { path: path.to_path_buf(), source })
}

fn make_private_dir(dir: &Path) -> Result<(), CertsError> {
    use std::os::unix::fs::DirBuilderExt;
    let io = |source| CertsError::Io { path: dir.to_path_buf(), source };
    if !dir.is_dir() {
        std::fs::DirBuilder::new().recursive(true).mode(0o700).create(dir).map_err(io)?;
    }
    Ok(())
}

/// Writes `bytes` to `path` with `mode`, through a temporary file renamed into place (a reader
/// never sees half a file).
fn write_file(path: &Path, bytes: &[u8], mode: u32) -> Result<(), CertsError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let io = |source| CertsError::Io { path: path.to_path_buf(), source };
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::OpenOptions::new().write(true).create(true).truncate(true).mode(mode).open(&tmp).map_err(io)?;
    f.write_all(bytes).and_then(|()| f.sync_all()).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mrm-certs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn an_installation_gets_an_authority_a_supervisor_and_named_hosts_and_a_later_host_the_same_authority() {
        let out = temp("install");
        let r = CertsRequest { out: out.clone(), hosts: vec!["arm-b".into()], addresses: vec![], days: 30 };
        let w = write(&r).unwrap();
        assert!(w.new_authority);
        assert_eq!(w.identities, vec![out.join(SUPERVISOR_DIR), out.join("arm-b")]);
        let host = Identity::open(&out.join("arm-b")).unwrap();
        assert_eq!(host.name, "arm-b");
        assert!(Identity::open(&out).unwrap().is_supervisor(), "the whole directory opens as the supervisor's");
        use std::os::unix::fs::PermissionsExt;
        for key in [out.join("ca-key.pem"), host.key.clone()] {
            assert_eq!(std::fs::metadata(&key).unwrap().permissions().mode() & 0o777, 0o600, "{}", key.display());
        }
        let ca = std::fs::read_to_string(out.join("ca.pem")).unwrap();
        let w = write(&CertsRequest { hosts: vec!["arm-c".into()], ..r.clone() }).unwrap();
        assert!(!w.new_authority);
        assert_eq!(w.identities, vec![out.join("arm-c")]);
        assert_eq!(std::fs::read_to_string(out.join("arm-c/ca.pem")).unwrap(), ca, "signed by the same authority");
        assert_eq!(certified_hosts(&out).unwrap(), vec!["arm-b".to_string(), "arm-c".to_string()]);
        let zenoh = std::fs::read_to_string(out.join("supervisor/zenoh.json5")).unwrap();
        assert!(zenoh.contains("\"arm-b\"") && zenoh.contains("\"arm-c\""), "{zenoh}");
        // Never overwritten.
        assert!(matches!(write(&r), Err(CertsError::Exists { .. })));
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn names_that_are_paths_or_the_supervisors_and_shared_keys_are_refused() {
        let out = temp("bad");
        for bad in ["..", ".hidden", "a/b", "supervisor", ""] {
            let r = CertsRequest { out: out.clone(), hosts: vec![bad.into()], addresses: vec![], days: 1 };
            assert!(matches!(write(&r), Err(CertsError::BadName { .. })), "{bad:?}");
        }
        write(&CertsRequest { out: out.clone(), hosts: vec!["h".into()], addresses: vec![], days: 1 }).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(out.join("h/key.pem"), std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = Identity::open(&out.join("h")).unwrap_err();
        assert!(e.to_string().contains("chmod 600"), "{e}");
        std::fs::remove_dir_all(&out).unwrap();
    }
}
