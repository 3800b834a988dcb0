//! Table 1 of the paper as printed, the values it does not give (documented assumptions), and
//! the profiles built from them.

use super::{BasisKind, ControllerParams, CostInput, Eq25Reading, FrictionSign, ModuleRating, Profile, SDotSource, U3Source};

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
}
