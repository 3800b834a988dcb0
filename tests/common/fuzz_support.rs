//! What the loader fuzzers (`plant-sim/tests/urdf_fuzz.rs`, `supervisor/tests/config_fuzz.rs`)
//! share: their proptest configuration and line-level mutations of a text file.

use proptest::prelude::*;
use proptest::test_runner::RngSeed;

/// PROPTEST_CASES overrides the case count, PROPTEST_RNG_SEED the seed (otherwise fixed, so
/// that CI is deterministic); failures are printed, not persisted.
pub fn config() -> ProptestConfig {
    let rng_seed = match std::env::var("PROPTEST_RNG_SEED") {
        Ok(_) => ProptestConfig::default().rng_seed,
        Err(_) => RngSeed::Fixed(20_261_213),
    };
    ProptestConfig { failure_persistence: None, rng_seed, ..ProptestConfig::default() }
}

/// Delete, duplicate or swap lines, or truncate the text.
#[derive(Debug, Clone)]
pub enum LineMutation {
    /// Delete line k (mod the line count).
    Delete(usize),
    /// Duplicate line k.
    Duplicate(usize),
    /// Swap two lines.
    Swap(usize, usize),
    /// Cut the text at this fraction of its length.
    Truncate(f64),
}

/// A random [`LineMutation`], deletions twice as likely as the others.
pub fn line_mutation() -> impl Strategy<Value = LineMutation> {
    prop_oneof![
        2 => any::<usize>().prop_map(LineMutation::Delete),
        1 => any::<usize>().prop_map(LineMutation::Duplicate),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| LineMutation::Swap(a, b)),
        1 => (0.0f64..1.0).prop_map(LineMutation::Truncate),
    ]
}

/// `text` with `m` applied (an empty text is returned as it is).
pub fn apply_line(text: &str, m: &LineMutation) -> String {
    let mut lines: Vec<&str> = text.lines().collect();
    if lines.is_empty() {
        return text.to_string();
    }
    let n = lines.len();
    match m {
        LineMutation::Delete(k) => {
            lines.remove(k % n);
        }
        LineMutation::Duplicate(k) => lines.insert(k % n, lines[k % n]),
        LineMutation::Swap(a, b) => lines.swap(a % n, b % n),
        LineMutation::Truncate(f) => {
            let mut cut = (text.len() as f64 * f) as usize;
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            return text[..cut].to_string();
        }
    }
    lines.join("\n")
}
