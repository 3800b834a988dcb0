//! Tests of the controller's parameters: the mNm reading of Table 1 (A1), the change of torque
//! unit, the carry-over to another module (`scaled_to_module`) and `validate`, each checked
//! against what it must preserve (physical torque, closed-loop rates), not against its own code.

use joint_agent::params::{BasisKind, ControllerParams, ModuleRating, PaperTable, Profile, Variant, assumed};
use joint_agent::{JointController, LocalInput, ReferenceSample};

const IM: f64 = PaperTable::IM_KGM2;
const GEAR: f64 = PaperTable::GEAR;

fn input(q: f64, qd: f64, tau_s: f64, t: f64) -> LocalInput {
    let reference = ReferenceSample {
        position_rad: 0.6 * (0.8 * t).sin(),
        velocity_rad_s: 0.48 * (0.8 * t).cos(),
        acceleration_rad_s2: -0.384 * (0.8 * t).sin(),
    };
    LocalInput {
        time_s: t,
        encoder_position_rad: q,
        velocity_rad_s: qd,
        torque_sensor_nm: tau_s,
        reference,
        ..Default::default()
    }
}

/// A trajectory far from the reference (|e| up to 0.9 rad, |qd| up to 2.2 rad/s), where the
/// fourth regressor entry `Y_4 = -f_s qd^2 e sgn(qd)` and its gains `eps_fc,4`, `rho_fv,4`,
/// `eps_fv,4` (the torque-like ones, A1) change the torque.
fn far_state(k: usize) -> (f64, f64, f64, f64) {
    let t = k as f64 * 1e-3;
    let q = 0.6 * (0.8 * t).sin() + 0.9 * (2.3 * t).sin();
    let qd = 2.2 * (1.7 * t).cos();
    let tau_s = 1.5 + 0.8 * (3.0 * t).sin();
    (t, q, qd, tau_s)
}

/// Runs `a` (SI) and `b` (torque unit `unit_nm`) side by side; returns the largest relative
/// difference of the physical torque.
fn largest_torque_mismatch(a: ControllerParams, b: ControllerParams, unit_nm: f64) -> f64 {
    largest_torque_mismatch_of(Variant::Full, a, b, unit_nm)
}

fn largest_torque_mismatch_of(variant: Variant, a: ControllerParams, b: ControllerParams, unit_nm: f64) -> f64 {
    let mut ca = JointController::new(a, variant);
    let mut cb = JointController::new(b, variant);
    let mut worst: f64 = 0.0;
    for k in 0..2000 {
        let (t, q, qd, tau_s) = far_state(k);
        let oa = ca.step(&input(q, qd, tau_s, t), 1e-3);
        let ob = cb.step(&input(q, qd, tau_s / unit_nm, t), 1e-3);
        worst = worst.max((oa.torque_nm - ob.torque_nm * unit_nm).abs() / oa.torque_nm.abs().max(1e-3));
    }
    worst
}

/// Guard: on `far_state` the Y_4 gains are not negligible (else the unit tests below are
/// vacuous for them). Doubling any of them moves the torque by more than 1e-7 relative.
#[test]
fn the_far_trajectory_exercises_the_y4_gains() {
    let base = ControllerParams::profile(Profile::Paper, IM, GEAR);
    for change in [
        (|p: &mut ControllerParams| p.eps_fc[3] *= 2.0) as fn(&mut ControllerParams),
        |p| p.rho_fv[3] *= 2.0,
        |p| p.eps_fv[3] *= 2.0,
    ] {
        let mut changed = base;
        change(&mut changed);
        assert!(largest_torque_mismatch(base, changed, 1.0) > 1e-7);
    }
}

/// Reading A1: Table 1's numbers are mNm. A controller computed *in mNm* with Table 1's raw
/// numbers (rotor inertia in mNm s^2, tau_s in mNm) gives the same physical torque as the SI
/// `paper` profile, to round-off: the SI conversion of `from_table` is the mNm reading,
/// including the torque-like fourth entries.
#[test]
fn table_1_computed_in_mnm_gives_the_paper_profile_torque() {
    let si = ControllerParams::profile(Profile::Paper, IM, GEAR);
    // Raw Table 1 numbers in a world whose torque unit is the mNm.
    let mut raw = ControllerParams::from_table(1.0, IM * 1e3, GEAR);
    raw.r_weight = assumed::R_WEIGHT * 1e-6; // 1/(N m)^2 -> 1/(mNm)^2
    raw.pd_gain_nm_s_per_rad = assumed::PD_GAIN_NM_S_PER_RAD * 1e3;
    let mismatch = largest_torque_mismatch(si, raw, 1e-3);
    assert!(mismatch < 1e-9, "relative torque mismatch {mismatch}");
}

/// Property 10 on the far trajectory: `in_torque_unit` keeps the physical torque when the
/// Y_4 terms matter (the near-reference trajectory of p10 barely excites them).
#[test]
fn changing_the_torque_unit_keeps_the_physical_torque_far_from_the_reference() {
    for profile in [Profile::Paper, Profile::Paper1khzSafe] {
        let mut si = ControllerParams::profile(profile, IM, GEAR);
        si.probing_amplitude_nm = 0.003;
        for unit in [1e-3, 1e-6, 10.0] {
            // Not adp_only: without the robust term its critic, probed on this trajectory, grows
            // by 1e5 in 0.2 s and amplifies round-off exponentially (docs/testing.md).
            for variant in [Variant::Full, Variant::RobustOnly, Variant::PdTorqueFeedback, Variant::NoTorqueFeedback] {
                let mismatch = largest_torque_mismatch_of(variant, si, si.in_torque_unit(unit), unit);
                assert!(mismatch < 1e-9, "{profile:?} {variant:?}, unit {unit} N m: relative mismatch {mismatch}");
            }
        }
    }
}

/// A module with twice the paper's motor torque and `k_J` = 6 (rotor 3x, gear 2x).
const BIG: ModuleRating = ModuleRating { rotor_inertia_kgm2: 3.6e-5, gear_ratio: 200.0, motor_torque_limit_nm: 1.0 };

/// `scaled_to_module` keeps every closed-loop rate of the paper's tuning: the smooth gains
/// (`B x gain`), every in-layer rate (`B rho / eps`, with `Y_4 ~ k_tau` for the fourth
/// entries), the ADP scale `B^2 / R`; bounds and friction estimates follow the module's torque.
#[test]
fn module_scaling_keeps_every_closed_loop_rate() {
    let paper = ControllerParams::profile(Profile::Paper1khzSafe, IM, GEAR);
    let big = ControllerParams::for_module(Profile::ModuleScaled, BIG);
    let (kt, kj) = (BIG.torque_scale(), BIG.inertia_scale());
    assert!((kt - 2.0).abs() < 1e-12 && (kj - 6.0).abs() < 1e-12);
    let (b0, b1) = (paper.input_gain(), big.input_gain());
    assert!((b1 - 1.0 / (BIG.rotor_inertia_kgm2 * BIG.gear_ratio)).abs() < 1e-9 * b1);
    let same = |what: &str, x0: f64, x1: f64| {
        assert!((x0 - x1).abs() <= 1e-12 * x0.abs().max(1e-300), "{what}: {x0} (paper) vs {x1} (module)");
    };
    // Torques, bounds, friction estimates: x k_tau.
    for (what, x0, x1) in [
        ("f_b", paper.friction_viscous_nm_s_per_rad, big.friction_viscous_nm_s_per_rad),
        ("f_c", paper.friction_coulomb_nm, big.friction_coulomb_nm),
        ("f_s", paper.friction_stribeck_nm, big.friction_stribeck_nm),
        ("rho_fp", paper.rho_fp_nm, big.rho_fp_nm),
        ("rho_fv1", paper.rho_fv[0], big.rho_fv[0]),
        ("rho_fv2", paper.rho_fv[1], big.rho_fv[1]),
        ("rho_fv3", paper.rho_fv[2], big.rho_fv[2]),
        ("rho_Uv", paper.rho_uv_nm, big.rho_uv_nm),
        ("rho_Vv", paper.rho_vv_nm, big.rho_vv_nm),
    ] {
        same(what, kt * x0, x1);
    }
    // rho_fv4 bounds a factor of Y_4 (itself a torque): dimensionless, unchanged.
    same("rho_fv4", paper.rho_fv[3], big.rho_fv[3]);
    // Smooth gains: B x gain unchanged; eps_fc,4 multiplies Y_4^2 ~ k_tau^2.
    for n in 0..3 {
        same("B eps_fc", b0 * paper.eps_fc[n], b1 * big.eps_fc[n]);
    }
    same("B eps_fc4 Y4^2", b0 * paper.eps_fc[3], b1 * big.eps_fc[3] * kt * kt);
    same("B eps_Us gain", b0 * paper.eps_us_gain, b1 * big.eps_us_gain);
    same("B eps_Vs gain", b0 * paper.eps_vs_gain, b1 * big.eps_vs_gain);
    same("B K_pd", b0 * paper.pd_gain_nm_s_per_rad, b1 * big.pd_gain_nm_s_per_rad);
    // In-layer rates B rho / eps.
    same("B rho_fp / eps_fu", b0 * paper.rho_fp_nm / paper.eps_fu_rad_s, b1 * big.rho_fp_nm / big.eps_fu_rad_s);
    for n in 0..3 {
        same("B rho_fv / eps_fv", b0 * paper.rho_fv[n] / paper.eps_fv[n], b1 * big.rho_fv[n] / big.eps_fv[n]);
    }
    same("B rho_fv4 Y4^2 / eps_fv4", b0 * paper.rho_fv[3] / paper.eps_fv[3], b1 * big.rho_fv[3] * kt * kt / big.eps_fv[3]);
    same(
        "B rho_Uv eps_Us / eps_UB",
        b0 * paper.rho_uv_nm * paper.eps_us_weight / paper.eps_ub,
        b1 * big.rho_uv_nm * big.eps_us_weight / big.eps_ub,
    );
    same(
        "B rho_Vv eps_Vs / eps_VB",
        b0 * paper.rho_vv_nm * paper.eps_vs_weight / paper.eps_vb,
        b1 * big.rho_vv_nm * big.eps_vs_weight / big.eps_vb,
    );
    same("B^2 / R", b0 * b0 / paper.r_weight, b1 * b1 / big.r_weight);
    // Rates and weights in rad/s terms do not change.
    for (what, x0, x1) in [
        ("alpha_e", paper.alpha_e_per_s, big.alpha_e_per_s),
        ("Q", paper.q_weight, big.q_weight),
        ("gamma_p", paper.gamma_p, big.gamma_p),
        ("alpha_c", paper.critic_rate, big.critic_rate),
        ("f_tau", paper.friction_stribeck_shape_s2_per_rad2, big.friction_stribeck_shape_s2_per_rad2),
        ("eps_Us weight", paper.eps_us_weight, big.eps_us_weight),
    ] {
        same(what, x0, x1);
    }
    assert!(big.validate().is_ok());
}

/// With `k_tau = k_J = k` every torque of the scaled controller is `k` times the paper's on the
/// same motion (the torque sensor reading `k gamma' / gamma` times as large): the rule is a
/// change of torque scale. The probing amplitude (an acceleration) scales with it.
#[test]
fn module_scaling_with_equal_factors_is_a_change_of_torque_scale() {
    let k = 3.0;
    let module = ModuleRating {
        rotor_inertia_kgm2: IM * k / 2.0,
        gear_ratio: GEAR * 2.0,
        motor_torque_limit_nm: ModuleRating::PAPER.motor_torque_limit_nm * k,
    };
    assert!((module.torque_scale() - k).abs() < 1e-12 && (module.inertia_scale() - k).abs() < 1e-12);
    let mut paper = ControllerParams::profile(Profile::Paper1khzSafe, IM, GEAR);
    paper.probing_amplitude_nm = 0.004;
    let scaled = paper.scaled_to_module(module);
    let sensor = k * module.gear_ratio / GEAR;
    let mut a = JointController::new(paper, Variant::Full);
    let mut b = JointController::new(scaled, Variant::Full);
    for step in 0..2000 {
        let (t, q, qd, tau_s) = far_state(step);
        let oa = a.step(&input(q, qd, tau_s, t), 1e-3);
        let ob = b.step(&input(q, qd, tau_s * sensor, t), 1e-3);
        let rel = (ob.torque_nm - k * oa.torque_nm).abs() / oa.torque_nm.abs().max(1e-3);
        assert!(rel < 1e-9, "step {step}: {} vs k x {}", ob.torque_nm, oa.torque_nm);
        assert!((ob.s - oa.s).abs() < 1e-12);
    }
}

/// The default RBF centres are symmetric about s = 0, so that the u-action NN can represent
/// the odd u3(s) (reading A5, A7).
#[test]
fn the_default_rbf_basis_is_symmetric() {
    let mut p = ControllerParams::profile(Profile::Paper1khzSafe, IM, GEAR);
    p.basis = BasisKind::GaussianRbf;
    let mut sorted = p.rbf_centers_rad_s;
    sorted.sort_by(f64::total_cmp);
    for n in 0..5 {
        assert_eq!(sorted[n], -sorted[4 - n], "centres {:?}", p.rbf_centers_rad_s);
    }
    assert!(sorted.windows(2).all(|w| w[1] > w[0]), "distinct centres");
}

type Edit = fn(&mut ControllerParams);

/// Every rule of `validate`: the named key is refused just beyond its limit (and for NaN or
/// infinity), and the limit itself is accepted where the rule says ">= 0".
#[test]
fn validate_refuses_each_bad_value_with_its_key() {
    let good = ControllerParams::profile(Profile::Paper1khzSafe, IM, GEAR);
    assert_eq!(good.validate(), Ok(()));
    let refused = |what: &str, edit: Edit, key: &str| {
        let mut p = good;
        edit(&mut p);
        match p.validate() {
            Err(mrm_protocol::InvalidParameter { key: k, message }) => {
                assert_eq!(k, key, "{what}: refused under the wrong key ({message})")
            }
            Ok(()) => panic!("{what}: accepted"),
        }
    };
    let accepted = |what: &str, edit: Edit| {
        let mut p = good;
        edit(&mut p);
        assert_eq!(p.validate(), Ok(()), "{what}");
    };
    // Strictly positive (0 refused).
    refused("I_m = 0", |p| p.rotor_inertia_kgm2 = 0.0, "rotor_inertia_kgm2");
    refused("gamma NaN", |p| p.gear_ratio = f64::NAN, "gear_ratio");
    refused("alpha_e < 0", |p| p.alpha_e_per_s = -0.5, "alpha_e_per_s");
    refused("eps_fu = 0", |p| p.eps_fu_rad_s = 0.0, "eps_fu_rad_s");
    refused("eps_UB = 0", |p| p.eps_ub = 0.0, "eps_ub");
    refused("eps_VB = inf", |p| p.eps_vb = f64::INFINITY, "eps_vb");
    refused("eps_Us weight = 0", |p| p.eps_us_weight = 0.0, "eps_us_weight");
    refused("eps_Vs weight = 0", |p| p.eps_vs_weight = 0.0, "eps_vs_weight");
    refused("R = 0", |p| p.r_weight = 0.0, "r_weight");
    refused("gamma_p = 0", |p| p.gamma_p = 0.0, "gamma_p");
    refused("basis scale = 0", |p| p.basis_scale_rad_s = 0.0, "basis_scale_rad_s");
    refused("RBF width = 0", |p| p.rbf_width_rad_s = 0.0, "rbf_width_rad_s");
    refused("velocity filter = 0", |p| p.velocity_filter_hz = 0.0, "velocity_filter_hz");
    accepted("tiny positive R", |p| p.r_weight = 1e-300);
    // Non-negative (0 accepted, below 0 or non-finite refused).
    refused("f_b < 0", |p| p.friction_viscous_nm_s_per_rad = -1e-9, "friction_viscous_nm_s_per_rad");
    refused("f_c < 0", |p| p.friction_coulomb_nm = -1e-9, "friction_coulomb_nm");
    refused("f_s NaN", |p| p.friction_stribeck_nm = f64::NAN, "friction_stribeck_nm");
    refused("f_tau < 0", |p| p.friction_stribeck_shape_s2_per_rad2 = -1.0, "friction_stribeck_shape_s2_per_rad2");
    refused("rho_fp < 0", |p| p.rho_fp_nm = -1e-9, "rho_fp_nm");
    refused("rho_Uv < 0", |p| p.rho_uv_nm = -1e-9, "rho_uv_nm");
    refused("eps_Us gain inf", |p| p.eps_us_gain = f64::INFINITY, "eps_us_gain");
    refused("rho_Vv < 0", |p| p.rho_vv_nm = -1e-9, "rho_vv_nm");
    refused("eps_Vs gain < 0", |p| p.eps_vs_gain = -1e-9, "eps_vs_gain");
    refused("robust scale < 0", |p| p.robust_gain_scale = -0.1, "robust_gain_scale");
    refused("Q < 0", |p| p.q_weight = -1.0, "q_weight");
    refused("alpha_c < 0", |p| p.critic_rate = -0.1, "critic_rate");
    refused("alpha_a < 0", |p| p.actor_rate = -0.1, "actor_rate");
    refused("alpha_p < 0", |p| p.disturbance_rate = -0.1, "disturbance_rate");
    refused("probe < 0", |p| p.probing_amplitude_nm = -1e-9, "probing_amplitude_nm");
    refused("K_pd < 0", |p| p.pd_gain_nm_s_per_rad = -1e-9, "pd_gain_nm_s_per_rad");
    accepted("every non-negative at 0", |p| {
        p.friction_viscous_nm_s_per_rad = 0.0;
        p.friction_coulomb_nm = 0.0;
        p.friction_stribeck_nm = 0.0;
        p.friction_stribeck_shape_s2_per_rad2 = 0.0;
        p.rho_fp_nm = 0.0;
        p.rho_uv_nm = 0.0;
        p.eps_us_gain = 0.0;
        p.rho_vv_nm = 0.0;
        p.eps_vs_gain = 0.0;
        p.robust_gain_scale = 0.0;
        p.q_weight = 0.0;
        p.critic_rate = 0.0;
        p.actor_rate = 0.0;
        p.disturbance_rate = 0.0;
        p.probing_amplitude_nm = 0.0;
        p.pd_gain_nm_s_per_rad = 0.0;
    });
    // Vectors: eps_fc and rho_fv may be 0, eps_fv must be > 0, every entry checked.
    refused("eps_fc1 < 0", |p| p.eps_fc[0] = -1e-9, "eps_fc");
    refused("eps_fc4 NaN", |p| p.eps_fc[3] = f64::NAN, "eps_fc");
    refused("rho_fv2 < 0", |p| p.rho_fv[1] = -1e-9, "rho_fv");
    refused("rho_fv4 inf", |p| p.rho_fv[3] = f64::INFINITY, "rho_fv");
    refused("eps_fv3 = 0", |p| p.eps_fv[2] = 0.0, "eps_fv");
    refused("eps_fv4 < 0", |p| p.eps_fv[3] = -1e-9, "eps_fv");
    accepted("eps_fc and rho_fv at 0", |p| {
        p.eps_fc = [0.0; 4];
        p.rho_fv = [0.0; 4];
    });
    refused("RBF centre NaN", |p| p.rbf_centers_rad_s[2] = f64::NAN, "rbf_centers_rad_s");
    refused("initial critic weight inf", |p| p.critic_initial_weights[4] = f64::INFINITY, "critic_initial_weights");
    accepted("negative initial critic weight", |p| p.critic_initial_weights[0] = -1.0);
    refused("probing frequency < 0", |p| p.probing_frequencies_hz[1] = -0.1, "probing_frequencies_hz");
    refused("probing frequency NaN", |p| p.probing_frequencies_hz[3] = f64::NAN, "probing_frequencies_hz");
    accepted("probing frequency 0", |p| p.probing_frequencies_hz[0] = 0.0);
    refused("probing window reversed", |p| p.probing_end_s = p.probing_start_s - 1e-9, "probing_end_s");
    refused("probing window open-ended", |p| p.probing_end_s = f64::INFINITY, "probing_end_s");
    refused("probing start NaN", |p| p.probing_start_s = f64::NAN, "probing_end_s");
    accepted("empty probing window", |p| p.probing_end_s = p.probing_start_s);
}

/// The accessors report what the controller was built with.
#[test]
fn the_controller_reports_its_variant_and_parameters() {
    let p = ControllerParams::profile(Profile::Paper, IM, GEAR);
    for variant in [Variant::RobustOnly, Variant::AdpOnly, Variant::PdTorqueFeedback, Variant::NoTorqueFeedback] {
        let c = JointController::new(p, variant);
        assert_eq!(c.variant(), variant);
        assert_eq!(*c.params(), p);
    }
    // The checkpoint counts the steps taken (restored controllers continue the count).
    let mut c = JointController::new(p, Variant::Full);
    for k in 0..7 {
        let (t, q, qd, tau_s) = far_state(k);
        c.step(&input(q, qd, tau_s, t), 1e-3);
    }
    assert_eq!(c.checkpoint().steps, 7);
}

/// The basis reports its kind (what the agent logs and checkpoints compare).
#[test]
fn the_basis_reports_its_kind() {
    use joint_agent::controller::critic::Basis;
    assert_eq!(Basis::gaussian_rbf([-1.0, -0.5, 0.0, 0.5, 1.0], 0.5).kind(), BasisKind::GaussianRbf);
    assert_eq!(Basis::even_polynomial(1.0).kind(), BasisKind::EvenPolynomial);
}

/// The saddle point of the residual game exists iff `B^2 / R > gamma_p^-2`: true for the
/// shipped profiles, false once R exceeds `B^2 gamma_p^2` (2.43e6 for the paper's module: B = 833.3, gamma_p = 1.87).
#[test]
fn the_saddle_point_exists_exactly_below_the_critical_r() {
    let p = ControllerParams::profile(Profile::Paper1khzSafe, IM, GEAR);
    let b = p.input_gain();
    let critical_r = b * b * p.gamma_p * p.gamma_p;
    assert!((critical_r - 2.4284e6).abs() < 1e3, "critical R {critical_r}");
    for (r, exists) in [(1000.0, true), (critical_r * (1.0 - 1e-9), true), (critical_r * (1.0 + 1e-9), false), (1e9, false)] {
        let q = ControllerParams { r_weight: r, ..p };
        assert_eq!(q.saddle_point_exists(), exists, "R = {r}");
    }
    // At equality the game is degenerate (no strict saddle): B = 2, R = 1, gamma_p = 0.5 gives
    // B^2 / R = 4 = gamma_p^-2 exactly in floating point.
    let equal = ControllerParams { rotor_inertia_kgm2: 0.25, gear_ratio: 2.0, r_weight: 1.0, gamma_p: 0.5, ..p };
    assert_eq!(equal.input_gain(), 2.0);
    assert!(!equal.saddle_point_exists());
    // A larger gamma_p (a weaker disturbance player) moves the limit up.
    let weak = ControllerParams { r_weight: critical_r * 1.5, gamma_p: p.gamma_p * 1.5, ..p };
    assert!(weak.saddle_point_exists());
}
