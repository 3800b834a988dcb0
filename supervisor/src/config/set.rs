//! `--set KEY=VALUE`: change configuration values from the command line, for one run
//! (`mrm run CONFIG --set KEY=VALUE`) or a product of runs (`mrm sweep CONFIG --set KEY=V1,V2`).
//!
//! # Keys
//! A key is a dotted path into the configuration file: `run.duration_s`,
//! `collision.measured_fraction`, `joint.controller.profile`. A path through an array of tables
//! (`[[joint]]`, `[[collision]]`) without a selector sets the key in every element; `joint[1]`
//! selects the element of 0-based index 1, `joint[elbow_joint]` the joint named `elbow_joint`
//! (its `name` in the file, or the URDF's name of that joint). Missing tables on the way are
//! created, so any controller parameter of `docs/config.md` can be set
//! (`joint.controller.r_weight=100`).
//!
//! # Values
//! Each value is read as a TOML value (`0.7`, `true`, `[0.15, 0.15, 0.15, 1.5e-4]`,
//! `{ profile = "paper", variant = "full" }`); anything that is not TOML is a string (`paper`,
//! `paper_1khz_safe`). `mrm sweep` separates values by commas outside brackets, braces and
//! quotes, so one `--set` can list arrays and inline tables.

use std::path::Path;

/// Everything that can be wrong with a `--set`.
#[derive(Debug, thiserror::Error)]
pub enum SetError {
    /// `--set` is not `KEY=V1,V2,...`.
    #[error("--set {arg:?}: {message}")]
    BadSet {
        /// The argument.
        arg: String,
        /// What is wrong.
        message: String,
    },
    /// A key cannot be set in the configuration.
    #[error("--set {key}: {message}")]
    BadKey {
        /// The key path.
        key: String,
        /// What is wrong.
        message: String,
    },
}

/// A `--set` key path that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
enum BadKeyPath {
    #[error("bad selector in {0:?} (expected name[0] or name[NAME])")]
    Selector(String),
    #[error("bad key segment {0:?}")]
    Segment(String),
}

/// One `--set KEY=V1,V2,...` (`mrm run` takes exactly one value).
#[derive(Debug, Clone, PartialEq)]
pub struct SetAxis {
    /// The dotted key path as written.
    pub key: String,
    /// Its parsed segments.
    pub path: Vec<KeySegment>,
    /// The values, as written (for labels) and parsed.
    pub values: Vec<(String, toml::Value)>,
}

/// Which element of an array of tables a key segment selects.
#[derive(Debug, Clone, PartialEq)]
pub enum Selector {
    /// `name[i]`: 0-based index.
    Index(usize),
    /// `joint[NAME]`: the element whose `name` is NAME (for `joint`, also the URDF's names).
    Name(String),
}

/// One segment of a key path: a name and an optional selector.
#[derive(Debug, Clone, PartialEq)]
pub struct KeySegment {
    /// Table key.
    pub name: String,
    /// `name[i]` or `name[NAME]`.
    pub index: Option<Selector>,
}

fn split_top_level(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None::<char>);
    for c in s.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => {
                quote = None;
                cur.push(c)
            }
            (Some(_), c) => cur.push(c),
            (None, '"' | '\'') => {
                quote = Some(c);
                cur.push(c)
            }
            (None, '[' | '{') => {
                depth += 1;
                cur.push(c)
            }
            (None, ']' | '}') => {
                depth -= 1;
                cur.push(c)
            }
            (None, ',') if depth == 0 => out.push(std::mem::take(&mut cur)),
            (None, c) => cur.push(c),
        }
    }
    out.push(cur);
    out.into_iter().map(|v| v.trim().to_string()).collect()
}

/// A `--set` value as TOML (a string when it is not TOML).
pub fn parse_value(text: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {text}")) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(text.into())),
        Err(_) => toml::Value::String(text.trim_matches(|c| c == '"' || c == '\'').into()),
    }
}

fn is_name(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

fn parse_path(key: &str) -> Result<Vec<KeySegment>, BadKeyPath> {
    key.split('.')
        .map(|seg| {
            let (name, index) = match seg.split_once('[') {
                None => (seg, None),
                Some((name, rest)) => {
                    let inner = rest.strip_suffix(']').ok_or_else(|| BadKeyPath::Selector(seg.to_string()))?;
                    let sel = match inner.parse::<usize>() {
                        Ok(i) => Selector::Index(i),
                        Err(_) if is_name(inner) && !inner.starts_with(|c: char| c.is_ascii_digit() || c == '-') => {
                            Selector::Name(inner.to_string())
                        }
                        Err(_) => return Err(BadKeyPath::Selector(seg.to_string())),
                    };
                    (name, Some(sel))
                }
            };
            if !is_name(name) {
                return Err(BadKeyPath::Segment(seg.to_string()));
            }
            Ok(KeySegment { name: name.into(), index })
        })
        .collect()
}

impl SetAxis {
    /// Parses `KEY=V1,V2,...`.
    pub fn parse(arg: &str) -> Result<SetAxis, SetError> {
        let bad = |message: String| SetError::BadSet { arg: arg.into(), message };
        let (key, values) = arg.split_once('=').ok_or_else(|| bad("expected KEY=V1,V2,...".into()))?;
        let key = key.trim();
        let path = parse_path(key).map_err(|e| bad(e.to_string()))?;
        let values: Vec<(String, toml::Value)> =
            split_top_level(values).into_iter().map(|v| (v.clone(), parse_value(&v))).collect();
        if values.iter().any(|(v, _)| v.is_empty()) {
            return Err(bad("empty value".into()));
        }
        Ok(SetAxis { key: key.into(), path, values })
    }

    /// Parses `KEY=VALUE` (one value: the whole text after `=`, commas included).
    pub fn parse_single(arg: &str) -> Result<SetAxis, SetError> {
        let bad = |message: String| SetError::BadSet { arg: arg.into(), message };
        let (key, value) = arg.split_once('=').ok_or_else(|| bad("expected KEY=VALUE".into()))?;
        let key = key.trim();
        let value = value.trim();
        if value.is_empty() {
            return Err(bad("empty value".into()));
        }
        let path = parse_path(key).map_err(|e| bad(e.to_string()))?;
        Ok(SetAxis { key: key.into(), path, values: vec![(value.to_string(), parse_value(value))] })
    }
}

/// Sets `path` to `value` in `table`; arrays of tables without a selector: every element.
/// `joint_names` are the robot's joint names in chain order (for `joint[NAME]` when the file's
/// `[[joint]]` entries have no `name`, as URDF configurations may).
pub fn set_key(
    table: &mut toml::Table,
    path: &[KeySegment],
    value: &toml::Value,
    key: &str,
    joint_names: &[String],
) -> Result<(), SetError> {
    let bad = |message: String| SetError::BadKey { key: key.into(), message };
    let (seg, rest) = path.split_first().ok_or_else(|| bad("empty key".into()))?;
    if rest.is_empty() && seg.index.is_none() {
        table.insert(seg.name.clone(), value.clone());
        return Ok(());
    }
    let entry = table.entry(seg.name.clone()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
    match (entry, &seg.index) {
        (toml::Value::Array(items), index) => {
            let n = items.len();
            let position = match index {
                None => None,
                Some(Selector::Index(i)) if *i < n => Some(*i),
                Some(Selector::Index(i)) => return Err(bad(format!("{} has {n} entries, no [{i}]", seg.name))),
                Some(Selector::Name(want)) => {
                    let by_field = items.iter().position(|it| it.get("name").and_then(|v| v.as_str()) == Some(want.as_str()));
                    let by_robot = (seg.name == "joint").then(|| joint_names.iter().position(|j| j == want)).flatten();
                    match by_field.or(by_robot) {
                        Some(i) if i < n => Some(i),
                        _ => {
                            let mut known: Vec<String> = items
                                .iter()
                                .filter_map(|it| it.get("name").and_then(|v| v.as_str()).map(str::to_string))
                                .collect();
                            if seg.name == "joint" && known.is_empty() {
                                known = joint_names.to_vec();
                            }
                            return Err(bad(format!(
                                "no {} named `{want}` (names: {})",
                                seg.name,
                                if known.is_empty() { "none".to_string() } else { known.join(", ") }
                            )));
                        }
                    }
                }
            };
            let selected: Vec<&mut toml::Value> = match position {
                Some(i) => vec![&mut items[i]],
                None => items.iter_mut().collect(),
            };
            for item in selected {
                if rest.is_empty() {
                    *item = value.clone();
                } else if let toml::Value::Table(t) = item {
                    set_key(t, rest, value, key, joint_names)?;
                } else {
                    return Err(bad(format!("{} is an array of values, not of tables", seg.name)));
                }
            }
            Ok(())
        }
        (toml::Value::Table(t), None) => set_key(t, rest, value, key, joint_names),
        (toml::Value::Table(_), Some(_)) => Err(bad(format!("{} is a table, not an array of tables", seg.name))),
        (other, _) => Err(bad(format!("{} is a {}, not a table", seg.name, other.type_str()))),
    }
}

/// Makes a relative `robot.urdf` absolute (relative to `config`), so that the changed text
/// can live anywhere.
pub fn absolutize_urdf(table: &mut toml::Table, config: &Path) {
    if let Some(toml::Value::Table(robot)) = table.get_mut("robot")
        && let Some(toml::Value::String(urdf)) = robot.get_mut("urdf")
        && Path::new(urdf.as_str()).is_relative()
    {
        let base = config.parent().unwrap_or(Path::new("."));
        let joined = base.join(urdf.as_str());
        *urdf = std::fs::canonicalize(&joined).unwrap_or(joined).display().to_string();
    }
}

/// The configuration text of `config` with every `(axis, value index)` applied, and the
/// `robot.urdf` path made absolute. `joint_names` as for [`set_key`].
pub fn apply(text: &str, config: &Path, sets: &[(&SetAxis, usize)], joint_names: &[String]) -> Result<String, SetError> {
    let mut table: toml::Table =
        toml::from_str(text).map_err(|e| SetError::BadKey { key: "-".into(), message: format!("{}: {e}", config.display()) })?;
    absolutize_urdf(&mut table, config);
    for (axis, pick) in sets {
        set_key(&mut table, &axis.path, &axis.values[*pick].1, &axis.key, joint_names)?;
    }
    toml::to_string(&table).map_err(|e| SetError::BadKey { key: "-".into(), message: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_split_outside_brackets_braces_and_quotes() {
        let a = SetAxis::parse("joint.controller.eps_fv=[0.1, 0.1, 0.1, 1e-5],{x = 1, y = 2},\"a,b\",paper_nm,0.7").unwrap();
        let raw: Vec<&str> = a.values.iter().map(|(r, _)| r.as_str()).collect();
        assert_eq!(raw, ["[0.1, 0.1, 0.1, 1e-5]", "{x = 1, y = 2}", "\"a,b\"", "paper_nm", "0.7"]);
        assert!(matches!(a.values[0].1, toml::Value::Array(ref v) if v.len() == 4));
        assert!(matches!(a.values[1].1, toml::Value::Table(_)));
        assert_eq!(a.values[2].1, toml::Value::String("a,b".into()));
        assert_eq!(a.values[3].1, toml::Value::String("paper_nm".into()));
        assert_eq!(a.values[4].1, toml::Value::Float(0.7));
        // One value: commas belong to it.
        let one = SetAxis::parse_single("joint.controller.eps_fv=[0.1, 0.1, 0.1, 1e-5]").unwrap();
        assert_eq!(one.values.len(), 1);
    }

    #[test]
    fn a_key_without_index_sets_every_element_of_an_array_of_tables() {
        let mut t: toml::Table = toml::from_str("[[joint]]\nname = \"a\"\n[[joint]]\nname = \"b\"\n").unwrap();
        let all = SetAxis::parse("joint.controller.profile=paper").unwrap();
        set_key(&mut t, &all.path, &all.values[0].1, &all.key, &[]).unwrap();
        let one = SetAxis::parse("joint[1].controller.r_weight=5.0").unwrap();
        set_key(&mut t, &one.path, &one.values[0].1, &one.key, &[]).unwrap();
        let joints = t["joint"].as_array().unwrap();
        for j in joints {
            assert_eq!(j["controller"]["profile"].as_str(), Some("paper"));
        }
        assert!(joints[0]["controller"].get("r_weight").is_none());
        assert_eq!(joints[1]["controller"]["r_weight"].as_float(), Some(5.0));
        let out_of_range = SetAxis::parse("joint[2].name=x").unwrap();
        let e = set_key(&mut t, &out_of_range.path, &out_of_range.values[0].1, &out_of_range.key, &[]).unwrap_err();
        assert!(e.to_string().contains("has 2 entries, no [2]"), "{e}");
    }

    #[test]
    fn joints_are_selected_by_name_from_the_file_or_the_robot() {
        let mut t: toml::Table = toml::from_str("[[joint]]\nname = \"a\"\n[[joint]]\nname = \"b\"\n").unwrap();
        let b = SetAxis::parse_single("joint[b].controller.r_weight=7.0").unwrap();
        set_key(&mut t, &b.path, &b.values[0].1, &b.key, &[]).unwrap();
        assert_eq!(t["joint"][1]["controller"]["r_weight"].as_float(), Some(7.0));
        assert!(t["joint"][0].get("controller").is_none());
        // A URDF configuration whose [[joint]] entries carry no names: the robot's names.
        let mut u: toml::Table = toml::from_str("[[joint]]\nmodule = \"m\"\n[[joint]]\nmodule = \"m\"\n").unwrap();
        let names = ["shoulder".to_string(), "elbow".to_string()];
        let e = SetAxis::parse_single("joint[elbow].module=n").unwrap();
        set_key(&mut u, &e.path, &e.values[0].1, &e.key, &names).unwrap();
        assert_eq!(u["joint"][1]["module"].as_str(), Some("n"));
        let wrong = SetAxis::parse_single("joint[wrist].module=n").unwrap();
        let err = set_key(&mut u, &wrong.path, &wrong.values[0].1, &wrong.key, &names).unwrap_err().to_string();
        assert!(err.contains("no joint named `wrist`") && err.contains("shoulder, elbow"), "{err}");
    }

    #[test]
    fn malformed_sets_are_refused_with_the_argument() {
        for bad in ["joint.controller.profile", "joint..x=1", "joint[1x].a=1", "joint[].a=1", "a=1,,2", "=1"] {
            let e = SetAxis::parse(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }
}
