//! Joint torque sensors and encoders.
//!
//! ## Torque sensor (`[modules.NAME.torque_sensor]`)
//! The true signal is the torque transmitted from the gearbox output to the link (link side,
//! N m, from the dynamics). The reading at control tick k is
//!
//! `tau_s[k] = y(t_{k - d}) + bias + n[k]`,  `n[k] ~ N(0, noise_std^2)` (seeded),
//!
//! where `y` is the first-order low-pass `y' = 2 pi f_c (tau_true - y)`, integrated by the
//! plant's RK4 together with the rigid-body state, and `d` a delay in control samples. The
//! filter and the delay line start at the static value (the gravity load at `q0`).
//!
//! | key | default | unit |
//! |---|---|---|
//! | `cutoff_hz` | 200.0 | Hz (0 = no filter) |
//! | `delay_samples` | 1 | control periods |
//! | `noise_std_nm` | 0.02 | N m (link side) |
//! | `bias_nm` | 0.05 | N m (link side) |
//!
//! ## Encoder (`[modules.NAME.encoder]`)
//! The position reading is quantised: `q_meas = round(q / delta) delta`, `delta = 2 pi / N`.
//! The module either provides its velocity (`velocity = "ideal"`: the true joint velocity, as
//! from a high-resolution motor encoder) or not (`velocity = "none"`: the measurement carries
//! NaN and the joint agent estimates it from encoder differences).
//!
//! | key | default | unit |
//! |---|---|---|
//! | `counts_per_rev` | 0 | counts (0 = ideal, unquantised) |
//! | `velocity` | `"ideal"` | `ideal` or `none` |

use mrm_protocol::InvalidParameter;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Parameters of a joint torque sensor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueSensorParams {
    /// First-order low-pass cutoff, Hz; 0 disables the filter.
    pub cutoff_hz: f64,
    /// Transport delay in control samples.
    pub delay_samples: u32,
    /// Standard deviation of the additive Gaussian noise, N m.
    pub noise_std_nm: f64,
    /// Constant bias, N m.
    pub bias_nm: f64,
}

impl Default for TorqueSensorParams {
    fn default() -> Self {
        TorqueSensorParams { cutoff_hz: 200.0, delay_samples: 1, noise_std_nm: 0.02, bias_nm: 0.05 }
    }
}

impl TorqueSensorParams {
    /// An ideal sensor: no filter, no delay, no noise, no bias.
    pub const IDEAL: TorqueSensorParams =
        TorqueSensorParams { cutoff_hz: 0.0, delay_samples: 0, noise_std_nm: 0.0, bias_nm: 0.0 };

    /// Checks the parameters; returns the offending key and why.
    pub fn validate(&self) -> Result<(), InvalidParameter> {
        if !self.cutoff_hz.is_finite() || self.cutoff_hz < 0.0 {
            return Err(InvalidParameter::new(
                "cutoff_hz",
                format!("must be a finite number >= 0 (0 = no filter), got {}", self.cutoff_hz),
            ));
        }
        if !self.noise_std_nm.is_finite() || self.noise_std_nm < 0.0 {
            return Err(InvalidParameter::new(
                "noise_std_nm",
                format!("must be a finite number >= 0, got {}", self.noise_std_nm),
            ));
        }
        if !self.bias_nm.is_finite() {
            return Err(InvalidParameter::new("bias_nm", format!("must be finite, got {}", self.bias_nm)));
        }
        if self.delay_samples > 1000 {
            return Err(InvalidParameter::new(
                "delay_samples",
                format!("{} samples is more than the supported 1000", self.delay_samples),
            ));
        }
        Ok(())
    }

    /// Filter rate `2 pi f_c` (1/s), or `None` without a filter.
    pub fn filter_rate(&self) -> Option<f64> {
        (self.cutoff_hz > 0.0).then_some(std::f64::consts::TAU * self.cutoff_hz)
    }
}

/// The sampling part of a torque sensor: delay line, bias and noise. The filter state lives in
/// the plant's integrator.
#[derive(Clone, Debug)]
pub struct TorqueSensor {
    params: TorqueSensorParams,
    /// Ring buffer of the last `delay + 1` filtered samples.
    ring: Vec<f64>,
    head: usize,
    rng: ChaCha8Rng,
}

impl TorqueSensor {
    /// A sensor whose delay line starts at `initial_nm`.
    pub fn new(params: TorqueSensorParams, initial_nm: f64, rng: ChaCha8Rng) -> TorqueSensor {
        TorqueSensor { params, ring: vec![initial_nm; params.delay_samples as usize + 1], head: 0, rng }
    }

    /// The parameters.
    pub fn params(&self) -> &TorqueSensorParams {
        &self.params
    }

    /// Takes the filtered value at this tick and returns the reading (delayed, biased, noisy).
    pub fn sample(&mut self, filtered_nm: f64) -> f64 {
        let len = self.ring.len();
        self.ring[self.head] = filtered_nm;
        self.head = (self.head + 1) % len;
        // After the write, `head` points at the oldest sample: d ticks old.
        let delayed = self.ring[self.head % len];
        let noise = if self.params.noise_std_nm > 0.0 {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            z * self.params.noise_std_nm
        } else {
            0.0
        };
        delayed + self.params.bias_nm + noise
    }

    /// Draws and discards one noise sample (keeps RNG streams aligned when a tick is skipped).
    pub fn burn(&mut self) {
        let _: f64 = self.rng.random();
    }
}

/// Whether a module reports its joint velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum VelocityOutput {
    /// The true joint velocity.
    #[default]
    Ideal,
    /// No velocity: the measurement carries NaN and the agent estimates it.
    None,
}

/// Parameters of a joint position encoder.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderParams {
    /// Counts per joint revolution; 0 means an ideal (unquantised) reading.
    pub counts_per_rev: u64,
    /// Whether the module reports its joint velocity.
    pub velocity: VelocityOutput,
}

impl EncoderParams {
    /// Quantum of the position reading, rad (0 for an ideal encoder).
    pub fn resolution_rad(&self) -> f64 {
        if self.counts_per_rev == 0 { 0.0 } else { std::f64::consts::TAU / self.counts_per_rev as f64 }
    }

    /// The reading of a joint at `q` rad.
    #[inline]
    pub fn position_rad(&self, q: f64) -> f64 {
        if self.counts_per_rev == 0 {
            q
        } else {
            let delta = self.resolution_rad();
            (q / delta).round() * delta
        }
    }

    /// The velocity field of a measurement: the true velocity or NaN.
    #[inline]
    pub fn velocity_rad_s(&self, qd: f64) -> f64 {
        match self.velocity {
            VelocityOutput::Ideal => qd,
            VelocityOutput::None => f64::NAN,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn delay_line_delays_by_the_configured_number_of_samples() {
        let p = TorqueSensorParams { delay_samples: 2, noise_std_nm: 0.0, bias_nm: 0.0, ..Default::default() };
        let mut s = TorqueSensor::new(p, 7.0, ChaCha8Rng::seed_from_u64(1));
        let out: Vec<f64> = (0..5).map(|k| s.sample(k as f64)).collect();
        assert_eq!(out, vec![7.0, 7.0, 0.0, 1.0, 2.0]);
        let mut none = TorqueSensor::new(TorqueSensorParams::IDEAL, 0.0, ChaCha8Rng::seed_from_u64(1));
        assert_eq!(none.sample(3.5), 3.5);
    }

    #[test]
    fn noise_has_the_configured_spread_and_bias_shifts_the_mean() {
        let p = TorqueSensorParams { delay_samples: 0, noise_std_nm: 0.1, bias_nm: 0.5, ..Default::default() };
        let mut s = TorqueSensor::new(p, 0.0, ChaCha8Rng::seed_from_u64(3));
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| s.sample(1.0)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!((mean - 1.5).abs() < 0.005, "mean {mean}");
        assert!((var.sqrt() - 0.1).abs() < 0.003, "std {}", var.sqrt());
    }

    #[test]
    fn encoder_quantises_to_the_nearest_count() {
        let e = EncoderParams { counts_per_rev: 1 << 18, velocity: VelocityOutput::None };
        let d = e.resolution_rad();
        for q in [0.0, 0.123456, -1.7, 3.0] {
            let r = e.position_rad(q);
            assert!((r - q).abs() <= 0.5 * d + 1e-15);
            assert!(((r / d) - (r / d).round()).abs() < 1e-6);
        }
        assert!(e.velocity_rad_s(1.0).is_nan());
        assert_eq!(EncoderParams::default().position_rad(0.123456789), 0.123456789);
    }
}
