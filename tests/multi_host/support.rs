//! Helpers of `tests/multi_host.rs` and `tests/secure_hosts.rs`: host daemons, two network
//! namespaces joined by a veth pair, test certificates.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use crate::common::*;
#[allow(unused_imports)]
pub use mrm_protocol::events::{AgentSignal, RunEvent};

static N: AtomicU32 = AtomicU32::new(0);

pub fn unique() -> u32 {
    (std::process::id() % 5000) * 8 + N.fetch_add(1, Ordering::Relaxed) % 8
}

pub fn port() -> u16 {
    20000 + (unique() % 40000) as u16
}

pub fn ok(o: &std::process::Output) {
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
}

pub fn events(dir: &Path) -> Vec<RunEvent> {
    mrm_protocol::events::read_events(dir).into_iter().map(|r| r.event).collect()
}

pub fn has_event(dir: &Path, is: impl Fn(&RunEvent) -> bool) -> bool {
    events(dir).iter().any(is)
}

pub fn same_log(a: &Path, b: &Path) {
    for f in ["ticks.bin", "ticks.csv"] {
        let (x, y) = (std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
        assert!(x == y, "{f} of {} and {} differ ({} and {} bytes)", a.display(), b.display(), x.len(), y.len());
    }
}

/// A daemon `mrm host` (killed when dropped).
pub struct Daemon(pub Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub fn daemon(endpoint: &str, name: &str, work_dir: &str) -> Daemon {
    daemon_with(endpoint, name, work_dir, &[])
}

pub fn daemon_with(endpoint: &str, name: &str, work_dir: &str, extra: &[&str]) -> Daemon {
    let mut c = Command::new(mrm());
    c.args(["host", "--connect", endpoint, "--name", name, "--work-dir", work_dir]).args(extra);
    Daemon::spawn(c)
}

impl Daemon {
    /// Starts `command` (an `mrm host`, possibly inside a namespace) with no stdio.
    fn spawn(mut command: Command) -> Daemon {
        Daemon(command.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap())
    }
}

/// The pid of the remote agent of `joint` run by the daemon with work directory `work`.
pub fn remote_agent_pid(work: &str, joint: usize) -> Option<u32> {
    processes_mentioning(&format!("joint_{joint}.json"))
        .into_iter()
        .find(|p| std::fs::read(format!("/proc/{p}/cmdline")).is_ok_and(|c| String::from_utf8_lossy(&c).contains(work)))
}

/// Starts `run` (an `mrm run` command) with its stderr kept and waits up to `timeout` for
/// every process of it to be ready: the child and the run id.
pub fn start_run(run: &mut Command, out: &Path, timeout: Duration) -> (Child, String) {
    let child = run.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    assert!(wait_for_event(out, "all_ready", timeout), "the run started");
    (child, run_id(out))
}

pub fn local_reference(config: &str, extra: &[&str]) -> TempDir {
    let out = temp_dir("local");
    ok(&run_config(config, &out, extra));
    out
}

/// Two network namespaces `a` (supervisor, plant) and `b` (a host daemon), joined by a veth
/// pair with 10.213.x.1 and .2, and the certificates of `mrm certs` for them (the supervisor's
/// names 10.213.x.1; hosts b and c, whose daemons run in namespace b, each get theirs in their
/// own tmpfs). Removed when dropped.
pub struct Namespaces {
    pub a: String,
    pub b: String,
    pub veth_a: String,
    pub ip_a: String,
    /// `mrm certs` output: `supervisor/`, `b/` and `c/`.
    pub certs: std::path::PathBuf,
    /// Plain TCP with `--insecure` instead of mutual TLS.
    pub insecure: bool,
    /// Mutual TLS over zenoh's QUIC link (`quic/`) instead of its TLS link (`tls/`).
    pub quic: bool,
    /// A zenoh configuration file given to both sides beside the certificates (written into
    /// the certificates' directory, and into host b's, which b's daemon copies).
    pub zenoh_config: Option<&'static str>,
}

pub fn sh(args: &[&str]) -> bool {
    Command::new(args[0]).args(&args[1..]).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

impl Namespaces {
    pub fn create() -> Option<Namespaces> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 || !sh(&["ip", "-V"]) || !sh(&["unshare", "--version"]) {
            eprintln!("skipped: the namespace tests need root, ip and unshare");
            return None;
        }
        // Root without the capabilities (an unprivileged container) cannot make namespaces:
        // try once, and skip rather than fail.
        let probe = format!("mrm-probe-{}", unique());
        if !sh(&["ip", "netns", "add", &probe]) {
            eprintln!("skipped: network namespaces cannot be created here (no CAP_SYS_ADMIN / CAP_NET_ADMIN)");
            return None;
        }
        let _ = sh(&["ip", "netns", "del", &probe]);
        if !sh(&["unshare", "--mount", "true"]) {
            eprintln!("skipped: mount namespaces cannot be created here");
            return None;
        }
        let id = unique();
        let n = Namespaces {
            a: format!("mrm-a-{id}"),
            b: format!("mrm-b-{id}"),
            veth_a: format!("mrmva{id}"),
            ip_a: format!("10.213.{}.1", id % 250),
            certs: std::env::temp_dir().join(format!("mrm-ns-certs-{id}")),
            insecure: false,
            quic: false,
            zenoh_config: None,
        };
        let _ = std::fs::remove_dir_all(&n.certs);
        let o = Command::new(mrm())
            .args([
                "certs",
                "--out",
                n.certs.to_str().unwrap(),
                "--host",
                "b",
                "--host",
                "c",
                "--address",
                &n.ip_a,
                "--days",
                "1",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "mrm certs: {}", String::from_utf8_lossy(&o.stderr));
        let veth_b = format!("mrmvb{id}");
        let ip_b = format!("10.213.{}.2", id % 250);
        let steps: Vec<Vec<String>> = vec![
            vec!["ip", "netns", "add", &n.a],
            vec!["ip", "netns", "add", &n.b],
            vec!["ip", "link", "add", &n.veth_a, "type", "veth", "peer", "name", &veth_b],
            vec!["ip", "link", "set", &n.veth_a, "netns", &n.a],
            vec!["ip", "link", "set", &veth_b, "netns", &n.b],
            vec!["ip", "-n", &n.a, "addr", "add", &format!("{}/24", n.ip_a), "dev", &n.veth_a],
            vec!["ip", "-n", &n.b, "addr", "add", &format!("{ip_b}/24"), "dev", &veth_b],
            vec!["ip", "-n", &n.a, "link", "set", &n.veth_a, "up"],
            vec!["ip", "-n", &n.b, "link", "set", &veth_b, "up"],
            vec!["ip", "-n", &n.a, "link", "set", "lo", "up"],
            vec!["ip", "-n", &n.b, "link", "set", "lo", "up"],
        ]
        .into_iter()
        .map(|v| v.into_iter().map(String::from).collect())
        .collect();
        for s in &steps {
            let args: Vec<&str> = s.iter().map(String::as_str).collect();
            assert!(sh(&args), "{}", args.join(" "));
        }
        Some(n)
    }

    /// The supervisor's endpoint: mutual TLS over `tls/` or `quic/`, or plain TCP when
    /// `insecure`.
    pub fn endpoint(&self) -> String {
        let link = match (self.insecure, self.quic) {
            (true, _) => "tcp",
            (false, true) => "quic",
            (false, false) => "tls",
        };
        format!("{link}/{}:7447", self.ip_a)
    }

    /// What `mrm run` and `mrm host` need beside the endpoint: `--certs DIR`, or `--insecure`.
    /// What `mrm run` and `mrm host` need beside the endpoint: `--certs DIR` (and, with
    /// `zenoh_config`, DIR/zenoh-extra.json5 as `mrm host --zenoh-config` or `mrm run`'s
    /// `runtime.zenoh.config`), or `--insecure`.
    fn credentials(&self, dir: &str, host: bool) -> String {
        if self.insecure {
            return "--insecure".into();
        }
        match self.zenoh_config {
            None => format!("--certs {dir}"),
            Some(text) => {
                for d in [self.certs.clone(), self.certs.join("b"), self.certs.join("c")] {
                    std::fs::write(d.join("zenoh-extra.json5"), text).unwrap();
                }
                let file = format!("{dir}/zenoh-extra.json5");
                if host {
                    format!("--certs {dir} --zenoh-config {file}")
                } else {
                    format!("--certs {dir} --set runtime.zenoh.config={file}")
                }
            }
        }
    }

    /// Host b's daemon: [`Namespaces::daemon_in_b`] named `b`.
    pub fn daemon_b(&self, work_dir: &str) -> Daemon {
        self.daemon_in_b("b", work_dir)
    }

    /// A daemon named `name` (`b` or `c`) in namespace `b`, in its own mount namespace with
    /// empty tmpfs over /dev/shm and /tmp. The `mrm` under test may itself live under /tmp (a
    /// clone there): then it is copied into the new /tmp at the same path, so the daemon can
    /// start its agents from it.
    pub fn daemon_in_b(&self, name: &str, work_dir: &str) -> Daemon {
        let exe = mrm();
        // The host's identity is copied into its own /dev/shm, as onto another machine.
        let script = format!(
            "set -e; mount -t tmpfs tmpfs /dev/shm; cp -a {certs} /dev/shm/certs-{name}; \
             case {exe} in /tmp/*) cp {exe} /dev/shm/mrm; mount -t tmpfs tmpfs /tmp; \
               mkdir -p \"$(dirname {exe})\"; cp /dev/shm/mrm {exe}; rm /dev/shm/mrm;; \
             *) mount -t tmpfs tmpfs /tmp;; esac; \
             exec {exe} host --connect {} {} --name {name} --work-dir {work_dir}",
            self.endpoint(),
            self.credentials(&format!("/dev/shm/certs-{name}"), true),
            certs = self.certs.join(name).display(),
        );
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.b, "unshare", "--mount", "--propagation", "private", "sh", "-c", &script]);
        Daemon::spawn(c)
    }

    pub fn run_in_a(&self, config: &str, out: &Path, extra: &[&str]) -> Command {
        let cfg = repo().join("configs").join(config);
        let endpoint = self.endpoint();
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.a, mrm(), "run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"])
            .args(["--listen", &endpoint])
            .args(self.credentials(self.certs.to_str().unwrap(), false).split(' '))
            .args(extra)
            .stdin(Stdio::null());
        c
    }

    /// A realtime paper_2dof run of `duration_s` in namespace a with joint 1 on host b, 1 s
    /// after every process reported ready.
    pub fn realtime_run_with_remote_joint_1(&self, out: &Path, duration_s: &str) -> Child {
        let extra = ["--mode", "realtime", "--duration", duration_s, "--set", "joint[1].host=b"];
        let (run, _) = start_run(&mut self.run_in_a("paper_2dof.toml", out, &extra), out, Duration::from_secs(15));
        std::thread::sleep(Duration::from_millis(1000));
        run
    }

    pub fn link(&self, up: bool) {
        assert!(sh(&["ip", "-n", &self.a, "link", "set", &self.veth_a, if up { "up" } else { "down" }]));
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        sh(&["ip", "netns", "del", &self.a]);
        sh(&["ip", "netns", "del", &self.b]);
        let _ = std::fs::remove_dir_all(&self.certs);
    }
}

pub fn openssl(dir: &Path, args: &[&str]) {
    let o = Command::new("openssl").args(args).current_dir(dir).output().unwrap();
    assert!(o.status.success(), "openssl {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr));
}

/// A CA, a server certificate for `localhost` and a client certificate, signed by the CA.
pub fn certificates(dir: &Path) {
    openssl(
        dir,
        &[
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            "ca-key.pem",
            "-out",
            "ca.pem",
            "-days",
            "2",
            "-subj",
            "/CN=mrm-test-ca",
        ],
    );
    for (name, ext) in
        [("server", "subjectAltName=DNS:localhost\n"), ("client", "subjectAltName=DNS:b\nextendedKeyUsage=clientAuth\n")]
    {
        std::fs::write(dir.join(format!("{name}.ext")), ext).unwrap();
        openssl(
            dir,
            &[
                "req",
                "-newkey",
                "rsa:2048",
                "-nodes",
                "-keyout",
                &format!("{name}-key.pem"),
                "-out",
                &format!("{name}.csr"),
                "-subj",
                &format!("/CN={name}"),
            ],
        );
        openssl(
            dir,
            &[
                "x509",
                "-req",
                "-in",
                &format!("{name}.csr"),
                "-CA",
                "ca.pem",
                "-CAkey",
                "ca-key.pem",
                "-CAcreateserial",
                "-out",
                &format!("{name}.pem"),
                "-days",
                "2",
                "-extfile",
                &format!("{name}.ext"),
            ],
        );
    }
}
