//! Controller parameters: the paper's Table 1, its two readings, and the per-joint config.
//!
//! All parameters are SI (torques in N m at the motor, the paper's eq. 1). Table 1 prints
//! torque-like values without consistent units; reading A1, docs/controller.md reads every torque-like number as
//! mNm (including the unlabelled `rho_fp`, `rho_Uiv`, `rho_Viv` and the gains `eps_fc`,
//! `eps_Us`, `eps_Vs`). [`ControllerParams::from_table`] converts the table with the
//! dimension of each parameter, so that the SI controller computes the same physical torque as
//! a controller written in mNm ([`ControllerParams::in_torque_unit`] does the reverse; the test
//! suite checks the invariance).
//!
//! Profiles (`profile = ...` in `[joint.controller]`):
//! - `paper`: Table 1, mNm reading, converted to SI;
//! - `paper_1khz_safe`: the same with the friction boundary layers `eps_fv1..3` widened to
//!   0.15 (and `eps_fv4` to the same relative width), which removes the period-2 chattering
//!   of eq. 26 at 1 kHz (docs/paper.md §3: monotone needs `eps_fvn >= T B rho_n`, 0.05-0.07);
//! - `paper_nm`: Table 1 read as N m (reading A1, docs/controller.md: unstable at 1 kHz; for the ablation only).
//!
//! Every parameter can be overridden by name in `[joint.controller]`; see `docs/config.md`.
//!
//! - this module: the parameter set ([`ControllerParams`]), its options, the
//!   `[joint.controller]` section with its overrides, and validation;
//! - [`table`]: Table 1 as printed, the documented assumptions and the profiles;
//! - [`module`]: the module a joint has and the rule that carries parameters over to it.

use mrm_protocol::InvalidParameter;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Which parameter set a joint starts from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub enum Profile {
    /// Table 1 in the mNm reading (reading A1, docs/controller.md), converted to SI.
    #[serde(rename = "paper")]
    Paper,
    /// `paper` with widened friction boundary layers (docs/paper.md §3).
    #[default]
    #[serde(rename = "paper_1khz_safe", alias = "paper-1khz-safe")]
    Paper1khzSafe,
    /// Table 1 read as N m (reading A1, docs/controller.md): the reading the project rejects, kept for comparison.
    #[serde(rename = "paper_nm", alias = "paper-nm")]
    PaperNm,
    /// `paper_1khz_safe` carried over to the joint's module by [`ControllerParams::scaled_to_module`]:
    /// the same closed-loop rates and the same bounds relative to the module's torque. For the
    /// paper's module it is `paper_1khz_safe` exactly. What `mrm init` writes.
    #[serde(rename = "module_scaled")]
    ModuleScaled,
}

mod module;
mod table;

pub use module::ModuleRating;
pub use table::{PaperTable, assumed};

/// Which controller runs: the paper's, or a baseline sharing everything but the part removed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The paper's law, eq. (46): `u1 + u2 + u3`.
    #[default]
    Full,
    /// Robust only: `u1 + u2` (u3 = 0, no learning).
    RobustOnly,
    /// ADP without the robust term: `u1 + u3`.
    AdpOnly,
    /// PD with joint-torque feedback: `u1 - K s`.
    PdTorqueFeedback,
    /// The full law with `tau_s` dropped from `u1`.
    NoTorqueFeedback,
}

impl Variant {
    /// Whether the robust term u2 is applied.
    pub fn uses_robust(self) -> bool {
        matches!(self, Variant::Full | Variant::RobustOnly | Variant::NoTorqueFeedback)
    }
    /// Whether the ADP term u3 is applied (and learned).
    pub fn uses_adp(self) -> bool {
        matches!(self, Variant::Full | Variant::AdpOnly | Variant::NoTorqueFeedback)
    }
    /// Whether u1 feeds back the measured joint torque.
    pub fn uses_torque_feedback(self) -> bool {
        !matches!(self, Variant::NoTorqueFeedback)
    }
}

/// The reading of eq. (25) (reading A2, docs/controller.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Eq25Reading {
    /// `u_fc = -eps_fc (int Y^T s dt + Y^T s)`: a PI law whose proportional part dissipates.
    #[default]
    Regressor,
    /// The literal `+ s 1_4`: no fixed sign, can inject energy.
    Literal,
}

/// Critic activation functions sigma_c (readings A4, A5, docs/controller.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum BasisKind {
    /// `[(s/c)^2, (s/c)^4, ..., (s/c)^10]`: J(0) = 0, grad J(0) = 0.
    #[default]
    EvenPolynomial,
    /// `exp(-((s - c_k)/w)^2)` with five centres.
    GaussianRbf,
}

/// Where the critic's `s_dot` comes from (reading A6, docs/controller.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SDotSource {
    /// `B (u2 + u3 + probe) + p_hat`: the known part of the residual dynamics.
    #[default]
    Model,
    /// `(s_k - s_{k-1}) / T`.
    FiniteDifference,
}

/// What the control law applies as u3 (reading A7, docs/controller.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum U3Source {
    /// The critic-implied `-R^-1 B grad J / 2` (eq. 43), as in eq. (46).
    #[default]
    Critic,
    /// The u-action NN output `w_a^T sigma_a(s)` (eq. 42).
    Actor,
}

/// Which control enters the cost of eqs. (9, 12) (reading A9, docs/controller.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CostInput {
    /// The ADP term u3 (the residual game).
    #[default]
    U3,
    /// The total torque u1 + u2 + u3 (the literal reading; u1 carries the gravity load).
    Total,
}

/// Which velocity's sign switches the friction feed-forward (reading A13, docs/controller.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrictionSign {
    /// The measured (or estimated) joint velocity, exact `sgn` with `sgn(0) = 0`.
    #[default]
    Measured,
    /// The reference velocity.
    Reference,
}

/// A term as `[joint.controller] terms` lists it: a name (an instantaneous term) or a full
/// declaration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(untagged)]
pub enum TermSpec {
    /// An instantaneous term.
    Name(String),
    /// A declaration with `held`.
    Declared(mrm_protocol::record::TermDeclaration),
}

impl TermSpec {
    /// The declaration.
    pub fn declaration(&self) -> mrm_protocol::record::TermDeclaration {
        match self {
            TermSpec::Name(n) => mrm_protocol::record::TermDeclaration::instantaneous(n),
            TermSpec::Declared(d) => d.clone(),
        }
    }
}

macro_rules! controller_params {
    ($( $(#[doc = $doc:literal])* $name:ident : $ty:ty ),* $(,)?) => {
        /// The complete, resolved parameter set of one joint's controller (SI).
        #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct ControllerParams {
            $( $(#[doc = $doc])* pub $name: $ty, )*
        }

        /// A joint's `[joint.controller]` section: a profile, a variant, and overrides of any
        /// parameter by name.
        #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct ControllerConfig {
            /// Parameter profile (default `paper_1khz_safe`).
            #[serde(default)]
            pub profile: Profile,
            /// Controller variant (default `full`).
            #[serde(default)]
            pub variant: Variant,
            /// A joint-module program instead of the built-in controller: the program and its
            /// arguments (a program path with a `/` and arguments naming existing files are
            /// relative to the config file; a bare name is looked up in `PATH`). Default: none.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub command: Option<Vec<String>>,
            /// The program's parameters, handed to it unchanged as JSON (with `command` or
            /// `program`). Default: an empty table.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub params: Option<serde_json::Map<String, serde_json::Value>>,
            /// On a remote host (`host = ...`): the name of an entry of that host's allow list
            /// (`mrm host --allow NAME=COMMAND`), the module program to run there. Default: none.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub program: Option<String>,
            /// With `program`: the terms it logs, in order (names, or `{ name, held }` tables);
            /// the host checks that the program declares exactly these before it runs it.
            /// Default: none.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub terms: Option<Vec<TermSpec>>,
            $(
                $(#[doc = $doc])*
                #[serde(default, skip_serializing_if = "Option::is_none")]
                pub $name: Option<$ty>,
            )*
        }

        impl ControllerConfig {
            /// Writes every override into `params`.
            pub fn apply_overrides(&self, params: &mut ControllerParams) {
                $( if let Some(v) = self.$name { params.$name = v; } )*
            }

            /// Names of the parameters this config overrides.
            pub fn overridden(&self) -> Vec<&'static str> {
                let mut v = Vec::new();
                $( if self.$name.is_some() { v.push(stringify!($name)); } )*
                v
            }
        }

        impl ControllerParams {
            /// Every parameter as (name, value) text, in declaration order (for `mrm validate`).
            pub fn describe(&self) -> Vec<(&'static str, String)> {
                vec![ $( (stringify!($name), format!("{:?}", self.$name)), )* ]
            }
        }
    };
}

controller_params! {
    /// Rotor inertia I_m, kg m^2 (default: the module's data-sheet value).
    rotor_inertia_kgm2: f64,
    /// Gear ratio gamma (default: the module's).
    gear_ratio: f64,
    /// Estimated viscous friction f_b_hat, N m s/rad (eq. 2).
    friction_viscous_nm_s_per_rad: f64,
    /// Estimated Coulomb friction f_c_hat, N m.
    friction_coulomb_nm: f64,
    /// Estimated Stribeck friction f_s_hat, N m.
    friction_stribeck_nm: f64,
    /// Estimated Stribeck shape f_tau_hat, s^2/rad^2.
    friction_stribeck_shape_s2_per_rad2: f64,
    /// Filtered-error weight alpha_e of eq. (10), 1/s.
    alpha_e_per_s: f64,
    /// Bound rho_fp of the position-dependent friction (eq. 24), N m.
    rho_fp_nm: f64,
    /// Boundary layer eps_ifu of eq. (24), rad/s.
    eps_fu_rad_s: f64,
    /// Gains eps_ifc of eq. (25) per regressor component (units make Y_n^2 eps_n s a torque).
    eps_fc: [f64; 4],
    /// Bounds rho_Fivn of eq. (26): [N m s/rad, N m, N m, s^2/rad^2].
    rho_fv: [f64; 4],
    /// Boundary layers eps_ifvn of eq. (26), in units of Y_n s.
    eps_fv: [f64; 4],
    /// Reading of eq. (25) (reading A2, docs/controller.md).
    eq25_reading: Eq25Reading,
    /// Bound rho_Uiv of eq. (30), N m.
    rho_uv_nm: f64,
    /// Outer gain eps_iUs of eq. (30), N m s/rad.
    eps_us_gain: f64,
    /// Inner weight eps_iUs of eq. (30) (integral rate and saturation argument), 1/s.
    eps_us_weight: f64,
    /// Boundary layer eps_iUB of eq. (30), in units of eps_us_weight * s.
    eps_ub: f64,
    /// Bound rho_Viv of eq. (31), N m.
    rho_vv_nm: f64,
    /// Outer gain eps_iVs of eq. (31), N m s/rad.
    eps_vs_gain: f64,
    /// Inner weight eps_iVs of eq. (31), 1/s.
    eps_vs_weight: f64,
    /// Boundary layer eps_iVB of eq. (31).
    eps_vb: f64,
    /// Scale of the whole robust term u2 of eq. (32) (every rho and eps gain of eqs. 23-31
    /// together; the boundary layers unchanged). 1 = the paper; < 1 weakens it for the ADP study.
    robust_gain_scale: f64,
    /// State weight Q of eq. (9), 1/(rad/s)^2 per unit cost.
    q_weight: f64,
    /// Control weight R of eq. (9), 1/(N m)^2 per unit cost.
    r_weight: f64,
    /// Disturbance attenuation gamma_p of eq. (9), (cost)^0.5 per rad/s^2.
    gamma_p: f64,
    /// Critic learning rate alpha_c of eq. (40), 1/s.
    critic_rate: f64,
    /// u-action NN learning rate alpha_a of eq. (44), 1/s.
    actor_rate: f64,
    /// p-action NN learning rate alpha_p of eq. (45), 1/s.
    disturbance_rate: f64,
    /// Critic basis (reading A5, docs/controller.md).
    basis: BasisKind,
    /// Scale c of the polynomial basis `(s/c)^{2k}`, rad/s.
    basis_scale_rad_s: f64,
    /// Centres of the Gaussian RBF basis, rad/s.
    rbf_centers_rad_s: [f64; 5],
    /// Width w of the Gaussian RBF basis, rad/s.
    rbf_width_rad_s: f64,
    /// Initial critic weights w_c(0) (Table 1 text: zero).
    critic_initial_weights: [f64; 5],
    /// Source of s_dot in eq. (40) (reading A6, docs/controller.md).
    s_dot_source: SDotSource,
    /// What u3 the control law applies (reading A7, docs/controller.md).
    u3_source: U3Source,
    /// Which control enters the cost (reading A9, docs/controller.md).
    cost_input: CostInput,
    /// Probing signal amplitude per sinusoid, N m (0 = off).
    probing_amplitude_nm: f64,
    /// Probing frequencies, Hz (0 entries unused).
    probing_frequencies_hz: [f64; 4],
    /// Probing window start, s.
    probing_start_s: f64,
    /// Probing window end, s.
    probing_end_s: f64,
    /// Sign source of the friction feed-forward and regressor (reading A13, docs/controller.md).
    friction_sign: FrictionSign,
    /// Cutoff of the velocity estimator's low-pass (used when the module gives no velocity), Hz.
    velocity_filter_hz: f64,
    /// Gain K of the PD + torque-feedback baseline `u1 - K s`, N m s/rad.
    pd_gain_nm_s_per_rad: f64,
}

/// The constants `delta_s`, `delta_Omega`, `delta_p` of the Lyapunov function of eq. (47).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LyapunovConstants {
    /// Weight of `s^T s`.
    pub delta_s: f64,
    /// Weight of the value function `J(s)`.
    pub delta_omega: f64,
    /// Weight of the disturbance energy.
    pub delta_p: f64,
}

impl ControllerParams {
    /// B = 1 / (I_m gamma), rad/s^2 per N m (eq. 7).
    pub fn input_gain(&self) -> f64 {
        1.0 / (self.rotor_inertia_kgm2 * self.gear_ratio)
    }

    /// Checks every parameter; returns the offending name and why.
    pub fn validate(&self) -> Result<(), InvalidParameter> {
        let positive = [
            ("rotor_inertia_kgm2", self.rotor_inertia_kgm2),
            ("gear_ratio", self.gear_ratio),
            ("alpha_e_per_s", self.alpha_e_per_s),
            ("eps_fu_rad_s", self.eps_fu_rad_s),
            ("eps_ub", self.eps_ub),
            ("eps_vb", self.eps_vb),
            ("eps_us_weight", self.eps_us_weight),
            ("eps_vs_weight", self.eps_vs_weight),
            ("r_weight", self.r_weight),
            ("gamma_p", self.gamma_p),
            ("basis_scale_rad_s", self.basis_scale_rad_s),
            ("rbf_width_rad_s", self.rbf_width_rad_s),
            ("velocity_filter_hz", self.velocity_filter_hz),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(InvalidParameter::new(k, format!("must be a finite number > 0, got {v}")));
            }
        }
        let non_negative = [
            ("friction_viscous_nm_s_per_rad", self.friction_viscous_nm_s_per_rad),
            ("friction_coulomb_nm", self.friction_coulomb_nm),
            ("friction_stribeck_nm", self.friction_stribeck_nm),
            ("friction_stribeck_shape_s2_per_rad2", self.friction_stribeck_shape_s2_per_rad2),
            ("rho_fp_nm", self.rho_fp_nm),
            ("rho_uv_nm", self.rho_uv_nm),
            ("eps_us_gain", self.eps_us_gain),
            ("rho_vv_nm", self.rho_vv_nm),
            ("eps_vs_gain", self.eps_vs_gain),
            ("robust_gain_scale", self.robust_gain_scale),
            ("q_weight", self.q_weight),
            ("critic_rate", self.critic_rate),
            ("actor_rate", self.actor_rate),
            ("disturbance_rate", self.disturbance_rate),
            ("probing_amplitude_nm", self.probing_amplitude_nm),
            ("pd_gain_nm_s_per_rad", self.pd_gain_nm_s_per_rad),
        ];
        for (k, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(InvalidParameter::new(k, format!("must be a finite number >= 0, got {v}")));
            }
        }
        for (k, arr, strict) in [("eps_fc", self.eps_fc, false), ("rho_fv", self.rho_fv, false), ("eps_fv", self.eps_fv, true)] {
            for (n, v) in arr.iter().enumerate() {
                if !(v.is_finite() && (*v > 0.0 || (!strict && *v == 0.0))) {
                    return Err(InvalidParameter::new(
                        k,
                        format!("entry {} must be a finite number {} 0, got {v}", n + 1, if strict { ">" } else { ">=" }),
                    ));
                }
            }
        }
        if self.rbf_centers_rad_s.iter().any(|v| !v.is_finite()) {
            return Err(InvalidParameter::new("rbf_centers_rad_s", "entries must be finite"));
        }
        if self.critic_initial_weights.iter().any(|v| !v.is_finite()) {
            return Err(InvalidParameter::new("critic_initial_weights", "entries must be finite"));
        }
        if self.probing_frequencies_hz.iter().any(|f| !(f.is_finite() && *f >= 0.0)) {
            return Err(InvalidParameter::new("probing_frequencies_hz", "entries must be finite and >= 0"));
        }
        if !(self.probing_start_s.is_finite() && self.probing_end_s.is_finite() && self.probing_end_s >= self.probing_start_s) {
            return Err(InvalidParameter::new(
                "probing_end_s",
                format!("window [{}, {}] s is empty or not finite", self.probing_start_s, self.probing_end_s),
            ));
        }
        Ok(())
    }

    /// for any positive Q and R: eq. (49) can always be met (reading A12).
    pub fn lyapunov_constants(&self, delta_omega: f64) -> LyapunovConstants {
        let im_gamma = self.rotor_inertia_kgm2 * self.gear_ratio;
        let largest = (self.q_weight * delta_omega / 2.0).min(self.r_weight * delta_omega * im_gamma * im_gamma);
        let delta_s = 0.5 * largest;
        LyapunovConstants { delta_s, delta_omega, delta_p: delta_omega + delta_s / (self.gamma_p * self.gamma_p) }
    }

    /// Whether `c` satisfies the stability condition of eq. (49).
    pub fn satisfies_eq49(&self, c: &LyapunovConstants) -> bool {
        let im_gamma = self.rotor_inertia_kgm2 * self.gear_ratio;
        c.delta_s > 0.0
            && c.delta_omega > 0.0
            && c.delta_p >= c.delta_omega
            && self.q_weight >= 2.0 * c.delta_s / c.delta_omega
            && self.r_weight >= c.delta_s / (c.delta_omega * im_gamma * im_gamma)
            && c.delta_p >= c.delta_omega + c.delta_s / (self.gamma_p * self.gamma_p)
    }

    /// `s_dot = f + B u3 + p`: `B^2 / R > 1 / gamma_p^2` (docs/paper.md §5, property 9).
    pub fn saddle_point_exists(&self) -> bool {
        let b = self.input_gain();
        b * b / self.r_weight > 1.0 / (self.gamma_p * self.gamma_p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mnm_reading_gives_the_notes_numbers() {
        let p = ControllerParams::profile(Profile::Paper, PaperTable::IM_KGM2, PaperTable::GEAR);
        assert!((p.input_gain() - 833.333).abs() < 1e-3, "B = {}", p.input_gain());
        assert_eq!(p.friction_coulomb_nm, 0.030);
        // Smooth feedback gain ~11-12 mNm s/rad (reading A1, docs/controller.md): 2 eps_fc + rho_U eps/eps_B + ...
        let smooth = 2.0 * p.eps_fc[1]
            + p.rho_uv_nm * p.eps_us_weight / p.eps_ub
            + p.rho_vv_nm * p.eps_vs_weight / p.eps_vb
            + p.rho_fp_nm / p.eps_fu_rad_s
            + p.eps_us_gain
            + p.eps_vs_gain;
        assert!((smooth - 0.0119).abs() < 2e-4, "smooth gain {smooth}");
        assert!(p.validate().is_ok());
    }

    #[test]
    fn the_safe_profile_only_widens_the_friction_layers() {
        let a = ControllerParams::profile(Profile::Paper, PaperTable::IM_KGM2, PaperTable::GEAR);
        let mut b = ControllerParams::profile(Profile::Paper1khzSafe, PaperTable::IM_KGM2, PaperTable::GEAR);
        assert_eq!(b.eps_fv[..3], [0.15; 3]);
        assert!((b.eps_fv[3] - 0.15e-3).abs() < 1e-15, "{}", b.eps_fv[3]);
        b.eps_fv = a.eps_fv;
        assert_eq!(a, b);
    }

    #[test]
    fn the_module_rule_gives_the_paper_values_for_the_paper_module() {
        let paper = ControllerParams::profile(Profile::Paper1khzSafe, PaperTable::IM_KGM2, PaperTable::GEAR);
        assert_eq!(ControllerParams::for_module(Profile::ModuleScaled, ModuleRating::PAPER), paper);
    }

    /// The in-layer and closed-loop rates the rule promises to keep, for a module 8.6 x the
    /// torque and 66 x the inertia of the paper's (a Harmonic Drive SHA32 at 1:101).
    #[test]
    fn the_module_rule_keeps_every_rate_and_every_relative_bound() {
        let paper = ControllerParams::for_module(Profile::ModuleScaled, ModuleRating::PAPER);
        let m =
            ModuleRating { rotor_inertia_kgm2: 8.0 / (101.0 * 101.0), gear_ratio: 101.0, motor_torque_limit_nm: 433.0 / 101.0 };
        let p = ControllerParams::for_module(Profile::ModuleScaled, m);
        let (b0, b1) = (paper.input_gain(), p.input_gain());
        let kt = m.torque_scale();
        let same = |a: f64, b: f64, what: &str| assert!((a / b - 1.0).abs() < 1e-12, "{what}: {a} vs {b}");
        // Closed-loop rates B x gain.
        same(b0 * paper.eps_us_gain, b1 * p.eps_us_gain, "eps_us_gain rate");
        same(b0 * paper.eps_fc[1], b1 * p.eps_fc[1], "eps_fc2 rate");
        same(
            b0 * paper.rho_uv_nm * paper.eps_us_weight / paper.eps_ub,
            b1 * p.rho_uv_nm * p.eps_us_weight / p.eps_ub,
            "eq. 30 layer",
        );
        same(b0 * paper.rho_fp_nm / paper.eps_fu_rad_s, b1 * p.rho_fp_nm / p.eps_fu_rad_s, "eq. 24 layer");
        for n in 0..3 {
            same(b0 * paper.rho_fv[n] / paper.eps_fv[n], b1 * p.rho_fv[n] / p.eps_fv[n], "eq. 26 layer");
        }
        // Y_4 = f_s qd^2 e sgn is a torque: its layer and gain use the scaled f_s.
        let y4 = |q: &ControllerParams| q.friction_stribeck_nm;
        same(
            b0 * paper.rho_fv[3] * y4(&paper).powi(2) / paper.eps_fv[3],
            b1 * p.rho_fv[3] * y4(&p).powi(2) / p.eps_fv[3],
            "eq. 26 Y4",
        );
        same(b0 * paper.eps_fc[3] * y4(&paper).powi(2), b1 * p.eps_fc[3] * y4(&p).powi(2), "eq. 25 Y4");
        // The ADP gain B^2 / R and the saddle-point condition.
        same(b0 * b0 / paper.r_weight, b1 * b1 / p.r_weight, "B^2/R");
        assert_eq!(p.saddle_point_exists(), paper.saddle_point_exists());
        // Torque bounds relative to the module's torque.
        same(paper.rho_fv[1] / 0.5, p.rho_fv[1] / m.motor_torque_limit_nm, "rho_Fiv2 / limit");
        same(paper.friction_coulomb_nm * kt, p.friction_coulomb_nm, "f_c");
        assert!(p.validate().is_ok());
    }

    #[test]
    fn overrides_replace_only_the_named_parameters() {
        let cfg = ControllerConfig { r_weight: Some(5.0), eps_fv: Some([0.2; 4]), ..Default::default() };
        let mut p = ControllerParams::profile(cfg.profile, 1.2e-5, 100.0);
        let before = p;
        cfg.apply_overrides(&mut p);
        assert_eq!(p.r_weight, 5.0);
        assert_eq!(p.eps_fv, [0.2; 4]);
        assert_eq!(p.alpha_e_per_s, before.alpha_e_per_s);
        assert_eq!(cfg.overridden(), vec!["eps_fv", "r_weight"], "declaration order");
    }
}
