//! A joint's own reference trajectory `(x_d, xd_dot, xd_ddot)`.
//!
//! `[joint.reference]` keys (`kind` selects the form; angles rad, times s):
//! - `kind = "constant"`: `position_rad`;
//! - `kind = "cosine"`: `x_d = offset_rad + amplitude_rad (1 - cos(2 pi t / period_s))`
//!   (docs/paper.md §4: `q1d = 0.5 (1 - cos(pi t / 4))` is amplitude 0.5, period 8 s); starts at rest;
//! - `kind = "sine"`: `x_d = offset_rad + amplitude_rad sin(2 pi t / period_s + phase_rad)`;
//! - `kind = "min_jerk"`: rest-to-rest quintic from `from_rad` to `to_rad` over
//!   `[start_s, start_s + duration_s]`, constant outside.

use crate::InvalidParameter;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// The reference at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReferenceSample {
    /// x_d, rad.
    pub position_rad: f64,
    /// xd_dot, rad/s.
    pub velocity_rad_s: f64,
    /// xd_ddot, rad/s^2.
    pub acceleration_rad_s2: f64,
}

/// A reference trajectory; see the module documentation for the keys.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Reference {
    /// Hold a position.
    Constant {
        /// rad.
        position_rad: f64,
    },
    /// `offset + amplitude (1 - cos(2 pi t / period))`.
    Cosine {
        /// rad.
        #[serde(default)]
        offset_rad: f64,
        /// rad.
        amplitude_rad: f64,
        /// s.
        period_s: f64,
    },
    /// `offset + amplitude sin(2 pi t / period + phase)`.
    Sine {
        /// rad.
        #[serde(default)]
        offset_rad: f64,
        /// rad.
        amplitude_rad: f64,
        /// s.
        period_s: f64,
        /// rad.
        #[serde(default)]
        phase_rad: f64,
    },
    /// Rest-to-rest minimum-jerk (quintic) move.
    MinJerk {
        /// rad.
        from_rad: f64,
        /// rad.
        to_rad: f64,
        /// s.
        start_s: f64,
        /// s.
        duration_s: f64,
    },
}

impl Default for Reference {
    fn default() -> Self {
        Reference::Constant { position_rad: 0.0 }
    }
}

impl Reference {
    /// The reference at time `t` (s).
    pub fn sample(&self, t: f64) -> ReferenceSample {
        match *self {
            Reference::Constant { position_rad } => ReferenceSample { position_rad, ..Default::default() },
            Reference::Cosine { offset_rad, amplitude_rad, period_s } => {
                let w = TAU / period_s;
                let (s, c) = (w * t).sin_cos();
                ReferenceSample {
                    position_rad: offset_rad + amplitude_rad * (1.0 - c),
                    velocity_rad_s: amplitude_rad * w * s,
                    acceleration_rad_s2: amplitude_rad * w * w * c,
                }
            }
            Reference::Sine { offset_rad, amplitude_rad, period_s, phase_rad } => {
                let w = TAU / period_s;
                let (s, c) = (w * t + phase_rad).sin_cos();
                ReferenceSample {
                    position_rad: offset_rad + amplitude_rad * s,
                    velocity_rad_s: amplitude_rad * w * c,
                    acceleration_rad_s2: -amplitude_rad * w * w * s,
                }
            }
            Reference::MinJerk { from_rad, to_rad, start_s, duration_s } => {
                let tau = ((t - start_s) / duration_s).clamp(0.0, 1.0);
                let d = to_rad - from_rad;
                let inside = t > start_s && t < start_s + duration_s;
                let p = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
                let v = (30.0 * tau.powi(2) - 60.0 * tau.powi(3) + 30.0 * tau.powi(4)) / duration_s;
                let a = (60.0 * tau - 180.0 * tau.powi(2) + 120.0 * tau.powi(3)) / (duration_s * duration_s);
                ReferenceSample {
                    position_rad: from_rad + d * p,
                    velocity_rad_s: if inside { d * v } else { 0.0 },
                    acceleration_rad_s2: if inside { d * a } else { 0.0 },
                }
            }
        }
    }

    /// Checks the numbers; returns the offending key and why.
    /// The smallest and largest position the reference reaches, rad (over all time).
    pub fn position_range(&self) -> (f64, f64) {
        match *self {
            Reference::Constant { position_rad } => (position_rad, position_rad),
            Reference::Cosine { offset_rad, amplitude_rad, .. } => {
                (offset_rad + (2.0 * amplitude_rad).min(0.0), offset_rad + (2.0 * amplitude_rad).max(0.0))
            }
            Reference::Sine { offset_rad, amplitude_rad, .. } => {
                (offset_rad - amplitude_rad.abs(), offset_rad + amplitude_rad.abs())
            }
            // The minimum-jerk profile is monotone between its ends.
            Reference::MinJerk { from_rad, to_rad, .. } => (from_rad.min(to_rad), from_rad.max(to_rad)),
        }
    }

    /// The largest speed the reference reaches, rad/s.
    pub fn peak_speed_rad_s(&self) -> f64 {
        match *self {
            Reference::Constant { .. } => 0.0,
            Reference::Cosine { amplitude_rad, period_s, .. } | Reference::Sine { amplitude_rad, period_s, .. } => {
                amplitude_rad.abs() * TAU / period_s
            }
            Reference::MinJerk { from_rad, to_rad, duration_s, .. } => 1.875 * (to_rad - from_rad).abs() / duration_s,
        }
    }

    pub fn validate(&self) -> Result<(), InvalidParameter> {
        let finite = |k: &'static str, v: f64| {
            if v.is_finite() { Ok(()) } else { Err(InvalidParameter::new(k, format!("must be finite, got {v}"))) }
        };
        let positive = |k: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(InvalidParameter::new(k, format!("must be > 0, got {v}"))) }
        };
        match *self {
            Reference::Constant { position_rad } => finite("position_rad", position_rad),
            Reference::Cosine { offset_rad, amplitude_rad, period_s } => {
                finite("offset_rad", offset_rad)?;
                finite("amplitude_rad", amplitude_rad)?;
                positive("period_s", period_s)
            }
            Reference::Sine { offset_rad, amplitude_rad, period_s, phase_rad } => {
                finite("offset_rad", offset_rad)?;
                finite("amplitude_rad", amplitude_rad)?;
                finite("phase_rad", phase_rad)?;
                positive("period_s", period_s)
            }
            Reference::MinJerk { from_rad, to_rad, start_s, duration_s } => {
                finite("from_rad", from_rad)?;
                finite("to_rad", to_rad)?;
                finite("start_s", start_s)?;
                positive("duration_s", duration_s)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_and_peak_speed_bound_every_sample() {
        for r in [
            Reference::Cosine { offset_rad: 0.2, amplitude_rad: -0.3, period_s: 8.0 },
            Reference::Sine { offset_rad: -1.0, amplitude_rad: 0.4, period_s: 5.0, phase_rad: 0.7 },
            Reference::MinJerk { from_rad: 1.0, to_rad: -0.5, start_s: 1.0, duration_s: 2.0 },
            Reference::Constant { position_rad: 0.3 },
        ] {
            let (lo, hi) = r.position_range();
            let v = r.peak_speed_rad_s();
            let (mut seen_lo, mut seen_hi, mut seen_v) = (f64::INFINITY, f64::NEG_INFINITY, 0.0_f64);
            for k in 0..20_000 {
                let s = r.sample(k as f64 * 1e-3);
                seen_lo = seen_lo.min(s.position_rad);
                seen_hi = seen_hi.max(s.position_rad);
                seen_v = seen_v.max(s.velocity_rad_s.abs());
            }
            assert!(seen_lo >= lo - 1e-12 && seen_hi <= hi + 1e-12, "{r:?}: [{seen_lo}, {seen_hi}] in [{lo}, {hi}]");
            assert!((seen_lo - lo).abs() < 1e-6 && (seen_hi - hi).abs() < 1e-6, "{r:?}: the range is reached");
            assert!(seen_v <= v + 1e-12 && seen_v >= v * 0.999, "{r:?}: peak speed {seen_v} vs {v}");
        }
    }

    fn check_derivatives(r: Reference) {
        let h = 1e-5;
        for t in [0.3, 1.7, 4.2, 6.9] {
            let (a, b, c) = (r.sample(t - h), r.sample(t), r.sample(t + h));
            assert!(((c.position_rad - a.position_rad) / (2.0 * h) - b.velocity_rad_s).abs() < 1e-6, "{r:?} velocity at {t}");
            assert!(
                ((c.velocity_rad_s - a.velocity_rad_s) / (2.0 * h) - b.acceleration_rad_s2).abs() < 1e-5,
                "{r:?} accel at {t}"
            );
        }
    }

    #[test]
    fn derivatives_are_consistent() {
        check_derivatives(Reference::Cosine { offset_rad: 0.1, amplitude_rad: 0.5, period_s: 8.0 });
        check_derivatives(Reference::Sine { offset_rad: 0.0, amplitude_rad: 0.3, period_s: 3.0, phase_rad: 0.4 });
        check_derivatives(Reference::MinJerk { from_rad: -0.2, to_rad: 0.8, start_s: 1.0, duration_s: 7.0 });
    }

    #[test]
    fn paper_reference_starts_at_rest() {
        let r = Reference::Cosine { offset_rad: 0.0, amplitude_rad: 0.5, period_s: 8.0 };
        let s0 = r.sample(0.0);
        assert_eq!((s0.position_rad, s0.velocity_rad_s), (0.0, 0.0));
        assert!((r.sample(4.0).position_rad - 1.0).abs() < 1e-12);
    }
}
