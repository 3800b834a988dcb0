//! Joint velocity from encoder positions, for modules that do not report velocity.
//!
//! `v_raw[k] = (q[k] - q[k-1]) / T`, then a first-order low-pass
//! `v[k] = v[k-1] + a (v_raw[k] - v[k-1])`, `a = 1 - exp(-2 pi f_c T)`, started at rest
//! (`v[0] = 0`). The filter delays the estimate by about `1 / (2 pi f_c)` (1.6 ms at 100 Hz) and
//! attenuates the quantisation noise `delta / T` of a backward difference.

use serde::{Deserialize, Serialize};

/// The estimator's state (part of the controller checkpoint).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VelocityEstimator {
    /// Last encoder position, rad.
    pub previous_position_rad: f64,
    /// Filtered velocity, rad/s.
    pub velocity_rad_s: f64,
    /// Whether a first sample was seen.
    pub started: bool,
}

impl VelocityEstimator {
    /// Feeds one encoder sample taken `dt` after the previous one; returns the estimate.
    #[inline]
    pub fn update(&mut self, position_rad: f64, dt: f64, cutoff_hz: f64) -> f64 {
        if !self.started {
            self.started = true;
            self.previous_position_rad = position_rad;
            self.velocity_rad_s = 0.0;
            return 0.0;
        }
        let raw = (position_rad - self.previous_position_rad) / dt;
        self.previous_position_rad = position_rad;
        let a = 1.0 - (-std::f64::consts::TAU * cutoff_hz * dt).exp();
        self.velocity_rad_s += a * (raw - self.velocity_rad_s);
        self.velocity_rad_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_a_constant_velocity_ramp() {
        let mut e = VelocityEstimator::default();
        let dt = 1e-3;
        let mut v = 0.0;
        for k in 0..200 {
            v = e.update(0.3 * k as f64 * dt, dt, 100.0);
        }
        assert!((v - 0.3).abs() < 1e-9, "{v}");
    }

    #[test]
    fn smooths_quantised_positions() {
        let delta = std::f64::consts::TAU / (1u64 << 18) as f64;
        let mut e = VelocityEstimator::default();
        let dt = 1e-3;
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            let q = (0.05 * k as f64 * dt / delta).round() * delta;
            let v = e.update(q, dt, 100.0);
            if k > 100 {
                worst = worst.max((v - 0.05).abs());
            }
        }
        // Raw differences jump by delta/T = 0.024 rad/s; the filtered estimate stays closer.
        assert!(worst < 0.6 * delta / dt, "worst {worst} vs raw step {}", delta / dt);
    }
}
