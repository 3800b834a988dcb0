//! The record schema: the common fields of every joint record, and the terms each joint's
//! controller declares by name.
//!
//! A controller declares its terms once (their names, in order, and whether each is *held*);
//! every command then carries their values in that order ([`crate::JointCommand::terms`]), and
//! every record of the joint carries them after the common fields. The log header names them
//! ([`super::LogHeader::terms`]), so a reader needs nothing but the log to know the columns.
//!
//! In fallback a joint has no command of its tick: an *instantaneous* term (an error, a torque
//! component) is recorded as NaN, a *held* term (a learned weight, an integral) keeps the value
//! of the last command the plant applied, 0 before the first.

use serde::{Deserialize, Serialize};

use crate::MAX_TERMS;

/// One term a controller logs every tick.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TermDeclaration {
    /// Its column name in `ticks.csv` and the exports (letters, digits, `_`; unique per joint).
    pub name: String,
    /// Held through fallback (the last applied command's value) rather than NaN.
    #[serde(default)]
    pub held: bool,
}

impl TermDeclaration {
    /// An instantaneous term (NaN in fallback).
    pub fn instantaneous(name: &str) -> TermDeclaration {
        TermDeclaration { name: name.to_string(), held: false }
    }

    /// A held term (the last applied command's value in fallback).
    pub fn held(name: &str) -> TermDeclaration {
        TermDeclaration { name: name.to_string(), held: true }
    }
}

/// What is wrong with a controller's term declarations.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TermDeclarationError {
    /// More than [`MAX_TERMS`] terms.
    #[error("{count} terms declared; at most {MAX_TERMS} are logged per joint")]
    TooMany {
        /// How many were declared.
        count: usize,
    },
    /// Two terms with one name.
    #[error("the term name '{name}' is declared twice")]
    Duplicate {
        /// The name.
        name: String,
    },
    /// A name that is not a column name.
    #[error("the term name '{name}' is not a column name (letters, digits and '_', not starting with a digit)")]
    BadName {
        /// The name.
        name: String,
    },
    /// A name of a common column.
    #[error("the term name '{name}' is a common column of every record")]
    Reserved {
        /// The name.
        name: String,
    },
}

/// Checks a controller's declarations: at most [`MAX_TERMS`], unique column names, none of the
/// common columns.
pub fn check_declarations(terms: &[TermDeclaration]) -> Result<(), TermDeclarationError> {
    if terms.len() > MAX_TERMS {
        return Err(TermDeclarationError::TooMany { count: terms.len() });
    }
    for (k, t) in terms.iter().enumerate() {
        let n = &t.name;
        let good = !n.is_empty()
            && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !n.starts_with(|c: char| c.is_ascii_digit());
        if !good {
            return Err(TermDeclarationError::BadName { name: n.clone() });
        }
        if COMMON_COLUMNS.contains(&n.as_str()) || ["tick", "t", "joint", "joint_name", "status"].contains(&n.as_str()) {
            return Err(TermDeclarationError::Reserved { name: n.clone() });
        }
        if terms[..k].iter().any(|u| u.name == *n) {
            return Err(TermDeclarationError::Duplicate { name: n.clone() });
        }
    }
    Ok(())
}

/// The common fields of every joint record, in record order (before the terms).
pub const COMMON_COLUMNS: [&str; 12] = [
    "q",
    "qd",
    "qdd",
    "q_des",
    "qd_des",
    "tau_cmd",
    "tau_applied",
    "tau_s",
    "tau_s_true",
    "friction",
    "contact_torque",
    "encoder",
];

/// The bytes of a joint record with `terms` terms: 12 common `f64`, the terms, a `u32` status.
pub const fn joint_record_bytes(terms: usize) -> usize {
    8 * (COMMON_COLUMNS.len() + terms) + 4
}

/// The terms of a log whose header names none (`TickRecord v1`, before controllers declared
/// their terms): the paper's law's, which every joint ran then. Frozen with that format: the
/// law's current list (`joint_agent::controller::TERM_NAMES`, the same today) may change, this
/// one may not.
pub const V1_TERMS: [&str; 26] = [
    "e",
    "e_dot",
    "s",
    "u1",
    "u2f",
    "u2h",
    "u3",
    "probe",
    "p_hat",
    "s_dot",
    "hji_residual",
    "wc1",
    "wc2",
    "wc3",
    "wc4",
    "wc5",
    "wa1",
    "wa2",
    "wa3",
    "wa4",
    "wa5",
    "wp1",
    "wp2",
    "wp3",
    "wp4",
    "wp5",
];

/// The values of one joint's declared terms at one tick (fixed capacity, no allocation).
#[derive(Clone, Copy, Debug)]
pub struct TermValues {
    len: u8,
    values: [f64; MAX_TERMS],
}

impl Default for TermValues {
    fn default() -> Self {
        TermValues { len: 0, values: [0.0; MAX_TERMS] }
    }
}

impl PartialEq for TermValues {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl TermValues {
    /// `values` (at most [`MAX_TERMS`]; the rest is dropped).
    pub fn from_slice(values: &[f64]) -> TermValues {
        let mut t = TermValues::zeros(values.len());
        let n = t.len as usize;
        t.values[..n].copy_from_slice(&values[..n]);
        t
    }

    /// `len` zeros (at most [`MAX_TERMS`]).
    pub fn zeros(len: usize) -> TermValues {
        TermValues { len: len.min(MAX_TERMS) as u8, values: [0.0; MAX_TERMS] }
    }

    /// The values.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len as usize]
    }

    /// The values, to write.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.values[..self.len as usize]
    }

    /// Term `k`, or NaN when the joint has no such term.
    pub fn get(&self, k: usize) -> f64 {
        self.as_slice().get(k).copied().unwrap_or(f64::NAN)
    }

    /// Term `k` by its index in the schema, NaN when absent (`None`).
    pub fn at(&self, k: Option<usize>) -> f64 {
        k.map_or(f64::NAN, |k| self.get(k))
    }
}

/// The columns of a log: joint names and each joint's term names, from its header.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordSchema {
    /// Joint names, chain order.
    pub joints: Vec<String>,
    /// Per joint, its controller's term names in record order.
    pub terms: Vec<Vec<String>>,
    /// The term columns of `ticks.csv`: every joint's names, each once, in order of first
    /// appearance.
    pub term_columns: Vec<String>,
    /// Per joint, per term column: the joint's term index, if it has that term.
    column_terms: Vec<Vec<Option<usize>>>,
}

impl RecordSchema {
    /// The schema of `joints` with these term names per joint.
    pub fn new(joints: Vec<String>, terms: Vec<Vec<String>>) -> RecordSchema {
        let mut term_columns: Vec<String> = Vec::new();
        for names in &terms {
            for n in names {
                if !term_columns.contains(n) {
                    term_columns.push(n.clone());
                }
            }
        }
        let column_terms =
            terms.iter().map(|names| term_columns.iter().map(|c| names.iter().position(|n| n == c)).collect()).collect();
        RecordSchema { joints, terms, term_columns, column_terms }
    }

    /// The index of term `name` in joint `joint`'s records.
    pub fn term_index(&self, joint: usize, name: &str) -> Option<usize> {
        self.terms.get(joint)?.iter().position(|n| n == name)
    }

    /// Per joint, how many terms its records hold.
    pub fn term_counts(&self) -> Vec<usize> {
        self.terms.iter().map(Vec::len).collect()
    }

    /// The column names of `ticks.csv`.
    pub fn csv_header(&self) -> Vec<String> {
        let mut h: Vec<String> = ["tick", "t", "joint", "joint_name"].iter().map(|s| s.to_string()).collect();
        h.extend(COMMON_COLUMNS.iter().map(|s| s.to_string()));
        h.extend(self.term_columns.iter().cloned());
        h.push("status".into());
        h
    }

    /// Per term column of `ticks.csv`, joint `joint`'s term index (None: an empty cell).
    pub fn column_terms(&self, joint: usize) -> &[Option<usize>] {
        self.column_terms.get(joint).map(Vec::as_slice).unwrap_or(&[])
    }
}

/// Why a frame did not decode.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The frame is shorter or longer than its joints' records.
    #[error("a frame of {got} bytes where its records take {expected}")]
    Length {
        /// Its length.
        got: usize,
        /// What its records take.
        expected: usize,
    },
    /// The joint count is not the header's.
    #[error("{got} joints in a frame of a log of {expected}")]
    Joints {
        /// In the frame.
        got: u64,
        /// In the header.
        expected: usize,
    },
}

impl super::TickRecord {
    /// Appends the frame body (without its length): tick, time, joint count, then per joint the
    /// common fields, its terms and its status, little-endian.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.tick.to_le_bytes());
        out.extend_from_slice(&self.t.to_le_bytes());
        out.extend_from_slice(&(self.joints.len() as u64).to_le_bytes());
        for r in &self.joints {
            for v in r.common() {
                out.extend_from_slice(&v.to_le_bytes());
            }
            for v in r.terms.as_slice() {
                out.extend_from_slice(&v.to_le_bytes());
            }
            out.extend_from_slice(&r.status.to_le_bytes());
        }
    }

    /// The frame body, encoded.
    pub fn encode(&self) -> Vec<u8> {
        let mut out =
            Vec::with_capacity(24 + self.joints.iter().map(|r| joint_record_bytes(r.terms.len as usize)).sum::<usize>());
        self.encode_into(&mut out);
        out
    }

    /// Decodes a frame body whose joints hold `term_counts` terms each, into `self` (its joint
    /// vector reused).
    pub fn decode_from(&mut self, bytes: &[u8], term_counts: &[usize]) -> Result<(), FrameError> {
        let expected = 24 + term_counts.iter().map(|&n| joint_record_bytes(n)).sum::<usize>();
        if bytes.len() != expected {
            return Err(FrameError::Length { got: bytes.len(), expected });
        }
        let word = |at: usize| -> [u8; 8] { bytes[at..at + 8].try_into().expect("8 bytes") };
        self.tick = u64::from_le_bytes(word(0));
        self.t = f64::from_le_bytes(word(8));
        let n = u64::from_le_bytes(word(16));
        if n != term_counts.len() as u64 {
            return Err(FrameError::Joints { got: n, expected: term_counts.len() });
        }
        self.joints.resize(term_counts.len(), super::JointRecord::default());
        let mut at = 24;
        for (r, &count) in self.joints.iter_mut().zip(term_counts) {
            let mut common = [0.0; COMMON_COLUMNS.len()];
            for v in &mut common {
                *v = f64::from_le_bytes(word(at));
                at += 8;
            }
            r.set_common(common);
            r.terms = TermValues::zeros(count);
            for v in r.terms.as_mut_slice() {
                *v = f64::from_le_bytes(word(at));
                at += 8;
            }
            r.status = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"));
            at += 4;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn declarations_over_the_limit_duplicate_or_not_a_column_name_are_refused() {
        let many: Vec<TermDeclaration> = (0..=MAX_TERMS).map(|k| TermDeclaration::instantaneous(&format!("x{k}"))).collect();
        assert_eq!(check_declarations(&many), Err(TermDeclarationError::TooMany { count: MAX_TERMS + 1 }));
        assert!(check_declarations(&many[..MAX_TERMS]).is_ok());
        let dup = [TermDeclaration::instantaneous("e"), TermDeclaration::held("e")];
        assert_eq!(check_declarations(&dup), Err(TermDeclarationError::Duplicate { name: "e".into() }));
        for bad in ["", "a,b", "1x", "é"] {
            assert!(
                matches!(check_declarations(&[TermDeclaration::held(bad)]), Err(TermDeclarationError::BadName { .. })),
                "{bad}"
            );
        }
        for reserved in ["q", "tau_cmd", "status", "joint"] {
            assert!(matches!(check_declarations(&[TermDeclaration::held(reserved)]), Err(TermDeclarationError::Reserved { .. })));
        }
    }

    #[test]
    fn csv_columns_are_the_union_of_the_joints_terms_in_order_of_first_appearance() {
        let s = RecordSchema::new(
            vec!["a".into(), "b".into()],
            vec![vec!["e".into(), "u".into()], vec!["e".into(), "k".into(), "u".into()]],
        );
        assert_eq!(s.term_columns, ["e", "u", "k"]);
        assert_eq!(s.column_terms(0), [Some(0), Some(1), None]);
        assert_eq!(s.column_terms(1), [Some(0), Some(2), Some(1)]);
        assert_eq!(s.term_index(1, "k"), Some(1));
        assert_eq!(s.term_index(0, "k"), None);
    }
}
