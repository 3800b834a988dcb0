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

/// What the scaling rule of [`ControllerParams::scaled_to_module`] reads of a joint module.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModuleRating {
    /// Rotor inertia I_m, kg m^2.
    pub rotor_inertia_kgm2: f64,
    /// Gear ratio gamma.
    pub gear_ratio: f64,
    /// Motor-side torque limit, N m.
    pub motor_torque_limit_nm: f64,
}

impl ModuleRating {
    /// The paper's module: I_m = 1.2e-5 kg m^2, gamma = 100 (Table 1) and the assumed motor
    /// limit of 0.5 N m (`configs/paper_2dof.toml`).
    pub const PAPER: ModuleRating = ModuleRating { rotor_inertia_kgm2: 1.2e-5, gear_ratio: 100.0, motor_torque_limit_nm: 0.5 };

    /// Torque scale `k_tau`: this module's motor torque limit over the paper module's.
    pub fn torque_scale(&self) -> f64 {
        self.motor_torque_limit_nm / Self::PAPER.motor_torque_limit_nm
    }

    /// Inertia scale `k_J = (I_m gamma) / (I_m gamma)_paper` = `B_paper / B` (B of eq. 7).
    pub fn inertia_scale(&self) -> f64 {
        (self.rotor_inertia_kgm2 * self.gear_ratio) / (Self::PAPER.rotor_inertia_kgm2 * Self::PAPER.gear_ratio)
    }
}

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

/// Table 1 of the paper, as printed (numbers only; torque-like entries in the paper's unit).
#[derive(Clone, Copy, Debug)]
pub struct PaperTable;

impl PaperTable {
    /// f_b_hat (mNm s/rad).
    pub const FB: f64 = 12.0;
    /// f_c_hat (mNm).
    pub const FC: f64 = 30.0;
    /// f_s_hat (mNm).
    pub const FS: f64 = 40.0;
    /// f_tau_hat (s^2/rad^2).
    pub const FTAU: f64 = 20.0;
    /// gamma.
    pub const GEAR: f64 = 100.0;
    /// I_m = 120 g cm^2 in kg m^2.
    pub const IM_KGM2: f64 = 120.0e-7;
    /// rho_Fiv1..4.
    pub const RHO_FV: [f64; 4] = [30.0, 60.0, 80.0, 50.0];
    /// rho_dsi (mNm), rho_dci (mNm): assumption bounds, not used by the law.
    pub const RHO_DS: f64 = 10.0;
    /// rho_dci (mNm).
    pub const RHO_DC: f64 = 50.0;
    /// rho_Viv.
    pub const RHO_VV: f64 = 2.3;
    /// rho_fp.
    pub const RHO_FP: f64 = 0.5;
    /// rho_Uiv.
    pub const RHO_UV: f64 = 2.6;
    /// alpha_e.
    pub const ALPHA_E: f64 = 0.5;
    /// eps_ifu.
    pub const EPS_FU: f64 = 0.1;
    /// eps_ifc.
    pub const EPS_FC: f64 = 1.0;
    /// alpha_c, alpha_p, alpha_a.
    pub const LEARNING_RATE: f64 = 0.8;
    /// eps_ifv1..4.
    pub const EPS_FV: f64 = 0.01;
    /// gamma_p.
    pub const GAMMA_P: f64 = 1.87;
    /// eps_iUs, eps_iVs.
    pub const EPS_S: f64 = 0.02;
    /// eps_iUB, eps_iVB.
    pub const EPS_B: f64 = 0.02;
}

/// Defaults the paper does not give (documented assumptions).
pub mod assumed {
    /// Q: weight of s^2 in the cost.
    pub const Q_WEIGHT: f64 = 1.0;
    /// R: weight of u3^2 (N m^-2). Chosen a priori so that the analytic weight of the scalar
    /// residual game with the robust term's smooth damping (~10 1/s) would give an ADP gain
    /// B K3 of ~26 1/s, inside the 1 kHz bound B K3 T <~ 0.5 (docs/paper.md §3). Measured,
    /// the critic learns ~1.7 % of that weight and B K3 is ~0.17 1/s: at this R the ADP term
    /// plays no measurable part (docs/controller.md, "Decisions the paper leaves open").
    pub const R_WEIGHT: f64 = 1000.0;
    /// Width of the 1 kHz-safe friction boundary layers eps_fv1..3 (docs/paper.md §3).
    pub const SAFE_EPS_FV: f64 = 0.15;
    /// Velocity estimator cutoff, Hz (docs/paper.md §4: a 100 Hz filter).
    pub const VELOCITY_FILTER_HZ: f64 = 100.0;
    /// PD baseline gain: the robust law's smooth gain in the mNm reading (~12 mNm s/rad).
    pub const PD_GAIN_NM_S_PER_RAD: f64 = 0.012;
}

impl ControllerParams {
    /// Table 1 with every torque-like number multiplied by `torque_value` (1e-3 for the mNm
    /// reading, 1.0 for the N m reading), in SI units. The rotor inertia and gear ratio are the
    /// module's (Table 1: 1.2e-5 kg m^2, 100). Q, R and the PD gain are not in the table: they
    /// are the SI values of [`assumed`] in both readings.
    pub fn from_table(torque_value: f64, rotor_inertia_kgm2: f64, gear_ratio: f64) -> ControllerParams {
        let t = torque_value;
        let fs = PaperTable::FS * t;
        ControllerParams {
            rotor_inertia_kgm2,
            gear_ratio,
            friction_viscous_nm_s_per_rad: PaperTable::FB * t,
            friction_coulomb_nm: PaperTable::FC * t,
            friction_stribeck_nm: fs,
            friction_stribeck_shape_s2_per_rad2: PaperTable::FTAU,
            alpha_e_per_s: PaperTable::ALPHA_E,
            rho_fp_nm: PaperTable::RHO_FP * t,
            eps_fu_rad_s: PaperTable::EPS_FU,
            // Y = [qd, sgn, e sgn, -f_s qd^2 e sgn]: Y_4 is torque-like, so eps_fc,4 scales
            // as 1/torque for Y_4^2 eps_fc,4 s to be a torque.
            eps_fc: [PaperTable::EPS_FC * t, PaperTable::EPS_FC * t, PaperTable::EPS_FC * t, PaperTable::EPS_FC / t],
            rho_fv: [PaperTable::RHO_FV[0] * t, PaperTable::RHO_FV[1] * t, PaperTable::RHO_FV[2] * t, PaperTable::RHO_FV[3]],
            // Y_4 s is torque-like; Y_1..3 s are not.
            eps_fv: [PaperTable::EPS_FV, PaperTable::EPS_FV, PaperTable::EPS_FV, PaperTable::EPS_FV * t],
            eq25_reading: Eq25Reading::Regressor,
            rho_uv_nm: PaperTable::RHO_UV * t,
            eps_us_gain: PaperTable::EPS_S * t,
            eps_us_weight: PaperTable::EPS_S,
            eps_ub: PaperTable::EPS_B,
            rho_vv_nm: PaperTable::RHO_VV * t,
            eps_vs_gain: PaperTable::EPS_S * t,
            eps_vs_weight: PaperTable::EPS_S,
            eps_vb: PaperTable::EPS_B,
            robust_gain_scale: 1.0,
            q_weight: assumed::Q_WEIGHT,
            r_weight: assumed::R_WEIGHT,
            gamma_p: PaperTable::GAMMA_P,
            critic_rate: PaperTable::LEARNING_RATE,
            actor_rate: PaperTable::LEARNING_RATE,
            disturbance_rate: PaperTable::LEARNING_RATE,
            basis: BasisKind::EvenPolynomial,
            basis_scale_rad_s: 1.0,
            rbf_centers_rad_s: [-1.0, -0.5, 0.0, 0.5, 1.0],
            rbf_width_rad_s: 0.5,
            critic_initial_weights: [0.0; 5],
            s_dot_source: SDotSource::Model,
            u3_source: U3Source::Critic,
            cost_input: CostInput::U3,
            probing_amplitude_nm: 0.0,
            probing_frequencies_hz: [0.7, 1.9, 3.3, 5.1],
            probing_start_s: 0.0,
            probing_end_s: 8.0,
            friction_sign: FrictionSign::Measured,
            velocity_filter_hz: assumed::VELOCITY_FILTER_HZ,
            pd_gain_nm_s_per_rad: assumed::PD_GAIN_NM_S_PER_RAD,
        }
    }

    /// The parameters of a profile for a module with this rotor and gear.
    pub fn profile(profile: Profile, rotor_inertia_kgm2: f64, gear_ratio: f64) -> ControllerParams {
        match profile {
            Profile::Paper => ControllerParams::from_table(1e-3, rotor_inertia_kgm2, gear_ratio),
            Profile::PaperNm => ControllerParams::from_table(1.0, rotor_inertia_kgm2, gear_ratio),
            Profile::ModuleScaled => ControllerParams::for_module(
                profile,
                ModuleRating { rotor_inertia_kgm2, gear_ratio, motor_torque_limit_nm: ModuleRating::PAPER.motor_torque_limit_nm },
            ),
            Profile::Paper1khzSafe => {
                let mut p = ControllerParams::from_table(1e-3, rotor_inertia_kgm2, gear_ratio);
                let w = assumed::SAFE_EPS_FV;
                // eps_fv4 is torque-like (mNm reading): the same relative widening.
                p.eps_fv = [w, w, w, w * 1e-3];
                p
            }
        }
    }

    /// The parameters of `profile` for a joint with this module. Every profile but
    /// [`Profile::ModuleScaled`] reads only the rotor inertia and gear ratio.
    pub fn for_module(profile: Profile, module: ModuleRating) -> ControllerParams {
        match profile {
            Profile::ModuleScaled => ControllerParams::profile(
                Profile::Paper1khzSafe,
                ModuleRating::PAPER.rotor_inertia_kgm2,
                ModuleRating::PAPER.gear_ratio,
            )
            .scaled_to_module(module),
            other => ControllerParams::profile(other, module.rotor_inertia_kgm2, module.gear_ratio),
        }
    }

    /// Carries parameters tuned for the paper's module ([`ModuleRating::PAPER`]) over to
    /// `module` (docs/controller.md, "Controller parameters from the module"). With
    /// `k_tau` = [`ModuleRating::torque_scale`] and `k_J` = [`ModuleRating::inertia_scale`]:
    ///
    /// - the rotor inertia and gear ratio become the module's (so B = 1/(I_m gamma) is
    ///   divided by `k_J`);
    /// - torques, torque bounds and the friction estimates scale with the module's torque,
    ///   `x k_tau`: f_b, f_c, f_s (eq. 2), rho_fp (eq. 24), rho_Fiv1..3 (eq. 26), rho_Uiv (eq. 30),
    ///   rho_Viv (eq. 31): the uncertainty the robust law covers stays the same fraction of
    ///   what the module can do;
    /// - feedback gains (torque per rad/s of s) scale with `k_J`, so that every closed-loop
    ///   rate `B x gain` stays the paper's: eps_ifc1..3 (eq. 25), eps_iUs and eps_iVs outer
    ///   gains (eqs. 30, 31), the PD baseline gain, the probing amplitude (an acceleration);
    ///   eps_ifc4 by `k_J / k_tau^2` (its regressor Y_4 is a torque);
    /// - boundary layers are widened or narrowed so that each in-layer rate
    ///   `B rho Y^2 / eps` stays the paper's (the 1 kHz stability margin of docs/paper.md §3):
    ///   eps_ifu, eps_ifv1..3, eps_iUB, eps_iVB by `k_tau / k_J`; eps_ifv4 by `k_tau^2 / k_J`;
    /// - the cost weight R scales as `1 / k_J^2`, so that `B^2 / R` (the ADP gain and the
    ///   saddle-point condition of eq. 49) is unchanged; Q, gamma_p, the learning rates, the
    ///   critic basis and alpha_e are rates or weights in rad/s and do not change.
    ///
    /// For the paper's module `k_tau = k_J = 1` and nothing changes.
    pub fn scaled_to_module(&self, module: ModuleRating) -> ControllerParams {
        let kt = module.torque_scale();
        let kj = module.inertia_scale();
        let layer = kt / kj;
        let mut p = *self;
        p.rotor_inertia_kgm2 = module.rotor_inertia_kgm2;
        p.gear_ratio = module.gear_ratio;
        p.friction_viscous_nm_s_per_rad *= kt;
        p.friction_coulomb_nm *= kt;
        p.friction_stribeck_nm *= kt;
        p.rho_fp_nm *= kt;
        p.rho_fv = [p.rho_fv[0] * kt, p.rho_fv[1] * kt, p.rho_fv[2] * kt, p.rho_fv[3]];
        p.rho_uv_nm *= kt;
        p.rho_vv_nm *= kt;
        p.eps_fc = [p.eps_fc[0] * kj, p.eps_fc[1] * kj, p.eps_fc[2] * kj, p.eps_fc[3] * kj / (kt * kt)];
        p.eps_us_gain *= kj;
        p.eps_vs_gain *= kj;
        p.pd_gain_nm_s_per_rad *= kj;
        p.probing_amplitude_nm *= kj;
        p.eps_fu_rad_s *= layer;
        p.eps_fv = [p.eps_fv[0] * layer, p.eps_fv[1] * layer, p.eps_fv[2] * layer, p.eps_fv[3] * kt * kt / kj];
        p.eps_ub *= layer;
        p.eps_vb *= layer;
        p.r_weight /= kj * kj;
        p
    }

    /// The same controller expressed with another torque unit: every torque-like quantity
    /// divided by `unit_nm` (e.g. 1e-3 to work in mNm). Inputs (`tau_s`) and outputs then
    /// are in that unit too; the physical torque is unchanged.
    pub fn in_torque_unit(&self, unit_nm: f64) -> ControllerParams {
        let k = 1.0 / unit_nm;
        let mut p = *self;
        p.rotor_inertia_kgm2 *= k; // N m s^2 -> unit s^2
        p.friction_viscous_nm_s_per_rad *= k;
        p.friction_coulomb_nm *= k;
        p.friction_stribeck_nm *= k;
        p.rho_fp_nm *= k;
        p.eps_fc = [p.eps_fc[0] * k, p.eps_fc[1] * k, p.eps_fc[2] * k, p.eps_fc[3] / k];
        p.rho_fv = [p.rho_fv[0] * k, p.rho_fv[1] * k, p.rho_fv[2] * k, p.rho_fv[3]];
        p.eps_fv[3] *= k;
        p.rho_uv_nm *= k;
        p.eps_us_gain *= k;
        p.rho_vv_nm *= k;
        p.eps_vs_gain *= k;
        p.r_weight /= k * k;
        p.probing_amplitude_nm *= k;
        p.pd_gain_nm_s_per_rad *= k;
        p
    }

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

    /// Constants of the paper's Lyapunov function (eq. 47) that satisfy its stability
    /// condition (eq. 49) for a chosen `delta_omega` (> 0; the paper leaves it free):
    /// `delta_s` is half the largest value the first two conditions allow
    /// (`Q >= 2 delta_s / delta_Omega`, `R >= delta_s / (delta_Omega I_m^2 gamma^2)`), and
    /// `delta_p = delta_Omega + delta_s / gamma_p^2` meets the third with equality. Positive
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

    /// The existence condition of the zero-sum game's saddle point for the residual system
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
