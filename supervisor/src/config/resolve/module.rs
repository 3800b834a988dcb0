//! `[joint.controller] command`: a joint-module program instead of the built-in controller.
//!
//! The command is resolved against the config file's directory (a program path with a `/`, and
//! each argument that names an existing file there) or `PATH` (a bare program name), checked
//! to be an executable file, and asked for its declaration (`mrm_protocol::module`): the terms
//! it logs and the protocol build it speaks. Every failure names the joint, the key and the
//! file; nothing is left running (the declaring process is waited for, or killed after
//! [`DECLARE_TIMEOUT`]).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use mrm_protocol::module::{DECLARE_ENV, ModuleDeclaration, PARAMS_ENV};
use mrm_protocol::record::check_declarations;

use super::Ctx;
use crate::config::{ConfigError, ModuleProgram};

/// How long a program may take to declare itself.
pub const DECLARE_TIMEOUT: Duration = Duration::from_secs(20);

impl Ctx<'_> {
    /// Joint `i`'s module program, if its controller names one.
    pub(super) fn module_program(&self, i: usize, joint_name: &str) -> Result<Option<ModuleProgram>, ConfigError> {
        let j = &self.config.joints[i];
        let key = format!("joint[{i}].controller.command");
        if j.controller.program.is_some() || j.controller.terms.is_some() {
            return self.host_program(i, joint_name).map(Some);
        }
        let Some(command) = &j.controller.command else {
            if j.controller.params.is_some() {
                return Err(self.at(
                    &format!("joint[{i}].controller.params"),
                    "`params` is handed to a module program: it needs `command` beside it (the built-in controller's parameters are keys of [joint.controller] themselves)",
                ));
            }
            return Ok(None);
        };
        if let Some(host) = &j.host {
            return Err(self.at(
                &key,
                format!(
                    "joint '{joint_name}' runs on host '{host}', whose daemon never runs a command sent over the network: \
                     name an entry of its allow list instead (`program = \"NAME\"` with `terms = [...]`; the host's operator \
                     starts it with `mrm host --allow NAME=COMMAND`)"
                ),
            ));
        }
        if command.first().is_none_or(|p| p.is_empty()) {
            return Err(self.at(&key, "must name a program: command = [\"program\", \"arg\", ...]"));
        }
        let base = self.path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let base = std::fs::canonicalize(base).unwrap_or_else(|_| base.to_path_buf());
        let words: Vec<&str> = command.iter().map(String::as_str).collect();
        let argv = resolve_argv(&words, &base).map_err(|why| self.at(&key, format!("joint '{joint_name}': {why}")))?;
        let params = serde_json::Value::Object(j.controller.params.clone().unwrap_or_default());
        let declaration =
            declare(&argv, &params).map_err(|why| self.at(&key, format!("joint '{joint_name}': `{}`: {why}", argv.join(" "))))?;
        if declaration.protocol_fingerprint != ModuleDeclaration::this_fingerprint() {
            return Err(self.at(
                &key,
                format!(
                    "joint '{joint_name}': `{}` speaks protocol {} ({}) and this mrm speaks {}: rebuild or reinstall it from the same mrm sources (Python: pip install ./python)",
                    argv.join(" "),
                    declaration.protocol_fingerprint,
                    if declaration.build.is_empty() { "unnamed build" } else { declaration.build.as_str() },
                    ModuleDeclaration::this_fingerprint()
                ),
            ));
        }
        check_declarations(&declaration.terms)
            .map_err(|e| self.at(&key, format!("joint '{joint_name}': `{}` declares its terms wrongly: {e}", argv.join(" "))))?;
        Ok(Some(ModuleProgram { argv, params, declaration, host_entry: None }))
    }

    /// Joint `i`'s `program` (an entry of its host's allow list) with the terms the config
    /// lists for it: the host runs it and checks its declaration against them.
    fn host_program(&self, i: usize, joint_name: &str) -> Result<ModuleProgram, ConfigError> {
        let j = &self.config.joints[i];
        let key = |k: &str| format!("joint[{i}].controller.{k}");
        let Some(entry) = &j.controller.program else {
            return Err(self.at(
                &key("terms"),
                "`terms` goes with `program` (an entry of a host's allow list); a `command` declares its own terms",
            ));
        };
        if j.host.is_none() {
            return Err(self.at(
                &key("program"),
                format!("joint '{joint_name}': `program` names an entry of a remote host's allow list and needs `host`; on this machine name the program itself with `command = [...]`"),
            ));
        }
        if j.controller.command.is_some() {
            return Err(self.at(&key("program"), "`program` and `command` exclude each other"));
        }
        if entry.is_empty() || !entry.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            return Err(self.at(&key("program"), format!("`{entry}` is not an entry name (letters, digits, `_`, `-`)")));
        }
        let Some(terms) = &j.controller.terms else {
            return Err(self.at(&key("program"), format!("joint '{joint_name}': list the terms `{entry}` logs (`terms = [\"e\", ...]`, `[]` for none): the host checks its declaration against them")));
        };
        let terms: Vec<_> = terms.iter().map(joint_agent::params::TermSpec::declaration).collect();
        check_declarations(&terms).map_err(|e| self.at(&key("terms"), e.to_string()))?;
        let params = serde_json::Value::Object(j.controller.params.clone().unwrap_or_default());
        let declaration = ModuleDeclaration {
            protocol_fingerprint: ModuleDeclaration::this_fingerprint(),
            terms,
            build: format!("entry `{entry}` of host '{}'", j.host.as_deref().unwrap_or_default()),
            checkpoint: false,
        };
        Ok(ModuleProgram { argv: Vec::new(), params, declaration, host_entry: Some(entry.clone()) })
    }
}

/// The argv of `command` as a host's allow list gives it (`mrm host --allow NAME=COMMAND`):
/// split on whitespace, the program and each argument naming an existing file made absolute
/// against `base`, the program checked to be executable.
pub fn allow_list_command(command: &str, base: &Path) -> Result<Vec<String>, String> {
    let words: Vec<&str> = command.split_whitespace().collect();
    if words.is_empty() {
        return Err("names no program".into());
    }
    resolve_argv(&words, base)
}

/// `words` (a program and its arguments) as they are run: the program found
/// ([`find_program`]), each argument that names an existing file under `base` made absolute.
fn resolve_argv(words: &[&str], base: &Path) -> Result<Vec<String>, String> {
    let exe = find_program(words[0], base)?;
    let mut argv = vec![exe.to_string_lossy().into_owned()];
    for a in &words[1..] {
        let candidate = base.join(a);
        argv.push(if !a.starts_with('-') && candidate.is_file() {
            candidate.to_string_lossy().into_owned()
        } else {
            a.to_string()
        });
    }
    Ok(argv)
}

/// Asks `argv` for its declaration with `params` and checks it against this build and the
/// `expected` terms (what a host does before it runs an entry of its allow list).
pub fn declared_as(
    argv: &[String],
    params: &serde_json::Value,
    expected: &[mrm_protocol::record::TermDeclaration],
) -> Result<(), String> {
    let d = declare(argv, params)?;
    if d.protocol_fingerprint != ModuleDeclaration::this_fingerprint() {
        return Err(format!(
            "speaks protocol {} where this host speaks {}",
            d.protocol_fingerprint,
            ModuleDeclaration::this_fingerprint()
        ));
    }
    if d.terms != expected {
        let names = |t: &[mrm_protocol::record::TermDeclaration]| t.iter().map(|t| t.name.clone()).collect::<Vec<_>>().join(", ");
        return Err(format!("declares the terms [{}] where the configuration lists [{}]", names(&d.terms), names(expected)));
    }
    Ok(())
}

/// The executable `program` names: a path (with a `/`) relative to `base`, else the first
/// match in `PATH`.
fn find_program(program: &str, base: &Path) -> Result<PathBuf, String> {
    if program.contains('/') {
        let path = base.join(program);
        return if executable(&path) {
            Ok(std::fs::canonicalize(&path).unwrap_or(path))
        } else if path.exists() {
            Err(format!(
                "{} is not an executable file (chmod +x, or name its interpreter first: [\"python3\", \"{program}\"])",
                path.display()
            ))
        } else {
            Err(format!("{} does not exist (a program path is relative to the config file's directory)", path.display()))
        };
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .map(|d| d.join(program))
        .find(|p| executable(p))
        .ok_or_else(|| format!("no program `{program}` in PATH"))
}

fn executable(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// A hint for a known failure in the program's error output.
fn hint(stderr: &str) -> String {
    if stderr.contains("No module named 'mrm_agent'") || stderr.contains("No module named \"mrm_agent\"") {
        "\n  hint: the Python package `mrm_agent` is not installed for this interpreter: pip install ./python (from the mrm repository)".into()
    } else if stderr.contains("No module named 'iceoryx2'") {
        "\n  hint: the iceoryx2 Python bindings are missing: pip install ./python installs them".into()
    } else {
        String::new()
    }
}

/// Runs `argv` in declaration mode and reads its declaration (the last line of its output).
fn declare(argv: &[String], params: &serde_json::Value) -> Result<ModuleDeclaration, String> {
    let mut child = Command::new(&argv[0])
        .args(&argv[1..])
        .env(DECLARE_ENV, "1")
        .env(PARAMS_ENV, params.to_string())
        .env_remove(mrm_protocol::module::SPEC_ENV)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start: {e}"))?;
    let mut stdout = child.stdout.take().expect("piped");
    let mut stderr = child.stderr.take().expect("piped");
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let deadline = Instant::now() + DECLARE_TIMEOUT;
    let status = loop {
        if let Some(s) = child.try_wait().map_err(|e| format!("cannot wait for it: {e}"))? {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!(
                "did not declare itself within {} s (asked with {DECLARE_ENV}=1, it must print its declaration and exit)",
                DECLARE_TIMEOUT.as_secs()
            ));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let out = out.join().unwrap_or_default();
    let err = err.join().unwrap_or_default();
    let tail = |s: &str| {
        let lines: Vec<&str> = s.lines().filter(|l| !l.trim().is_empty()).collect();
        lines[lines.len().saturating_sub(12)..].join("\n    ")
    };
    if !status.success() {
        return Err(format!(
            "exited with {} when asked to declare itself:\n    {}",
            crate::run::spawn::describe(status),
            tail(&err)
        ) + &hint(&err));
    }
    let Some(line) = out.lines().rev().find(|l| !l.trim().is_empty()) else {
        return Err(format!(
            "printed no declaration (is it a joint module? Rust: joint_agent::agent::serve, Python: mrm_agent.serve){}",
            if err.trim().is_empty() { String::new() } else { format!(":\n    {}", tail(&err)) }
        ));
    };
    serde_json::from_str(line).map_err(|e| format!("printed `{line}`, which is not a module declaration: {e}"))
}
