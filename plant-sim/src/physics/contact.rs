//! Environmental contact: prescribed collision pulses and penalty obstacles.
//!
//! A contact force `F` (world, N) at a point `p` of link k enters the dynamics in two parts
//! (docs/paper.md §4, the paper's eqs. 5-6): the measured fraction `kappa` acts on the link and is
//! therefore transmitted through (and seen by) the joint torque sensors (`tau_sc`); the rest,
//! `(1 - kappa) J_p^T F`, acts on the motor side and is not measured (`d_ic`).
//!
//! ## Collision pulse (`[[collision]]`)
//! Half-sine: `F(t) = peak sin(pi (t - start) / duration) * direction` for
//! `start <= t < start + duration`.
//!
//! | key | default | unit |
//! |---|---|---|
//! | `link` | required | name of the joint whose link is hit |
//! | `point_m` | required | m, in that link's frame |
//! | `direction` | required | unit vector (normalised on load) |
//! | `direction_frame` | `"link"` | `link` or `world` |
//! | `peak_n` | required | N |
//! | `start_s` | required | s |
//! | `duration_s` | required | s |
//! | `measured_fraction` | 1.0 | kappa in [0, 1] |
//!
//! ## Obstacle (`[[obstacle]]`)
//! A plane (`kind = "plane"`, `point_m`, `normal` pointing out of the obstacle) or a sphere
//! (`kind = "sphere"`, `center_m`, `radius_m`), fixed in the world. Every probe point of the arm
//! that penetrates by `delta > 0` feels `F = max(0, k delta + c delta_dot) n` along the outward
//! normal (penalty contact, no adhesion, no friction).
//!
//! | key | default | unit |
//! |---|---|---|
//! | `stiffness_n_per_m` | 20000 | N/m |
//! | `damping_n_s_per_m` | 50 | N s/m |
//! | `measured_fraction` | 1.0 | kappa |
//! | `probes` | every joint origin and every frame fixed to a moving link | list of `{ link, point_m }` |

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::model::Vec3;
use mrm_protocol::InvalidParameter;

/// Frame in which a pulse direction is given.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DirectionFrame {
    /// The hit link's frame (the force turns with the link).
    #[default]
    Link,
    /// The world (base) frame.
    World,
}

fn one() -> f64 {
    1.0
}

/// A prescribed half-sine collision force on a link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CollisionPulse {
    /// Name of the joint whose link is hit.
    pub link: String,
    /// Contact point in that link's frame, m.
    pub point_m: [f64; 3],
    /// Force direction (normalised on load).
    pub direction: [f64; 3],
    /// Frame of `direction`.
    #[serde(default)]
    pub direction_frame: DirectionFrame,
    /// Peak force, N.
    pub peak_n: f64,
    /// Start time, s.
    pub start_s: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// Fraction kappa of the force that acts on the link and is seen by the torque sensors.
    #[serde(default = "one")]
    pub measured_fraction: f64,
}

impl CollisionPulse {
    /// Force magnitude at time `t`, N.
    #[inline]
    pub fn magnitude_n(&self, t: f64) -> f64 {
        let s = (t - self.start_s) / self.duration_s;
        if (0.0..1.0).contains(&s) { self.peak_n * (std::f64::consts::PI * s).sin() } else { 0.0 }
    }

    /// Whether the pulse acts at some time in `[t0, t1)`.
    pub fn active_in(&self, t0: f64, t1: f64) -> bool {
        t1 > self.start_s && t0 < self.start_s + self.duration_s
    }
}

/// A point on a link that can touch obstacles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Probe {
    /// Name of the joint whose link carries the point.
    pub link: String,
    /// The point in that link's frame, m.
    pub point_m: [f64; 3],
}

fn default_stiffness() -> f64 {
    20_000.0
}
fn default_damping() -> f64 {
    50.0
}

/// A fixed obstacle with penalty contact.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Obstacle {
    /// A half-space bounded by a plane.
    Plane {
        /// A point on the plane (world), m.
        point_m: [f64; 3],
        /// Outward normal (pointing into free space; normalised on load).
        normal: [f64; 3],
        /// Contact stiffness, N/m.
        #[serde(default = "default_stiffness")]
        stiffness_n_per_m: f64,
        /// Contact damping, N s/m.
        #[serde(default = "default_damping")]
        damping_n_s_per_m: f64,
        /// Fraction kappa seen by the torque sensors.
        #[serde(default = "one")]
        measured_fraction: f64,
        /// Probe points (default: joint origins and fixed frames of moving links).
        #[serde(default)]
        probes: Vec<Probe>,
    },
    /// A solid sphere.
    Sphere {
        /// Centre (world), m.
        center_m: [f64; 3],
        /// Radius, m.
        radius_m: f64,
        /// Contact stiffness, N/m.
        #[serde(default = "default_stiffness")]
        stiffness_n_per_m: f64,
        /// Contact damping, N s/m.
        #[serde(default = "default_damping")]
        damping_n_s_per_m: f64,
        /// Fraction kappa seen by the torque sensors.
        #[serde(default = "one")]
        measured_fraction: f64,
        /// Probe points (default: joint origins and fixed frames of moving links).
        #[serde(default)]
        probes: Vec<Probe>,
    },
}

/// Penalty contact parameters shared by both obstacle shapes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactLaw {
    /// N/m.
    pub stiffness: f64,
    /// N s/m.
    pub damping: f64,
    /// kappa.
    pub measured_fraction: f64,
}

impl ContactLaw {
    /// Normal force magnitude for penetration `depth` (m) growing at `depth_rate` (m/s).
    #[inline]
    pub fn force_n(&self, depth: f64, depth_rate: f64) -> f64 {
        if depth <= 0.0 { 0.0 } else { (self.stiffness * depth + self.damping * depth_rate).max(0.0) }
    }
}

impl Obstacle {
    /// The contact law.
    pub fn law(&self) -> ContactLaw {
        match *self {
            Obstacle::Plane { stiffness_n_per_m, damping_n_s_per_m, measured_fraction, .. }
            | Obstacle::Sphere { stiffness_n_per_m, damping_n_s_per_m, measured_fraction, .. } => {
                ContactLaw { stiffness: stiffness_n_per_m, damping: damping_n_s_per_m, measured_fraction }
            }
        }
    }

    /// The configured probes.
    pub fn probes(&self) -> &[Probe] {
        match self {
            Obstacle::Plane { probes, .. } | Obstacle::Sphere { probes, .. } => probes,
        }
    }

    /// Penetration depth (m, > 0 inside) and outward unit normal at world point `p`.
    #[inline]
    pub fn penetration(&self, p: &Vec3) -> (f64, Vec3) {
        match self {
            Obstacle::Plane { point_m, normal, .. } => {
                let n = Vec3::from(*normal).normalize();
                (-(p - Vec3::from(*point_m)).dot(&n), n)
            }
            Obstacle::Sphere { center_m, radius_m, .. } => {
                let d = p - Vec3::from(*center_m);
                let dist = d.norm();
                let n = if dist > 1e-12 { d / dist } else { Vec3::z() };
                (radius_m - dist, n)
            }
        }
    }

    /// Checks the geometry and the contact law; returns the offending key and why.
    pub fn validate(&self) -> Result<(), InvalidParameter> {
        let law = self.law();
        if !law.stiffness.is_finite() || law.stiffness <= 0.0 {
            return Err(InvalidParameter::new("stiffness_n_per_m", format!("must be > 0, got {}", law.stiffness)));
        }
        if !law.damping.is_finite() || law.damping < 0.0 {
            return Err(InvalidParameter::new("damping_n_s_per_m", format!("must be >= 0, got {}", law.damping)));
        }
        if !(0.0..=1.0).contains(&law.measured_fraction) {
            return Err(InvalidParameter::new("measured_fraction", format!("must be in [0, 1], got {}", law.measured_fraction)));
        }
        match self {
            Obstacle::Plane { point_m, normal, .. } => {
                if point_m.iter().any(|v| !v.is_finite()) {
                    return Err(InvalidParameter::new("point_m", "must be finite"));
                }
                let n = Vec3::from(*normal);
                if !n.iter().all(|v| v.is_finite()) || n.norm() < 1e-9 {
                    return Err(InvalidParameter::new("normal", format!("must be a non-zero finite vector, got {normal:?}")));
                }
            }
            Obstacle::Sphere { center_m, radius_m, .. } => {
                if center_m.iter().any(|v| !v.is_finite()) {
                    return Err(InvalidParameter::new("center_m", "must be finite"));
                }
                if !radius_m.is_finite() || *radius_m <= 0.0 {
                    return Err(InvalidParameter::new("radius_m", format!("must be > 0, got {radius_m}")));
                }
            }
        }
        Ok(())
    }
}

impl CollisionPulse {
    /// Checks the pulse; returns the offending key and why.
    pub fn validate(&self) -> Result<(), InvalidParameter> {
        if self.point_m.iter().any(|v| !v.is_finite()) {
            return Err(InvalidParameter::new("point_m", "must be finite"));
        }
        let d = Vec3::from(self.direction);
        if !d.iter().all(|v| v.is_finite()) || d.norm() < 1e-9 {
            return Err(InvalidParameter::new(
                "direction",
                format!("must be a non-zero finite vector, got {:?}", self.direction),
            ));
        }
        if !self.peak_n.is_finite() || self.peak_n < 0.0 {
            return Err(InvalidParameter::new("peak_n", format!("must be a finite number >= 0, got {}", self.peak_n)));
        }
        if !self.start_s.is_finite() || self.start_s < 0.0 {
            return Err(InvalidParameter::new("start_s", format!("must be >= 0, got {}", self.start_s)));
        }
        if !self.duration_s.is_finite() || self.duration_s <= 0.0 {
            return Err(InvalidParameter::new("duration_s", format!("must be > 0, got {}", self.duration_s)));
        }
        if !(0.0..=1.0).contains(&self.measured_fraction) {
            return Err(InvalidParameter::new("measured_fraction", format!("must be in [0, 1], got {}", self.measured_fraction)));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pulse() -> CollisionPulse {
        CollisionPulse {
            link: "joint2".into(),
            point_m: [0.15, 0.0, 0.0],
            direction: [0.0, 0.0, 1.0],
            direction_frame: DirectionFrame::Link,
            peak_n: 40.0,
            start_s: 10.0,
            duration_s: 0.05,
            measured_fraction: 0.7,
        }
    }

    #[test]
    fn half_sine_peaks_mid_pulse_and_vanishes_outside() {
        let p = pulse();
        assert_eq!(p.magnitude_n(9.999), 0.0);
        assert!((p.magnitude_n(10.025) - 40.0).abs() < 1e-9);
        assert_eq!(p.magnitude_n(10.05), 0.0);
        assert!(p.active_in(9.9999, 10.0001) && !p.active_in(10.05, 10.06));
    }

    #[test]
    fn plane_and_sphere_penetration_signs() {
        let plane = Obstacle::Plane {
            point_m: [0.0, 0.0, -0.1],
            normal: [0.0, 0.0, 2.0],
            stiffness_n_per_m: 1e4,
            damping_n_s_per_m: 10.0,
            measured_fraction: 1.0,
            probes: vec![],
        };
        assert!((plane.penetration(&Vec3::new(0.3, 0.0, -0.15)).0 - 0.05).abs() < 1e-15);
        assert!(plane.penetration(&Vec3::new(0.3, 0.0, 0.0)).0 < 0.0);
        let sphere = Obstacle::Sphere {
            center_m: [1.0, 0.0, 0.0],
            radius_m: 0.2,
            stiffness_n_per_m: 1e4,
            damping_n_s_per_m: 10.0,
            measured_fraction: 1.0,
            probes: vec![],
        };
        let (d, n) = sphere.penetration(&Vec3::new(0.85, 0.0, 0.0));
        assert!((d - 0.05).abs() < 1e-15 && (n - Vec3::new(-1.0, 0.0, 0.0)).norm() < 1e-15);
        assert_eq!(plane.law().force_n(-0.01, 5.0), 0.0);
        assert_eq!(plane.law().force_n(0.01, -100.0), 0.0, "no adhesion");
        assert!((plane.law().force_n(0.01, 1.0) - 110.0).abs() < 1e-12);
    }
}
