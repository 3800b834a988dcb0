//! The docs say what the code does: every `mrm` invocation shown in README.md and docs/ parses
//! (clap accepts it; its `--fault` specs and `--set` keys too), every configuration key the docs
//! name exists in the configuration's schema, and no doc names a file outside the repository.

use std::path::{Path, PathBuf};

use clap::Parser;
use serde_json::Value;
use supervisor::cli::{Cli, Command};
use supervisor::config;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Every markdown file of the repository (README, CHANGELOG, docs/, examples' and fixtures'
/// READMEs, python/), with its text; build output, runs and hidden directories left out.
fn documents() -> Vec<(PathBuf, String)> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                if !name.starts_with('.') && !["target", "runs", "build", "node_modules"].contains(&name.as_str()) {
                    walk(&p, out);
                }
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(&repo(), &mut files);
    files.sort();
    files.into_iter().map(|f| (f.clone(), std::fs::read_to_string(&f).unwrap())).collect()
}

/// Splits a shell command line into words (single and double quotes, backslash escapes).
fn shell_words(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quote, mut escape, mut any) = (Vec::new(), String::new(), None, false, false);
    for c in line.chars() {
        if escape {
            cur.push(c);
            escape = false;
            continue;
        }
        match (quote, c) {
            (None, '\\') => escape = true,
            (None, '"' | '\'') => {
                quote = Some(c);
                any = true;
            }
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => cur.push(c),
            (None, c) if c.is_whitespace() => {
                if any || !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                    any = false;
                }
            }
            (None, c) => cur.push(c),
        }
    }
    if any || !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// The `mrm ...` commands of a document: `(line, is_invocation)`. Lines of shell code blocks
/// (```sh, or untagged; continuations joined; behind `ip netns exec NAME` or `sudo` too) are
/// invocations, parsed whole; inline code spans
/// starting with `mrm ` are mentions (`mrm run --in-process`, `mrm run CONFIG --fault SPEC`):
/// their subcommand and every flag they name must exist.
fn commands(text: &str) -> Vec<(String, bool)> {
    let strip = |l: &str| -> Option<String> {
        let mut l = l.trim().trim_start_matches("$ ").to_string();
        // Leading environment assignments (`FOO=bar mrm ...`).
        while let Some((first, rest)) = l.split_once(' ') {
            if first.contains('=') && !first.starts_with('-') && first.chars().next().is_some_and(|c| c.is_ascii_uppercase()) {
                l = rest.trim().to_string();
            } else {
                break;
            }
        }
        // Invocations run inside a network namespace or as root: `ip netns exec NAME mrm ...`,
        // `sudo mrm ...`.
        loop {
            if let Some(rest) = l.strip_prefix("ip netns exec ") {
                l = rest.split_once(' ').map(|(_, r)| r.trim().to_string()).unwrap_or_default();
            } else if let Some(rest) = l.strip_prefix("sudo ") {
                l = rest.trim().to_string();
            } else {
                break;
            }
        }
        for prefix in ["cargo run --release -p supervisor -- ", "./target/release/mrm ", "target/release/mrm "] {
            if let Some(r) = l.strip_prefix(prefix) {
                l = format!("mrm {r}");
            }
        }
        let l = l.split(" | ").next()?.split(" > ").next()?.trim_end_matches('&').trim().to_string();
        let l = match l.find(" #") {
            Some(i) => l[..i].trim().to_string(),
            None => l,
        };
        l.starts_with("mrm ").then_some(l)
    };
    let mut out = Vec::new();
    let mut block: Option<bool> = None; // Some(is shell)
    let mut pending = String::new();
    for line in text.lines() {
        if let Some(tag) = line.trim_start().strip_prefix("```") {
            block = match block {
                Some(_) => None,
                None => Some(matches!(tag.trim(), "" | "sh" | "bash" | "shell" | "console")),
            };
            continue;
        }
        match block {
            Some(true) => {
                let joined = format!("{pending}{}", line.trim());
                if let Some(head) = joined.strip_suffix('\\') {
                    pending = format!("{} ", head.trim_end());
                    continue;
                }
                pending.clear();
                out.extend(strip(&joined).map(|l| (l, true)));
            }
            Some(false) => {}
            None => {
                for span in line.split('`').skip(1).step_by(2) {
                    if span.starts_with("mrm ") {
                        out.extend(strip(span).map(|l| (l, false)));
                    }
                }
            }
        }
    }
    out
}

/// For a mention: the subcommand (and bench sub-subcommand) exists and so does every `--flag`.
fn mention_problem(words: &[String]) -> Option<String> {
    use clap::CommandFactory;
    let root = Cli::command();
    let mut cmd = &root;
    let mut rest = &words[1..];
    while let Some(w) = rest.first() {
        if w.starts_with('-') || w.chars().all(|c| !c.is_ascii_lowercase()) {
            break;
        }
        match cmd.find_subcommand(w) {
            Some(sub) => {
                cmd = sub;
                rest = &rest[1..];
            }
            None if cmd.get_subcommands().next().is_some() => return Some(format!("no subcommand `{w}`")),
            None => break,
        }
    }
    for w in rest {
        let Some(flag) = w.strip_prefix("--") else { continue };
        let flag = flag.split('=').next().unwrap_or(flag);
        if !cmd.get_arguments().any(|a| a.get_long() == Some(flag) || a.get_all_aliases().is_some_and(|al| al.contains(&flag))) {
            return Some(format!("`{}` has no flag --{flag}", cmd.get_name()));
        }
    }
    None
}

/// Resolves a dotted configuration key (`joint.controller.r_weight`, `joint[elbow].module`,
/// `runtime.rt.fifo_priority`) in the configuration's JSON Schema.
fn key_exists(schema: &Value, key: &str) -> bool {
    fn deref<'a>(root: &'a Value, v: &'a Value) -> &'a Value {
        match v.get("$ref").and_then(Value::as_str) {
            Some(r) => root.pointer(&r.trim_start_matches('#').replace("/definitions/", "/$defs/")).unwrap_or(v),
            None => v,
        }
    }
    fn candidates<'a>(root: &'a Value, v: &'a Value) -> Vec<&'a Value> {
        let v = deref(root, v);
        let mut out = vec![v];
        for k in ["anyOf", "oneOf", "allOf"] {
            if let Some(a) = v.get(k).and_then(Value::as_array) {
                for x in a {
                    out.extend(candidates(root, x));
                }
            }
        }
        if let Some(items) = v.get("items") {
            out.extend(candidates(root, items));
        }
        if let Some(ap) = v.get("additionalProperties").filter(|a| a.is_object()) {
            out.extend(candidates(root, ap));
        }
        out
    }
    fn walk(root: &Value, v: &Value, segments: &[&str]) -> bool {
        let Some((seg, rest)) = segments.split_first() else { return true };
        let name = seg.split('[').next().unwrap_or(seg);
        for c in candidates(root, v) {
            if let Some(p) = c.get("properties").and_then(|p| p.get(name))
                && walk(root, p, rest)
            {
                return true;
            }
            // A map (`[modules.NAME]`): any name.
            if c.get("additionalProperties").is_some_and(Value::is_object)
                && c.get("properties").is_none()
                && walk(root, &c["additionalProperties"], rest)
            {
                return true;
            }
        }
        false
    }
    let segments: Vec<&str> = key.split('.').collect();
    walk(schema, schema, &segments)
}

#[test]
fn invocations_behind_ip_netns_exec_and_sudo_are_checked() {
    let text =
        "```sh\nip netns exec mrm-a mrm run configs/three_dof.toml \\\n  --listen tcp/10.0.0.1:7447\nsudo mrm bench soak\n```\n";
    let found: Vec<String> = commands(text).into_iter().filter(|(_, invocation)| *invocation).map(|(l, _)| l).collect();
    assert_eq!(found, ["mrm run configs/three_dof.toml --listen tcp/10.0.0.1:7447", "mrm bench soak"]);
}

#[test]
fn every_mrm_invocation_in_the_docs_parses() {
    let mut checked = 0;
    let mut failures = Vec::new();
    let schema = config::json_schema();
    for (file, text) in documents() {
        for (line, invocation) in commands(&text) {
            let words = shell_words(&line);
            let name = file.strip_prefix(repo()).unwrap().display().to_string();
            if !invocation {
                if let Some(p) = mention_problem(&words) {
                    failures.push(format!("{name}: `{line}`: {p}"));
                }
                checked += 1;
                continue;
            }
            match Cli::try_parse_from(&words) {
                Err(e) => failures.push(format!("{name}: `{line}`: {}", e.to_string().lines().next().unwrap_or(""))),
                Ok(cli) => {
                    if let Command::Run { faults, sets, .. } = &cli.command {
                        for f in faults {
                            if let Err(e) = config::parse_fault_spec(f) {
                                failures.push(format!("{name}: `{line}`: {e}"));
                            }
                        }
                        for s in sets {
                            match config::set::SetAxis::parse_single(s) {
                                Err(e) => failures.push(format!("{name}: `{line}`: {e}")),
                                Ok(a) if !key_exists(&schema, &a.key) => {
                                    failures.push(format!("{name}: `{line}`: --set key `{}` is not in the schema", a.key))
                                }
                                Ok(_) => {}
                            }
                        }
                    }
                    if let Command::Sweep { sets, .. } = &cli.command {
                        for s in sets {
                            match config::set::SetAxis::parse(s) {
                                Err(e) => failures.push(format!("{name}: `{line}`: {e}")),
                                Ok(a) if !key_exists(&schema, &a.key) => {
                                    failures.push(format!("{name}: `{line}`: --set key `{}` is not in the schema", a.key))
                                }
                                Ok(_) => {}
                            }
                        }
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} invocations in the docs do not parse:\n{}", failures.len(), failures.join("\n"));
    assert!(checked >= 30, "only {checked} invocations found: the extraction is broken");
}

/// Dotted configuration keys in code spans of the docs (`runtime.rt.fifo_priority`,
/// `joint.controller.r_weight`) exist in the schema; so does every key of docs/config.md's
/// tables.
#[test]
fn every_config_key_the_docs_name_exists() {
    let schema = config::json_schema();
    let roots =
        ["run", "plant", "runtime", "supervision", "robot", "modules", "links", "joint", "collision", "obstacle", "fault"];
    let mut failures = Vec::new();
    let mut checked = 0;
    for (file, text) in documents() {
        let name = file.strip_prefix(repo()).unwrap().display().to_string();
        for span in text.split('`').skip(1).step_by(2) {
            let key = span.split(['=', ' ']).next().unwrap_or("");
            let root = key.split(['.', '[']).next().unwrap_or("");
            let dotted = key.contains('.') && key.chars().all(|c| c.is_ascii_alphanumeric() || "._[]".contains(c));
            let file_name =
                [".sh", ".py", ".toml", ".md", ".json", ".rs", ".png", ".csv", ".bin", ".log"].iter().any(|e| key.ends_with(e));
            if !dotted || file_name || !roots.contains(&root) || key.ends_with('.') || key.contains("..") {
                continue;
            }
            // `modules.NAME.x`, `links.NAME`: placeholders for names.
            let key = key.replace("NAME", "any");
            checked += 1;
            if !key_exists(&schema, &key) {
                failures.push(format!("{name}: `{span}`: `{key}` is not a configuration key"));
            }
        }
    }
    // docs/config.md: the first column of every table is a key (or `[table]`).
    let doc = std::fs::read_to_string(repo().join("docs/config.md")).unwrap();
    let mut flat = std::collections::BTreeSet::new();
    fn collect(v: &Value, out: &mut std::collections::BTreeSet<String>) {
        match v {
            Value::Object(map) => {
                if let Some(Value::Object(props)) = map.get("properties") {
                    out.extend(props.keys().cloned());
                }
                map.values().for_each(|x| collect(x, out));
            }
            Value::Array(a) => a.iter().for_each(|x| collect(x, out)),
            _ => {}
        }
    }
    collect(&schema, &mut flat);
    let mut in_key_table = false;
    for line in doc.lines() {
        if line.starts_with("| key ") {
            in_key_table = true;
            continue;
        }
        if !line.starts_with('|') {
            in_key_table = false;
            continue;
        }
        if !in_key_table || !line.starts_with("| `") {
            continue;
        }
        let cell = line.split('|').nth(1).unwrap_or("").trim();
        for span in cell.split('`').skip(1).step_by(2) {
            for word in span.split([',', ' ']).map(|w| w.trim().trim_matches(['[', ']'])) {
                for seg in word.split('.').filter(|s| !s.is_empty()) {
                    checked += 1;
                    if !flat.contains(seg) && seg != "NAME" && !seg.chars().all(|c| c.is_ascii_digit()) {
                        failures.push(format!("docs/config.md: table key `{span}`: `{seg}` is not a configuration key"));
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(checked > 100, "only {checked} keys checked");
}

/// The docs speak as the project, of the project: no first person, no sessions, workplaces or
/// issues of the people who wrote them, no "reference set we were given".
#[test]
fn the_docs_speak_as_the_project() {
    let first_person = regex_lite_words(&["I", "I've", "I'm", "I'd", "we", "We", "our", "Our", "ours", "myself", "ourselves"]);
    let phrases = [
        "this session",
        "the session's",
        "this workplace",
        "this machine kind",
        "the issue's",
        "the issue ",
        "shared reference set",
        "the project was given",
        "the text this project worked from",
    ];
    let mut failures = Vec::new();
    for (file, text) in documents() {
        let name = file.strip_prefix(repo()).unwrap().display().to_string();
        let mut in_code = false;
        for (n, line) in text.lines().enumerate() {
            if line.trim_start().starts_with("```") {
                in_code = !in_code;
                continue;
            }
            if in_code {
                continue;
            }
            // Code spans are quoted text, not the project's voice.
            let prose: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
            let words: Vec<&str> =
                prose.split(|c: char| !(c.is_alphanumeric() || "'_/".contains(c))).filter(|w| !w.is_empty()).collect();
            // `I` as a symbol (`Q = I`, `I = m l^2`) is math: the pronoun is followed by a word.
            let pronoun_i = words.windows(2).any(|w| w[0] == "I" && w[1].starts_with(|c: char| c.is_ascii_lowercase()))
                && !prose.contains("I = ");
            if let Some(w) = words.iter().find(|w| **w != "I" && first_person.contains(*w)).or(pronoun_i.then_some(&"I")) {
                failures.push(format!("{name}:{}: first person `{w}`: {line}", n + 1));
            }
            let lower = prose.to_lowercase();
            if let Some(p) = phrases.iter().find(|p| lower.contains(*p)) {
                failures.push(format!("{name}:{}: `{}`: {line}", n + 1, p.trim()));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A commit a doc cites (a word of 7 to 12 lowercase hex digits, with digits and letters)
/// exists in the repository's history.
#[test]
fn every_commit_the_docs_cite_exists() {
    let Ok(out) = std::process::Command::new("git").args(["-C", repo().to_str().unwrap(), "rev-list", "--all"]).output() else {
        eprintln!("skipped: git is not available");
        return;
    };
    if !out.status.success() {
        eprintln!("skipped: not a git checkout");
        return;
    }
    let shallow = std::process::Command::new("git")
        .args(["-C", repo().to_str().unwrap(), "rev-parse", "--is-shallow-repository"])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "true")
        .unwrap_or(true);
    if shallow {
        eprintln!("skipped: a shallow clone does not hold the history the docs cite");
        return;
    }
    let history = String::from_utf8_lossy(&out.stdout).into_owned();
    let mut failures = Vec::new();
    for (file, text) in documents() {
        let name = file.strip_prefix(repo()).unwrap().display().to_string();
        for (n, line) in text.lines().enumerate() {
            let words: Vec<&str> = line.split(|c: char| !c.is_ascii_alphanumeric()).filter(|w| !w.is_empty()).collect();
            for w in &words {
                let hexish = (7..=12).contains(&w.len())
                    && w.bytes().all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase())
                    && w.bytes().any(|b| b.is_ascii_digit())
                    && w.bytes().any(|b| b.is_ascii_alphabetic());
                if hexish && !history.lines().any(|c| c.starts_with(w)) {
                    failures.push(format!("{name}:{}: commit {w} is not in the history", n + 1));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn regex_lite_words(words: &[&'static str]) -> std::collections::BTreeSet<&'static str> {
    words.iter().copied().collect()
}

/// No doc names a file outside the repository, an issue, or a note that is not in it.
#[test]
fn the_docs_are_self_contained() {
    let mut failures = Vec::new();
    for (file, text) in documents() {
        let name = file.strip_prefix(repo()).unwrap().display().to_string();
        for (i, line) in text.lines().enumerate() {
            let lower = line.to_lowercase();
            for bad in ["../shared", "notes §", "notes a", "notes.md", "design guide", "issue #", "(issue ", "reference data"] {
                if lower.contains(bad) {
                    failures.push(format!("{name}:{}: mentions `{bad}`: {line}", i + 1));
                }
            }
            // Relative links and code-span paths to repository files must exist.
            for span in line.split('`').skip(1).step_by(2) {
                let looks_like_path = (span.starts_with("docs/")
                    || span.starts_with("configs/")
                    || span.starts_with("examples/")
                    || span.starts_with("plant-sim/")
                    || span.starts_with("joint-agent/")
                    || span.starts_with("supervisor/")
                    || span.starts_with("protocol/")
                    || span.starts_with("tests/"))
                    && !span.contains(' ')
                    && !span.contains('<')
                    && !span.contains('*');
                if looks_like_path {
                    let path = span.trim_end_matches([',', '.', ':', ')']);
                    let path = path.split(['#', '(']).next().unwrap_or(path);
                    if !repo().join(path).exists() {
                        failures.push(format!("{name}:{}: `{span}` does not exist in the repository", i + 1));
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Every table of docs/benchmarks.md marked `<!-- bench: NAME -->` is the one
/// `examples/bench/tables.py` renders from the JSON `mrm bench` wrote (docs/bench/): a table
/// edited by hand, or JSON replaced without `--fill`, fails here.
#[test]
fn the_benchmark_tables_are_rendered_from_the_committed_json() {
    let doc = std::fs::read_to_string(repo().join("docs/benchmarks.md")).unwrap();
    assert!(doc.matches("<!-- bench: ").count() >= 8, "docs/benchmarks.md lost its generated tables");
    let o = match std::process::Command::new("python3")
        .arg(repo().join("examples/bench/tables.py"))
        .arg("--check")
        .arg(repo().join("docs/benchmarks.md"))
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            assert!(std::env::var("MRM_REQUIRE_PYTHON").is_err(), "MRM_REQUIRE_PYTHON is set but python3 cannot run: {e}");
            eprintln!("skipped: python3 cannot run ({e})");
            return;
        }
    };
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
}
