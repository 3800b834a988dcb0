//! True joint friction, on the motor side, in the form of the paper's eq. (2).
//!
//! `f(q, qd, t) = f_b qd + (f_s exp(-f_tau qd^2) + f_c(t)) sgn_eps(qd) + f_p(q, qd)`
//!
//! with `f_c(t) = f_c (1 + a_c sin(2 pi t / T_c))` (an optional slow variation of the Coulomb
//! level) and `f_p(q, qd) = a_p sin(k_p q) sgn_eps(qd)` (the position dependency). All torques
//! are motor-side, N m, as functions of the *joint* velocity `qd` (rad/s); the plant applies
//! `gamma f` at the link.
//!
//! ## Regularisation at zero velocity
//! An exact `sgn` makes a stiff switching system that chatters at the physics step. The plant
//! uses `sgn_eps(v) = tanh(v / eps)` with `eps = regularization_velocity_rad_s`: smooth, odd,
//! `|sgn_eps| < 1`. The in-layer slope `gamma (f_s + f_c + a_p) / eps` divided by the smallest
//! joint inertia is a rate `lambda` (1/s); RK4 is stable and monotone for `lambda h < 2`, which
//! [`FrictionParams::stiffness_rate`] lets the plant check at start-up. The cost is a creep
//! velocity of order `eps` under a load below the breakaway torque (no true sticking).
//!
//! Config keys (`[modules.NAME.friction]`), with defaults (docs/paper.md §4 values, all motor side):
//!
//! | key | default | unit |
//! |---|---|---|
//! | `viscous_nm_s_per_rad` | 0.014 | N m s/rad |
//! | `coulomb_nm` | 0.035 | N m |
//! | `stribeck_nm` | 0.045 | N m |
//! | `stribeck_shape_s2_per_rad2` | 25.0 | s^2/rad^2 |
//! | `position_amplitude_nm` | 0.0003 | N m |
//! | `position_frequency` | 2.0 | 1/rad (cycles of `sin(k q)`) |
//! | `coulomb_variation` | 0.0 | fraction of `coulomb_nm` |
//! | `coulomb_variation_period_s` | 20.0 | s |
//! | `regularization_velocity_rad_s` | 0.01 | rad/s |

use mrm_protocol::InvalidParameter;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Parameters of the true friction of one joint module (motor side).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionParams {
    /// Viscous coefficient f_b, N m s/rad (motor torque per joint rad/s).
    pub viscous_nm_s_per_rad: f64,
    /// Coulomb level f_c, N m.
    pub coulomb_nm: f64,
    /// Stribeck (static excess) level f_s, N m.
    pub stribeck_nm: f64,
    /// Stribeck shape f_tau, s^2/rad^2.
    pub stribeck_shape_s2_per_rad2: f64,
    /// Amplitude a_p of the position-dependent part, N m.
    pub position_amplitude_nm: f64,
    /// Spatial frequency k_p of the position-dependent part, 1/rad.
    pub position_frequency: f64,
    /// Relative amplitude a_c of the slow Coulomb variation (0 = none).
    pub coulomb_variation: f64,
    /// Period T_c of the slow Coulomb variation, s.
    pub coulomb_variation_period_s: f64,
    /// Regularisation velocity eps of the sign function, rad/s.
    pub regularization_velocity_rad_s: f64,
}

impl Default for FrictionParams {
    fn default() -> Self {
        FrictionParams {
            viscous_nm_s_per_rad: 0.014,
            coulomb_nm: 0.035,
            stribeck_nm: 0.045,
            stribeck_shape_s2_per_rad2: 25.0,
            position_amplitude_nm: 0.0003,
            position_frequency: 2.0,
            coulomb_variation: 0.0,
            coulomb_variation_period_s: 20.0,
            regularization_velocity_rad_s: 0.01,
        }
    }
}

impl FrictionParams {
    /// No friction at all.
    pub const NONE: FrictionParams = FrictionParams {
        viscous_nm_s_per_rad: 0.0,
        coulomb_nm: 0.0,
        stribeck_nm: 0.0,
        stribeck_shape_s2_per_rad2: 0.0,
        position_amplitude_nm: 0.0,
        position_frequency: 0.0,
        coulomb_variation: 0.0,
        coulomb_variation_period_s: 1.0,
        regularization_velocity_rad_s: 0.01,
    };

    /// Friction torque (motor side, N m) at joint position `q`, joint velocity `qd`, time `t`.
    #[inline]
    pub fn torque_nm(&self, q: f64, qd: f64, t: f64) -> f64 {
        let sgn = (qd / self.regularization_velocity_rad_s).tanh();
        let coulomb = if self.coulomb_variation != 0.0 {
            self.coulomb_nm * (1.0 + self.coulomb_variation * (std::f64::consts::TAU * t / self.coulomb_variation_period_s).sin())
        } else {
            self.coulomb_nm
        };
        let stribeck = self.stribeck_nm * (-self.stribeck_shape_s2_per_rad2 * qd * qd).exp();
        let position = self.position_amplitude_nm * (self.position_frequency * q).sin();
        self.viscous_nm_s_per_rad * qd + (stribeck + coulomb + position) * sgn
    }

    /// Largest slope of the friction torque with respect to velocity (motor side, N m s/rad),
    /// reached at zero velocity inside the regularisation layer.
    pub fn max_slope_nm_s_per_rad(&self) -> f64 {
        let switching = self.stribeck_nm.abs()
            + self.coulomb_nm.abs() * (1.0 + self.coulomb_variation.abs())
            + self.position_amplitude_nm.abs();
        self.viscous_nm_s_per_rad.abs() + switching / self.regularization_velocity_rad_s
    }

    /// An upper bound of the slope `df/dqd` (motor side, N m s/rad) over joint velocities in
    /// `[v_lo, v_hi]` at time `t`: the viscous slope plus the switching level times the largest
    /// `sech^2(v / eps) / eps` on the interval (at the velocity nearest zero). The Stribeck
    /// term's own slope is `<= 0` (it only lowers the level away from zero) and is left out.
    pub fn slope_bound_nm_s_per_rad(&self, v_lo: f64, v_hi: f64, t: f64) -> f64 {
        let nearest_zero = if v_lo <= 0.0 && v_hi >= 0.0 { 0.0 } else { v_lo.abs().min(v_hi.abs()) };
        let eps = self.regularization_velocity_rad_s;
        let coulomb = self.coulomb_nm
            * (1.0 + self.coulomb_variation * (std::f64::consts::TAU * t / self.coulomb_variation_period_s).sin());
        let switching = self.stribeck_nm.abs() + coulomb.abs() + self.position_amplitude_nm.abs();
        let sech = 1.0 / (nearest_zero / eps).cosh();
        self.viscous_nm_s_per_rad.abs() + switching * sech * sech / eps
    }

    /// The in-layer rate `lambda = gamma^2 * slope / inertia` (1/s) for a joint with gear
    /// ratio `gamma` whose joint-space inertia is at least `inertia_kgm2`. RK4 at step `h` is
    /// monotone for `lambda h < 2`.
    pub fn stiffness_rate(&self, gear_ratio: f64, inertia_kgm2: f64) -> f64 {
        // Motor torque f(qd) enters the link side as gamma f; slope in qd is gamma f'(qd).
        gear_ratio * self.max_slope_nm_s_per_rad() / inertia_kgm2
    }

    /// Checks every parameter; returns the offending key and why.
    pub fn validate(&self) -> Result<(), InvalidParameter> {
        let non_negative = [
            ("viscous_nm_s_per_rad", self.viscous_nm_s_per_rad),
            ("coulomb_nm", self.coulomb_nm),
            ("stribeck_nm", self.stribeck_nm),
            ("stribeck_shape_s2_per_rad2", self.stribeck_shape_s2_per_rad2),
            ("position_amplitude_nm", self.position_amplitude_nm),
            ("position_frequency", self.position_frequency),
            ("coulomb_variation", self.coulomb_variation),
        ];
        for (k, v) in non_negative {
            if !v.is_finite() || v < 0.0 {
                return Err(InvalidParameter::new(k, format!("must be a finite number >= 0, got {v}")));
            }
        }
        if self.coulomb_variation > 1.0 {
            return Err(InvalidParameter::new(
                "coulomb_variation",
                format!("must be <= 1 (a fraction of coulomb_nm), got {}", self.coulomb_variation),
            ));
        }
        for (k, v) in [
            ("regularization_velocity_rad_s", self.regularization_velocity_rad_s),
            ("coulomb_variation_period_s", self.coulomb_variation_period_s),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(InvalidParameter::new(k, format!("must be a finite number > 0, got {v}")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn friction_is_odd_in_velocity_without_position_term() {
        let f = FrictionParams { position_amplitude_nm: 0.0, ..Default::default() };
        for v in [0.001, 0.05, 0.3, 2.0] {
            assert!((f.torque_nm(0.4, v, 1.0) + f.torque_nm(0.4, -v, 1.0)).abs() < 1e-15);
        }
        assert_eq!(f.torque_nm(0.4, 0.0, 1.0), 0.0, "no torque at rest (regularised sign)");
    }

    #[test]
    fn friction_reaches_the_stribeck_plus_coulomb_level_just_outside_the_layer() {
        let f = FrictionParams { position_amplitude_nm: 0.0, ..Default::default() };
        let v = 10.0 * f.regularization_velocity_rad_s;
        let expected = f.viscous_nm_s_per_rad * v + f.coulomb_nm + f.stribeck_nm * (-f.stribeck_shape_s2_per_rad2 * v * v).exp();
        assert!((f.torque_nm(0.0, v, 0.0) - expected).abs() < 1e-9);
        // Far out the Stribeck part has decayed.
        let far = f.torque_nm(0.0, 2.0, 0.0);
        assert!((far - (f.viscous_nm_s_per_rad * 2.0 + f.coulomb_nm)).abs() < 1e-12);
    }

    #[test]
    fn slow_variation_modulates_the_coulomb_level() {
        let f = FrictionParams {
            coulomb_variation: 0.2,
            coulomb_variation_period_s: 4.0,
            stribeck_nm: 0.0,
            viscous_nm_s_per_rad: 0.0,
            position_amplitude_nm: 0.0,
            ..Default::default()
        };
        let at = |t| f.torque_nm(0.0, 1.0, t);
        assert!((at(1.0) - 0.035 * 1.2).abs() < 1e-12);
        assert!((at(3.0) - 0.035 * 0.8).abs() < 1e-12);
    }

    /// Every term at once, against the formula of the module doc evaluated independently
    /// (Python, double precision): q = pi/12 (sin 2q = 0.5), qd = 2 eps (inside the layer's
    /// tail, tanh 2), t = T/4 (Coulomb level at its maximum 1 + a_c).
    #[test]
    fn every_term_of_the_friction_law_at_a_hand_evaluated_point() {
        let f = FrictionParams {
            viscous_nm_s_per_rad: 0.014,
            coulomb_nm: 0.035,
            stribeck_nm: 0.045,
            stribeck_shape_s2_per_rad2: 25.0,
            position_amplitude_nm: 0.0003,
            position_frequency: 2.0,
            coulomb_variation: 0.1,
            coulomb_variation_period_s: 10.0,
            regularization_velocity_rad_s: 0.01,
        };
        let q = std::f64::consts::PI / 12.0;
        let expected = 0.08048925651219573;
        assert!((f.torque_nm(q, 0.02, 2.5) - expected).abs() < 1e-15, "{}", f.torque_nm(q, 0.02, 2.5));
        assert!((f.torque_nm(q, -0.02, 2.5) + expected).abs() < 1e-15);
        // The position term: a_p sin(k q) sgn(qd), here 0.0003 x (0.5 - (-0.5)) x tanh 2.
        let dq = f.torque_nm(q, 0.02, 2.5) - f.torque_nm(-q, 0.02, 2.5);
        assert!((dq - 0.0003 * 2.0_f64.tanh()).abs() < 1e-15, "{dq}");
        // The Coulomb variation: f_c a_c (sin(pi/2) - sin(3 pi/2)) tanh 2 between t = T/4 and 3T/4.
        let dc = f.torque_nm(q, 0.02, 2.5) - f.torque_nm(q, 0.02, 7.5);
        assert!((dc - 0.035 * 0.1 * 2.0 * 2.0_f64.tanh()).abs() < 1e-15, "{dc}");
        // ... and at T/8 (sin = 1/sqrt 2: a product, not a quotient, of a_c and the sine).
        let d8 = f.torque_nm(q, 0.02, 1.25) - f.torque_nm(q, 0.02, 0.0);
        assert!((d8 - 0.035 * 0.1 * std::f64::consts::FRAC_1_SQRT_2 * 2.0_f64.tanh()).abs() < 1e-15, "{d8}");
        // The stiffness rate: gamma (f_b + (f_s + f_c (1 + a_c) + a_p) / eps) / inertia.
        let slope = 0.014 + (0.045 + 0.035 * 1.1 + 0.0003) / 0.01;
        assert!((f.max_slope_nm_s_per_rad() - slope).abs() < 1e-12);
        assert!((f.stiffness_rate(100.0, 0.02) - 100.0 * slope / 0.02).abs() < 1e-9);
    }

    #[test]
    fn max_slope_bounds_the_numerical_slope() {
        let f = FrictionParams::default();
        let h = 1e-7;
        let numeric = (f.torque_nm(0.3, h, 0.0) - f.torque_nm(0.3, -h, 0.0)) / (2.0 * h);
        assert!(numeric <= f.max_slope_nm_s_per_rad() + 1e-9);
        assert!(numeric > 0.5 * f.max_slope_nm_s_per_rad());
    }

    #[test]
    fn the_slope_bound_holds_over_its_interval_and_is_tight_at_zero_velocity() {
        let f = FrictionParams { coulomb_variation: 0.3, ..FrictionParams::default() };
        let slope = |v: f64, t: f64| {
            let h = 1e-8;
            // At q = pi/4 the position term sits at its amplitude (k_p = 2).
            let q = std::f64::consts::FRAC_PI_4;
            (f.torque_nm(q, v + h, t) - f.torque_nm(q, v - h, t)) / (2.0 * h)
        };
        let t = 4.0;
        for (lo, hi) in [(-0.005, 0.002), (0.01, 0.03), (-0.2, -0.02), (0.5, 0.6)] {
            let bound = f.slope_bound_nm_s_per_rad(lo, hi, t);
            for k in 0..=50 {
                let v = lo + (hi - lo) * k as f64 / 50.0;
                assert!(slope(v, t) <= bound * (1.0 + 1e-6) + 1e-9, "[{lo}, {hi}] at {v}: {} > {bound}", slope(v, t));
            }
        }
        // An interval across zero: the bound is the slope at zero (Stribeck flat there).
        let at_zero = f.slope_bound_nm_s_per_rad(-0.001, 0.001, t);
        assert!((at_zero - slope(0.0, t)).abs() < 1e-4 * at_zero, "{at_zero} vs {}", slope(0.0, t));
        // Far from the layer it falls to the viscous slope.
        assert!((f.slope_bound_nm_s_per_rad(1.0, 2.0, t) - f.viscous_nm_s_per_rad).abs() < 1e-12);
    }
}
