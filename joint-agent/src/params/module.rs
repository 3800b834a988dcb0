//! The joint module a controller runs on, and the rule that carries parameters tuned for the
//! paper's module over to another one (docs/controller.md, "Controller parameters from the
//! module").

use super::{ControllerParams, Profile};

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

impl ControllerParams {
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
}
