//! The simulated manipulator: the truth that joint agents only see through their sensors.
//!
//! Per control period `T` the plant holds the motor torque commands (zero-order hold) and
//! integrates, with up to `substeps` steps of `h = T / substeps` of the selected
//! [`Integrator`] (rk4_adaptive by default; RK4, the reference, and ROS34PW2 as options),
//!
//! `M(q) qdd + C(q, qd) qd + G(q) = gamma (sat(tau) - f(q, qd, t)) + (1 - kappa) J^T F + kappa J^T F`
//!
//! where `tau` is the motor-side command (N m, the paper's eq. 1), `f` the true motor-side
//! friction ([`crate::physics::friction`]), and `F` contact forces ([`crate::physics::contact`]);
//! the measured part `kappa F` acts on the links, the rest on the motor side. The torque-sensor
//! filters are extra states (rk4_adaptive: by exponential quadrature; the others: as the rest). At each tick the plant samples
//! every joint's encoder and torque sensor ([`crate::physics::sensors`]).
//!
//! [`Plant::step`] does not allocate.

use mrm_protocol::InvalidParameter;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

pub use error::PlantError;
use error::err;

use crate::dynamics::{Dynamics, Force};
use crate::model::{RobotModel, Vec3};
use crate::physics::contact::{CollisionPulse, Obstacle};
use crate::physics::friction::FrictionParams;
use crate::physics::integrator::{Integrator, Rk4, RosenbrockW, Tolerance};
use crate::physics::sensors::{EncoderParams, TorqueSensor, TorqueSensorParams};

mod error;
mod integrate;
mod rhs;
pub mod stability;

use rhs::{Physics, ResolvedObstacle, ResolvedPulse};

/// The physics of one joint module beyond its rigid body.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JointPhysics {
    /// True friction (motor side).
    pub friction: FrictionParams,
    /// Joint torque sensor.
    pub torque_sensor: TorqueSensorParams,
    /// Position encoder.
    pub encoder: EncoderParams,
    /// Motor torque limit |tau| <= limit, N m (motor side).
    pub motor_torque_limit_nm: f64,
}

/// Everything the plant needs: the assembled model and the physics of every module.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantSpec {
    /// The robot.
    pub model: RobotModel,
    /// Per joint, in chain order.
    pub joints: Vec<JointPhysics>,
    /// Prescribed collision pulses.
    pub collisions: Vec<CollisionPulse>,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Control period T, s.
    pub control_period_s: f64,
    /// The integration method.
    #[serde(default)]
    pub integrator: Integrator,
    /// Integrator steps per control period (ROS34PW2: the longest step is the period over this).
    pub substeps: u32,
    /// `rk4_adaptive` only: the RK4 steps of a tick in which an obstacle is touched or within
    /// reach. At least `substeps` (checked for `rk4_adaptive` only).
    pub contact_substeps: u32,
    /// ROS34PW2: the factor on its local error tolerances per step, [`BASE_TOLERANCE`].
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Initial joint positions, rad.
    pub initial_q_rad: Vec<f64>,
    /// Initial joint velocities, rad/s.
    pub initial_qd_rad_s: Vec<f64>,
    /// Seed of every random stream (sensor noise).
    pub seed: u64,
}

/// ROS34PW2's local error tolerances per step at `[plant] tolerance = 1`: positions 1e-9 rad,
/// velocities 1e-6 rad/s, sensor filters 1e-5 N m. At 1 the closed-loop error of the six_dof
/// and paper runs against RK4 at 1000 substeps is close to RK4 at 10 substeps
/// (docs/benchmarks.md, "Integrators").
pub const BASE_TOLERANCE: Tolerance = Tolerance { q_rad: 1e-9, qd_rad_s: 1e-6, aux: 1e-5 };

fn default_tolerance() -> f64 {
    1.0
}

/// What joint i's module reports at a tick: all its agent may know.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorReading {
    /// Encoder position, rad (quantised).
    pub encoder_position_rad: f64,
    /// Joint velocity, rad/s, or NaN if the module does not provide it.
    pub velocity_rad_s: f64,
    /// Torque-sensor reading, N m (link side).
    pub torque_sensor_nm: f64,
}

/// The true state of joint i at the start of the last control period `t_k`, with the command
/// applied over it (for the run log, never sent to agents).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointTruth {
    /// Position at `t_k`, rad.
    pub q_rad: f64,
    /// Velocity at `t_k`, rad/s.
    pub qd_rad_s: f64,
    /// Acceleration at `t_k` under the command of the period, rad/s^2.
    pub qdd_rad_s2: f64,
    /// True transmitted torque (what an ideal sensor reads), N m link side.
    pub torque_transmitted_nm: f64,
    /// Motor torque applied during the period (after saturation), N m.
    pub motor_torque_applied_nm: f64,
    /// Whether that command was saturated.
    pub saturated: bool,
    /// True friction torque, N m motor side.
    pub friction_nm: f64,
    /// Joint torque of all contact forces `J^T F`, N m link side.
    pub contact_torque_nm: f64,
}

/// The simulated plant. See the module documentation.
#[derive(Clone, Debug)]
pub struct Plant {
    physics: Physics,
    integrator: Integrator,
    rk4: Rk4,
    rosenbrock: RosenbrockW,
    /// `M(q)` at the start of the current step (ROS34PW2's frozen stiff part).
    mass_start: nalgebra::DMatrix<f64>,
    /// `gamma_i f_i'` bounded over the step (ROS34PW2's frozen stiff part), N m s/rad.
    damping_start: Vec<f64>,
    /// The sensor filters' rates `2 pi f_c` (0 for an unfiltered sensor), 1/s.
    filter_rate: Vec<f64>,
    /// ROS34PW2: the step the error control proposed last, s (the first try of the next tick).
    next_step_s: f64,
    /// Each joint's own rotor armature `I_m gamma^2` as the rotor model has it, kg m^2.
    armature: Vec<f64>,
    /// ROS34PW2's local error tolerance per step.
    tolerance: Tolerance,
    steps: u64,
    rejected_steps: u64,
    encoders: Vec<EncoderParams>,
    sensors: Vec<TorqueSensor>,
    limits: Vec<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    filtered: Vec<f64>,
    cmd: Vec<f64>,
    sensor_link: Vec<f64>,
    any_unfiltered: bool,
    qdd_scratch: Vec<f64>,
    zdot_scratch: Vec<f64>,
    /// rk4_adaptive: the state at the start of the tick, for a tick it redoes.
    start_q: Vec<f64>,
    start_qd: Vec<f64>,
    start_z: Vec<f64>,
    period: f64,
    substeps: u32,
    /// rk4_adaptive: the substeps of a tick in contact.
    contact_substeps: u32,
    tick: u64,
    readings: Vec<SensorReading>,
    truth: Vec<JointTruth>,
    saturations: Vec<u64>,
    rejected: Vec<u64>,
    /// The friction layer's stability along the run.
    layer: stability::LayerStabilityMonitor,
}

fn stream_rng(seed: u64, joint: usize, purpose: u64) -> ChaCha8Rng {
    // SplitMix64 of (seed, joint, purpose): independent, stable streams per joint sensor.
    let mut x = seed ^ (joint as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ purpose.wrapping_mul(0xD1B5_4A32_D192_ED03);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ChaCha8Rng::seed_from_u64(x ^ (x >> 31))
}

/// Rate of the regularised friction layer (see physics::friction) at the RK4 step: the
/// in-layer linearisation is qdd = -M^-1 D qd with D = diag(gamma_i f_i'(0)); its rate is
/// lambda_max(D^1/2 M^-1 D^1/2), with the joint that dominates it. `None` if `m` is not
/// positive definite.
fn friction_layer_rate(m: &nalgebra::DMatrix<f64>, spec: &PlantSpec) -> Option<(f64, usize)> {
    let n = m.nrows();
    let m_inv = m.clone().cholesky()?.inverse();
    let d_sqrt = friction_layer_d_sqrt(spec);
    let scaled = nalgebra::DMatrix::from_fn(n, n, |r, c| d_sqrt[r] * m_inv[(r, c)] * d_sqrt[c]);
    let rate = nalgebra::SymmetricEigen::new(scaled.clone()).eigenvalues.max();
    let worst = (0..n).max_by(|&a, &b| scaled[(a, a)].total_cmp(&scaled[(b, b)])).unwrap_or(0);
    Some((rate, worst))
}

/// `sqrt(gamma_i f_i'(0))` per joint: the friction layer's damping, square-rooted.
fn friction_layer_d_sqrt(spec: &PlantSpec) -> Vec<f64> {
    (0..spec.model.dof())
        .map(|i| (spec.joints[i].friction.stiffness_rate(spec.model.joints[i].rotor.gear_ratio, 1.0)).sqrt())
        .collect()
}

impl PlantSpec {
    /// The fewest RK4 substeps per control period with which the friction regularisation is
    /// stable at the initial pose (the check [`Plant::new`] makes: rate x step <= 2). `None`
    /// if the mass matrix there is not positive definite.
    pub fn minimum_substeps(&self) -> Option<u32> {
        let mut dynamics = Dynamics::new(self.model.clone());
        let m = dynamics.mass_matrix(&self.initial_q_rad).clone();
        let (rate, _) = friction_layer_rate(&m, self)?;
        Some(((rate * self.control_period_s / 2.0).ceil() as u32).max(1))
    }
}

impl PlantSpec {
    /// Checks every value of the spec: one entry per joint, finite and positive numbers where
    /// they must be, each joint's friction and torque sensor, collision pulses and obstacles,
    /// and links that exist. Errors name the key in the spec's terms (`joint[1].friction.x`).
    /// The configuration makes the same checks with keys in the file's terms (a module's
    /// friction is `modules.NAME.friction.x` there); [`Plant::new`] makes them for every spec,
    /// whether built by hand or read from a file.
    pub fn validate(&self) -> Result<(), PlantError> {
        let model = &self.model;
        let n = model.dof();
        model.check_physical().map_err(|e| err("robot", e.to_string()))?;
        if self.joints.len() != n {
            return Err(err("joint", format!("{} joint modules configured for a {n}-DOF robot", self.joints.len())));
        }
        if !(self.control_period_s.is_finite() && self.control_period_s > 0.0) {
            return Err(err("run.control_rate_hz", format!("control period {} s is not positive", self.control_period_s)));
        }
        if self.substeps == 0 {
            return Err(err("plant.substeps", "must be at least 1"));
        }
        if self.integrator == Integrator::Rk4Adaptive && self.contact_substeps < self.substeps {
            return Err(err(
                "plant.contact_substeps",
                format!(
                    "{} is below plant.substeps ({}): a tick in contact takes at least the substeps of any other",
                    self.contact_substeps, self.substeps
                ),
            ));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(err("plant.tolerance", format!("must be a finite number > 0, got {}", self.tolerance)));
        }
        for (key, v) in [("plant.initial_q_rad", &self.initial_q_rad), ("plant.initial_qd_rad_s", &self.initial_qd_rad_s)] {
            if v.len() != n {
                return Err(err(key, format!("has {} entries for a {n}-DOF robot", v.len())));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(err(key, "entries must be finite"));
            }
        }
        for (i, j) in self.joints.iter().enumerate() {
            j.friction
                .validate()
                .map_err(|InvalidParameter { key: k, message: m }| err(format!("joint[{i}].friction.{k}"), m))?;
            j.torque_sensor
                .validate()
                .map_err(|InvalidParameter { key: k, message: m }| err(format!("joint[{i}].torque_sensor.{k}"), m))?;
            if !(j.motor_torque_limit_nm.is_finite() && j.motor_torque_limit_nm > 0.0) {
                return Err(err(
                    format!("joint[{i}].motor_torque_limit_nm"),
                    format!("must be > 0, got {}", j.motor_torque_limit_nm),
                ));
            }
            let r = &model.joints[i].rotor;
            if !(r.gear_ratio.is_finite() && r.gear_ratio > 0.0) {
                return Err(err(format!("joint[{i}].gear_ratio"), format!("must be > 0, got {}", r.gear_ratio)));
            }
        }
        for (c, p) in self.collisions.iter().enumerate() {
            p.validate().map_err(|InvalidParameter { key: k, message: m }| err(format!("collision[{c}].{k}"), m))?;
        }
        for (o, ob) in self.obstacles.iter().enumerate() {
            ob.validate().map_err(|InvalidParameter { key: k, message: m }| err(format!("obstacle[{o}].{k}"), m))?;
        }
        Ok(())
    }

    /// The collision pulses and obstacles with their links resolved to joints.
    fn environment(&self) -> Result<(Vec<ResolvedPulse>, Vec<ResolvedObstacle>), PlantError> {
        let model = &self.model;
        let find = |name: &str, key: String| {
            model.joint_index(name).ok_or_else(|| err(key, format!("no joint named '{name}' (joints: {})", joint_names(model))))
        };
        let mut pulses = Vec::new();
        for (c, p) in self.collisions.iter().enumerate() {
            let joint = find(&p.link, format!("collision[{c}].link"))?;
            pulses.push(ResolvedPulse {
                pulse: p.clone(),
                joint,
                point: Vec3::from(p.point_m),
                direction: Vec3::from(p.direction).normalize(),
            });
        }
        let obstacles = (self.obstacles.iter().zip(self.contact_probes()?))
            .map(|(ob, probes)| ResolvedObstacle { obstacle: ob.clone(), law: ob.law(), probes })
            .collect();
        Ok((pulses, obstacles))
    }

    /// The probe points of every obstacle, in obstacle order, as (joint whose link carries the
    /// point, point in that link's frame, m): the configured probes, or by default every joint
    /// origin and every fixed frame on a moving link. An unknown probe link is an error naming
    /// its key.
    pub fn contact_probes(&self) -> Result<Vec<Vec<(usize, Vec3)>>, PlantError> {
        let model = &self.model;
        let mut all = Vec::with_capacity(self.obstacles.len());
        for (o, ob) in self.obstacles.iter().enumerate() {
            let probes = if ob.probes().is_empty() {
                let mut v: Vec<(usize, Vec3)> = (0..model.dof()).map(|k| (k, Vec3::zeros())).collect();
                v.extend(model.frames.iter().filter_map(|f| f.joint.map(|k| (k, f.placement.translation))));
                v
            } else {
                ob.probes()
                    .iter()
                    .enumerate()
                    .map(|(pi, p)| {
                        let joint = model.joint_index(&p.link).ok_or_else(|| {
                            err(
                                format!("obstacle[{o}].probes[{pi}].link"),
                                format!("no joint named '{}' (joints: {})", p.link, joint_names(model)),
                            )
                        })?;
                        Ok((joint, Vec3::from(p.point_m)))
                    })
                    .collect::<Result<_, PlantError>>()?
            };
            all.push(probes);
        }
        Ok(all)
    }

    /// What only the dynamics can tell, at the initial pose: a finite, positive definite mass
    /// matrix (rotors included), a friction regularisation the integrator's step can take, and
    /// a gravity load within the motor limits. Returns the dynamics and the link-side torques
    /// at the initial state (the torque sensors start from them).
    fn check_dynamics(&self) -> Result<(Dynamics, Vec<f64>), PlantError> {
        let model = &self.model;
        let n = model.dof();
        let mut dynamics = Dynamics::new(model.clone());
        // Stability of the regularised friction at the RK4 step (see physics::friction): the
        // in-layer linearisation is qdd = -M^-1 D qd with D = diag(gamma_i f_i'(0)); its rate is
        // lambda_max(D^1/2 M^-1 D^1/2), evaluated at the initial pose.
        let h = self.control_period_s / self.substeps as f64;
        let m0 = dynamics.mass_matrix(&self.initial_q_rad).clone();
        if m0.iter().any(|x| !x.is_finite()) {
            // Found by supervisor/tests/config_fuzz.rs: a gear ratio of 1e308 passed every
            // per-key check and gave an infinite reflected inertia.
            return Err(err(
                "robot",
                "mass matrix at the initial pose is not finite: a mass, inertia, length, rotor inertia or gear ratio is far too large",
            ));
        }
        if let Err(e) = dynamics.check_mass_matrix(&self.initial_q_rad) {
            return Err(err("robot", format!("at the initial pose (rotors included), {e}")));
        }
        let (rate, worst) = friction_layer_rate(&m0, self)
            .ok_or_else(|| err("robot", "mass matrix is not positive definite at the initial pose"))?;
        if matches!(self.integrator, Integrator::Rk4 | Integrator::Rk4Adaptive) && rate * h > 2.0 {
            return Err(err(
                format!("joint[{worst}].friction.regularization_velocity_rad_s"),
                format!(
                    "friction regularisation too stiff for the integrator: rate {rate:.0} 1/s x step {h:.2e} s = {:.2} > 2 \
                     (joint {worst} dominates); increase plant.substeps to at least {} or the regularisation velocity, or use plant.integrator = \"ros34pw2\"",
                    rate * h,
                    (rate * self.control_period_s / 2.0).ceil()
                ),
            ));
        }
        // Gravity load at the start must be within the motor limits.
        let (_, static_link) = dynamics.rnea(&self.initial_q_rad, &vec![0.0; n], &vec![0.0; n], true, None);
        let static_link = static_link.to_vec();
        for (i, j) in self.joints.iter().enumerate() {
            let needed = static_link[i].abs() / model.joints[i].rotor.gear_ratio;
            if needed > j.motor_torque_limit_nm {
                return Err(err(
                    format!("joint[{i}].motor_torque_limit_nm"),
                    format!(
                        "{} N m is below the gravity load at the initial pose ({needed:.4} N m at the motor, {:.3} N m at the link)",
                        j.motor_torque_limit_nm, static_link[i]
                    ),
                ));
            }
        }
        let (_, start_link) = dynamics.rnea(&self.initial_q_rad, &self.initial_qd_rad_s, &vec![0.0; n], true, None);
        let start_link = start_link.to_vec();
        Ok((dynamics, start_link))
    }
}

impl Plant {
    /// Builds the plant: the spec's values ([`PlantSpec::validate`]), its links, and what only
    /// the dynamics can check (a positive definite mass matrix, friction stiffness within the
    /// integrator's stability, the gravity load within the motor limits). Errors name the
    /// offending key.
    pub fn new(spec: &PlantSpec) -> Result<Plant, PlantError> {
        spec.validate()?;
        let (pulses, obstacles) = spec.environment()?;
        let (dynamics, start_link) = spec.check_dynamics()?;
        let model = &spec.model;
        let n = model.dof();
        let physics = Physics {
            friction: spec.joints.iter().map(|j| j.friction).collect(),
            gear: model.joints.iter().map(|j| j.rotor.gear_ratio).collect(),
            filter_rate: spec.joints.iter().map(|j| j.torque_sensor.filter_rate().unwrap_or(0.0)).collect(),
            pulses,
            obstacles,
            f_ext: vec![Force::ZERO; n],
            generalized: vec![0.0; n],
            contact_motor: vec![0.0; n],
            contact_total: vec![0.0; n],
            friction_now: vec![0.0; n],
            has_contact_now: false,
            evaluations: 0,
            dynamics,
        };
        let sensors = spec
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| TorqueSensor::new(j.torque_sensor, start_link[i], stream_rng(spec.seed, i, 1)))
            .collect();
        let mut plant = Plant {
            physics,
            integrator: spec.integrator,
            rk4: Rk4::with_aux(n, n),
            rosenbrock: RosenbrockW::with_aux(n, n),
            mass_start: nalgebra::DMatrix::zeros(n, n),
            damping_start: vec![0.0; n],
            filter_rate: spec.joints.iter().map(|j| j.torque_sensor.filter_rate().unwrap_or(0.0)).collect(),
            tolerance: Tolerance {
                q_rad: BASE_TOLERANCE.q_rad * spec.tolerance,
                qd_rad_s: BASE_TOLERANCE.qd_rad_s * spec.tolerance,
                aux: BASE_TOLERANCE.aux * spec.tolerance,
            },
            steps: 0,
            rejected_steps: 0,
            armature: model
                .joints
                .iter()
                .map(|j| if model.rotor_model == crate::model::RotorModel::None { 0.0 } else { j.rotor.armature() })
                .collect(),
            next_step_s: spec.control_period_s / spec.substeps as f64,
            encoders: spec.joints.iter().map(|j| j.encoder).collect(),
            sensors,
            limits: spec.joints.iter().map(|j| j.motor_torque_limit_nm).collect(),
            q: spec.initial_q_rad.clone(),
            qd: spec.initial_qd_rad_s.clone(),
            filtered: start_link.clone(),
            cmd: vec![0.0; n],
            sensor_link: start_link.clone(),
            any_unfiltered: spec.joints.iter().any(|j| j.torque_sensor.filter_rate().is_none()),
            qdd_scratch: vec![0.0; n],
            zdot_scratch: vec![0.0; n],
            start_q: vec![0.0; n],
            start_qd: vec![0.0; n],
            start_z: vec![0.0; n],
            period: spec.control_period_s,
            substeps: spec.substeps,
            contact_substeps: spec.contact_substeps,
            tick: 0,
            readings: vec![SensorReading::default(); n],
            truth: vec![JointTruth::default(); n],
            saturations: vec![0; n],
            rejected: vec![0; n],
            layer: stability::LayerStabilityMonitor::new(
                Dynamics::new(model.clone()),
                friction_layer_d_sqrt(spec),
                spec.control_period_s / spec.substeps as f64,
                matches!(spec.integrator, Integrator::Rk4 | Integrator::Rk4Adaptive),
                &spec.initial_q_rad,
            ),
        };
        for i in 0..n {
            plant.truth[i] = JointTruth {
                q_rad: spec.initial_q_rad[i],
                qd_rad_s: spec.initial_qd_rad_s[i],
                torque_transmitted_nm: start_link[i],
                ..Default::default()
            };
        }
        plant.sample();
        Ok(plant)
    }

    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.q.len()
    }

    /// The current tick (0 at start; +1 per [`Plant::step`]).
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time of the current tick, s.
    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.period
    }

    /// Control period, s.
    pub fn period_s(&self) -> f64 {
        self.period
    }

    /// Joint i's sensor readings at the current tick.
    pub fn readings(&self) -> &[SensorReading] {
        &self.readings
    }

    /// True joint states at the start of the last control period (the tick the last
    /// [`Plant::step`] consumed), with the command applied over it.
    pub fn truth(&self) -> &[JointTruth] {
        &self.truth
    }

    /// True positions, rad.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// True velocities, rad/s.
    pub fn qd(&self) -> &[f64] {
        &self.qd
    }

    /// Number of saturated commands per joint so far.
    pub fn saturation_counts(&self) -> &[u64] {
        &self.saturations
    }

    /// Number of non-finite commands replaced by zero per joint so far.
    pub fn rejected_counts(&self) -> &[u64] {
        &self.rejected
    }

    /// Motor torque limits, N m.
    pub fn motor_torque_limits(&self) -> &[f64] {
        &self.limits
    }

    /// The model's dynamics (for energies and kinematics of the current state).
    pub fn dynamics_mut(&mut self) -> &mut Dynamics {
        &mut self.physics.dynamics
    }

    /// Mechanical energy (kinetic with rotors + gravity potential) of the current state, J.
    pub fn mechanical_energy(&mut self) -> f64 {
        let (q, qd) = (&self.q, &self.qd);
        self.physics.dynamics.kinetic_energy(q, qd) + self.physics.dynamics.potential_energy(q)
    }

    /// Applies the motor torque commands (N m, motor side) for one control period and samples
    /// the sensors at the next tick. Non-finite commands are replaced by zero (and counted);
    /// commands beyond the limit are saturated (and counted).
    pub fn step(&mut self, motor_torque_nm: &[f64]) {
        let n = self.dof();
        assert_eq!(motor_torque_nm.len(), n, "one command per joint");
        for i in 0..n {
            let mut c = motor_torque_nm[i];
            if !c.is_finite() {
                self.rejected[i] += 1;
                c = 0.0;
            }
            let lim = self.limits[i];
            let saturated = c.abs() > lim;
            if saturated {
                self.saturations[i] += 1;
                c = c.clamp(-lim, lim);
            }
            self.cmd[i] = c;
            self.truth[i].motor_torque_applied_nm = c;
            self.truth[i].saturated = saturated;
        }
        let t0 = self.time_s();
        // The dynamics at (t_k, x_k, u_k): the truth of this tick, and RK4's first stage.
        {
            let (physics, cmd) = (&mut self.physics, &self.cmd);
            physics.derivatives(t0, &self.q, &self.qd, &self.filtered, cmd, &mut self.qdd_scratch, &mut self.zdot_scratch);
        }
        let link = self.physics.dynamics.transmitted_torques();
        for i in 0..n {
            let tr = &mut self.truth[i];
            tr.q_rad = self.q[i];
            tr.qd_rad_s = self.qd[i];
            tr.qdd_rad_s2 = self.qdd_scratch[i];
            tr.torque_transmitted_nm = link[i];
            tr.friction_nm = self.physics.friction_now[i];
            tr.contact_torque_nm = if self.physics.has_contact_now { self.physics.contact_total[i] } else { 0.0 };
        }
        match self.integrator {
            Integrator::Rk4 => self.integrate_rk4(t0, self.substeps, false),
            Integrator::Ros34pw2 => self.integrate_rosenbrock(t0),
            Integrator::Rk4Adaptive => self.integrate_rk4_adaptive(t0),
        }
        self.tick += 1;
        self.layer.after_tick(self.tick, &self.q);
        if self.any_unfiltered {
            // An unfiltered sensor reads the transmitted torque at t_{k+1} (still under u_k).
            let t1 = self.time_s();
            let (physics, cmd) = (&mut self.physics, &self.cmd);
            physics.derivatives(t1, &self.q, &self.qd, &self.filtered, cmd, &mut self.qdd_scratch, &mut self.zdot_scratch);
            self.sensor_link.copy_from_slice(self.physics.dynamics.transmitted_torques());
        }
        self.sample();
    }

    /// The friction layer's stability along the run so far ([`stability`]).
    pub fn friction_layer(&self) -> stability::FrictionLayerStability {
        self.layer.report()
    }

    /// Right-hand-side (forward-dynamics) evaluations since the start.
    pub fn evaluations(&self) -> u64 {
        self.physics.evaluations
    }

    /// The integration method.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }

    /// Accepted and rejected integrator steps since the start (RK4: every substep accepted).
    pub fn integrator_steps(&self) -> (u64, u64) {
        (self.steps, self.rejected_steps)
    }

    fn sample(&mut self) {
        for i in 0..self.dof() {
            let filtered = if self.physics.filter_rate[i] > 0.0 { self.filtered[i] } else { self.sensor_link[i] };
            self.readings[i] = SensorReading {
                encoder_position_rad: self.encoders[i].position_rad(self.q[i]),
                velocity_rad_s: self.encoders[i].velocity_rad_s(self.qd[i]),
                torque_sensor_nm: self.sensors[i].sample(filtered),
            };
        }
    }
}

fn joint_names(model: &RobotModel) -> String {
    model.joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ")
}
