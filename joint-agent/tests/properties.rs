//! The controller's verifying test suite: the twelve properties of docs/paper.md §5, each its own test,
//! plus checkpoint/restore and closed loops on the 2-DOF plant of `plant-sim`.
//!
//! References are independent of the controller: analytic game solutions, the
//! Vamvoudakis-Lewis benchmark's known optimum, and `plant-sim`'s rigid-body dynamics (itself
//! verified against Pinocchio).

use joint_agent::controller::critic::{self, Basis};
use joint_agent::controller::jtf::{self, FrictionEstimate};
use joint_agent::controller::robust;
use joint_agent::params::{BasisKind, ControllerParams, Eq25Reading, PaperTable, Profile, SDotSource, Variant};
use joint_agent::{JointController, LocalInput, ReferenceSample};
use plant_sim::dynamics::Dynamics;
use plant_sim::model::urdf::parse_urdf;
use plant_sim::model::{RobotModel, Rotor, RotorModel};
use plant_sim::physics::friction::FrictionParams;
use plant_sim::physics::sensors::{EncoderParams, TorqueSensorParams};
use plant_sim::{JointPhysics, Plant, PlantSpec};

const IM: f64 = PaperTable::IM_KGM2;
const GEAR: f64 = PaperTable::GEAR;

fn params(profile: Profile) -> ControllerParams {
    ControllerParams::profile(profile, IM, GEAR)
}

/// The docs/paper.md §4 planar vertical 2-DOF arm (l = 0.25/0.20 m, m = 1.2/0.6 kg, COM mid-link).
fn paper_arm(rotor_model: RotorModel) -> RobotModel {
    let link = |name: &str, l: f64, m: f64| {
        let i = m * l * l / 12.0;
        format!(
            r#"<link name="{name}"><inertial><origin xyz="{} 0 0"/><mass value="{m}"/>
               <inertia ixx="1e-5" iyy="{i}" izz="{i}" ixy="0" ixz="0" iyz="0"/></inertial></link>"#,
            l / 2.0
        )
    };
    let urdf = format!(
        r#"<robot name="paper_2dof"><link name="base"/>
           <joint name="joint1" type="continuous"><parent link="base"/><child link="link1"/><axis xyz="0 1 0"/></joint>
           {}
           <joint name="joint2" type="continuous"><parent link="link1"/><child link="link2"/><origin xyz="0.25 0 0"/><axis xyz="0 1 0"/></joint>
           {}
           </robot>"#,
        link("link1", 0.25, 1.2),
        link("link2", 0.20, 0.6)
    );
    parse_urdf(&urdf, std::path::Path::new("paper_2dof.urdf"))
        .unwrap()
        .with_uniform_rotor(Rotor { inertia_kgm2: IM, gear_ratio: GEAR })
        .with_rotor_model(rotor_model)
}

/// The plant friction equal to the controller's estimates (no f_p, no variation).
fn nominal_friction(p: &ControllerParams) -> FrictionParams {
    FrictionParams {
        viscous_nm_s_per_rad: p.friction_viscous_nm_s_per_rad,
        coulomb_nm: p.friction_coulomb_nm,
        stribeck_nm: p.friction_stribeck_nm,
        stribeck_shape_s2_per_rad2: p.friction_stribeck_shape_s2_per_rad2,
        position_amplitude_nm: 0.0,
        position_frequency: 0.0,
        coulomb_variation: 0.0,
        coulomb_variation_period_s: 1.0,
        regularization_velocity_rad_s: 0.01,
    }
}

fn input(q: f64, qd: f64, tau_s: f64, r: ReferenceSample, t: f64) -> LocalInput {
    LocalInput {
        time_s: t,
        encoder_position_rad: q,
        velocity_rad_s: qd,
        torque_sensor_nm: tau_s,
        reference: r,
        ..Default::default()
    }
}

// ---------------------------------------------------------------------------------------
// Property 1
// ---------------------------------------------------------------------------------------

/// Eqs. (24), (26), (30), (31): every saturation is continuous at its boundary, odd, bounded
/// by rho and Lipschitz with rho/eps.
#[test]
fn p01_every_saturation_is_continuous_odd_bounded_and_lipschitz() {
    let p = params(Profile::Paper);
    type Term = Box<dyn Fn(f64) -> f64>;
    let fr = FrictionEstimate { viscous: 0.0, coulomb: 0.0, stribeck: 0.0, shape: 0.0 };
    let _ = fr;
    let cases: Vec<(&str, Term, f64, f64)> = vec![
        (
            "eq24 u_fu",
            Box::new(move |s| robust::position_friction_term(s, p.rho_fp_nm, p.eps_fu_rad_s)),
            p.rho_fp_nm,
            p.eps_fu_rad_s,
        ),
        (
            "eq26 u_fv,2",
            Box::new(move |s| robust::variable_friction_term(&[0.0, 1.0, 0.0, 0.0], s, &p.rho_fv, &p.eps_fv)[1]),
            p.rho_fv[1],
            p.eps_fv[1],
        ),
        (
            "eq26 u_fv,3",
            Box::new(move |s| robust::variable_friction_term(&[0.0, 0.0, 1.0, 0.0], s, &p.rho_fv, &p.eps_fv)[2]),
            p.rho_fv[2],
            p.eps_fv[2],
        ),
        (
            "eq30 u_hUv",
            Box::new(move |s| robust::coupling_term(s, 0.0, 0.0, p.eps_us_weight, p.rho_uv_nm, p.eps_ub)),
            p.rho_uv_nm,
            p.eps_ub / p.eps_us_weight,
        ),
        (
            "eq31 u_hVv",
            Box::new(move |s| robust::coupling_term(s, 0.0, 0.0, p.eps_vs_weight, p.rho_vv_nm, p.eps_vb)),
            p.rho_vv_nm,
            p.eps_vb / p.eps_vs_weight,
        ),
    ];
    for (name, f, rho, eps) in cases {
        for b in [eps, -eps] {
            let jump = (f(b * (1.0 + 1e-12)) - f(b * (1.0 - 1e-12))).abs();
            assert!(jump < 1e-9 * rho, "{name}: jump {jump} at the boundary");
        }
        let h = eps / 500.0;
        let mut prev = f(-4.0 * eps);
        for k in 1..=4000 {
            let x = -4.0 * eps + k as f64 * h;
            let v = f(x);
            assert!((v + f(-x)).abs() <= 1e-15 * rho.max(1.0), "{name}: not odd at {x}");
            assert!(v.abs() <= rho * (1.0 + 1e-12), "{name}: |u| = {} > rho = {rho}", v.abs());
            assert!((v - prev).abs() <= rho / eps * h * (1.0 + 1e-9), "{name}: not Lipschitz rho/eps at {x}");
            prev = v;
        }
        // Saturated outside the layer.
        assert!((f(3.0 * eps) + rho).abs() < 1e-15, "{name}: not saturated at -rho outside");
    }
}

// ---------------------------------------------------------------------------------------
// Property 2
// ---------------------------------------------------------------------------------------

fn velocity_grid() -> Vec<f64> {
    (-40..=40).map(|k| k as f64 * 0.05).collect()
}

/// Each piece of u2 is dissipative: `s u <= 0` for every s and velocity (integrals at zero).
#[test]
fn p02_each_robust_piece_is_dissipative() {
    let p = params(Profile::Paper);
    let fr = FrictionEstimate {
        viscous: p.friction_viscous_nm_s_per_rad,
        coulomb: p.friction_coulomb_nm,
        stribeck: p.friction_stribeck_nm,
        shape: p.friction_stribeck_shape_s2_per_rad2,
    };
    for &x2 in &velocity_grid() {
        let y = robust::regressor(x2, jtf::sgn(x2), &fr);
        for &s in &velocity_grid() {
            let u_fu = robust::position_friction_term(s, p.rho_fp_nm, p.eps_fu_rad_s);
            let u_fc = robust::constant_friction_term(&y, s, &[0.0; 4], &p.eps_fc, Eq25Reading::Regressor);
            let u_fv = robust::variable_friction_term(&y, s, &p.rho_fv, &p.eps_fv);
            let y_fc: f64 = (0..4).map(|n| y[n] * u_fc[n]).sum();
            let y_fv: f64 = (0..4).map(|n| y[n] * u_fv[n]).sum();
            let u_hu = robust::coupling_term(s, 0.0, p.eps_us_gain, p.eps_us_weight, p.rho_uv_nm, p.eps_ub);
            let u_hv = robust::coupling_term(s, 0.0, p.eps_vs_gain, p.eps_vs_weight, p.rho_vv_nm, p.eps_vb);
            for (name, u) in
                [("u_fu (24)", u_fu), ("Y u_fc (25)", y_fc), ("Y u_fv (26)", y_fv), ("u_hU (30)", u_hu), ("u_hV (31)", u_hv)]
            {
                assert!(s * u <= 0.0, "{name} injects power s u = {} at s = {s}, x2 = {x2}", s * u);
            }
        }
    }
}

/// The literal reading of eq. (25), `+ s 1_4`, is not dissipative (reading A2, docs/controller.md).
#[test]
fn p02_literal_eq25_reading_is_not_dissipative() {
    let p = params(Profile::Paper);
    let fr = FrictionEstimate {
        viscous: p.friction_viscous_nm_s_per_rad,
        coulomb: p.friction_coulomb_nm,
        stribeck: p.friction_stribeck_nm,
        shape: p.friction_stribeck_shape_s2_per_rad2,
    };
    let mut worst: f64 = 0.0;
    for &x2 in &velocity_grid() {
        let y = robust::regressor(x2, jtf::sgn(x2), &fr);
        for &s in &velocity_grid() {
            let u_fc = robust::constant_friction_term(&y, s, &[0.0; 4], &p.eps_fc, Eq25Reading::Literal);
            let power = s * (0..4).map(|n| y[n] * u_fc[n]).sum::<f64>();
            worst = worst.max(power);
        }
    }
    assert!(worst > 0.0, "the literal reading should inject power somewhere");
    // e.g. moving backwards (x2 < 0: sum Y_n < 0) with s > 0.
    let y = robust::regressor(-2.0, -1.0, &fr);
    let u_fc = robust::constant_friction_term(&y, 0.3, &[0.0; 4], &p.eps_fc, Eq25Reading::Literal);
    assert!(0.3 * (0..4).map(|n| y[n] * u_fc[n]).sum::<f64>() > 0.0);
}

// ---------------------------------------------------------------------------------------
// Property 3
// ---------------------------------------------------------------------------------------

/// With a nominal plant (true = estimated friction, z = 0, d = 0, exact tau_s), the plant's
/// `s_dot` equals `B (u2 + u3)` to round-off: checks every sign and unit of eqs. (18), (46).
/// The measured tau_s depends on the torque applied (an algebraic loop in continuous time), so
/// the test solves that fixed point before comparing.
#[test]
fn p03_exact_cancellation_with_a_nominal_plant() {
    let mut p = params(Profile::Paper);
    p.critic_initial_weights = [0.002, 0.0005, 0.0, 0.0, 0.0]; // u3 != 0
    let mut dynamics = Dynamics::new(paper_arm(RotorModel::Armature));
    let friction = nominal_friction(&p);
    let b = p.input_gain();
    let states = [([0.3, -0.4], [0.8, -0.5]), ([-1.1, 0.9], [-0.3, 1.2]), ([0.05, 2.0], [1.5, 0.25])];
    for (q, qd) in states {
        let refs = [
            ReferenceSample { position_rad: q[0] - 0.02, velocity_rad_s: qd[0] + 0.1, acceleration_rad_s2: 0.4 },
            ReferenceSample { position_rad: q[1] + 0.03, velocity_rad_s: qd[1] - 0.2, acceleration_rad_s2: -0.7 },
        ];
        let mut ctrl: Vec<JointController> = (0..2).map(|_| JointController::new(p, Variant::Full)).collect();
        let start: Vec<_> = ctrl.iter().map(|c| c.checkpoint()).collect();
        let mut tau_s = [0.0, 0.0];
        let mut outs = [Default::default(); 2];
        let mut qdd = vec![0.0; 2];
        for _ in 0..200 {
            for i in 0..2 {
                ctrl[i].restore(&start[i]);
                outs[i] = ctrl[i].step(&input(q[i], qd[i], tau_s[i], refs[i], 1.0), 1e-3);
            }
            let generalized: Vec<f64> =
                (0..2).map(|i| GEAR * (outs[i].torque_nm - friction.torque_nm(q[i], qd[i], 0.0))).collect();
            qdd = dynamics.forward_dynamics(&q, &qd, &generalized, None).to_vec();
            let link = dynamics.transmitted_torques().to_vec();
            let change = (link[0] - tau_s[0]).abs().max((link[1] - tau_s[1]).abs());
            tau_s = [link[0], link[1]];
            if change < 1e-15 {
                break;
            }
        }
        for i in 0..2 {
            let s_dot_plant = qdd[i] - refs[i].acceleration_rad_s2 + p.alpha_e_per_s * (qd[i] - refs[i].velocity_rad_s);
            let s_dot_ctrl = b * (outs[i].u2f + outs[i].u2h + outs[i].u3);
            assert!(outs[i].u3.abs() > 1e-6, "u3 must take part");
            let err = (s_dot_plant - s_dot_ctrl).abs();
            assert!(err < 1e-9 * s_dot_ctrl.abs().max(1.0), "joint {i}: plant s_dot {s_dot_plant} vs B(u2+u3) {s_dot_ctrl}");
        }
    }
}

// ---------------------------------------------------------------------------------------
// Closed-loop helper on the plant-sim 2-DOF arm
// ---------------------------------------------------------------------------------------

struct LoopRun {
    s: Vec<[f64; 2]>,
    e: Vec<[f64; 2]>,
    torque: Vec<[f64; 2]>,
    outputs: Vec<[joint_agent::ControlOutput; 2]>,
    controllers: Vec<JointController>,
}

fn closed_loop(
    rotor_model: RotorModel,
    friction: FrictionParams,
    sensor: TorqueSensorParams,
    controllers: Vec<JointController>,
    refs: [joint_agent::Reference; 2],
    q0: [f64; 2],
    qd0: [f64; 2],
    seconds: f64,
) -> LoopRun {
    let model = paper_arm(rotor_model);
    let spec = PlantSpec {
        joints: vec![
            JointPhysics {
                friction,
                torque_sensor: sensor,
                encoder: EncoderParams::default(),
                motor_torque_limit_nm: 0.5
            };
            2
        ],
        collisions: vec![],
        obstacles: vec![],
        control_period_s: 1e-3,
        integrator: plant_sim::physics::integrator::Integrator::Rk4,
        substeps: 10,
        contact_substeps: 10,
        tolerance: 1.0,
        initial_q_rad: q0.to_vec(),
        initial_qd_rad_s: qd0.to_vec(),
        seed: 3,
        model,
    };
    let mut plant = Plant::new(&spec).unwrap();
    let mut ctrl = controllers;
    let ticks = (seconds / 1e-3).round() as usize;
    let mut run = LoopRun { s: vec![], e: vec![], torque: vec![], outputs: vec![], controllers: vec![] };
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        let mut outs = [Default::default(); 2];
        for i in 0..2 {
            let r = plant.readings()[i];
            outs[i] =
                ctrl[i].step(&input(r.encoder_position_rad, r.velocity_rad_s, r.torque_sensor_nm, refs[i].sample(t), t), 1e-3);
        }
        plant.step(&[outs[0].torque_nm, outs[1].torque_nm]);
        run.s.push([outs[0].s, outs[1].s]);
        run.e.push([outs[0].e, outs[1].e]);
        run.torque.push([outs[0].torque_nm, outs[1].torque_nm]);
        run.outputs.push(outs);
    }
    run.controllers = ctrl;
    run
}

// ---------------------------------------------------------------------------------------
// Property 4
// ---------------------------------------------------------------------------------------

/// Nominal convergence: s -> 0 at >= ~9.5 1/s, then e -> 0 at alpha_e; integrators bounded.
#[test]
fn p04_nominal_convergence_rates() {
    // Viscous friction only, equal in plant and controller: with Coulomb/Stribeck the plant's
    // regularised sign (tanh in a 0.01 rad/s layer) differs from eq. (18)'s exact sgn near
    // zero velocity, which is a model mismatch, not the nominal case.
    let mut p = params(Profile::Paper1khzSafe);
    p.friction_coulomb_nm = 0.0;
    p.friction_stribeck_nm = 0.0;
    let hold = [joint_agent::Reference::Constant { position_rad: 0.2 }, joint_agent::Reference::Constant { position_rad: -0.3 }];
    let ctrl = (0..2).map(|_| JointController::new(p, Variant::RobustOnly)).collect();
    // Start 0.1 rad off with a velocity error of 1 rad/s: s0 ~ 1.05 rad/s.
    let run = closed_loop(
        RotorModel::Armature,
        nominal_friction(&p),
        TorqueSensorParams::IDEAL,
        ctrl,
        hold,
        [0.3, -0.2],
        [1.0, -1.0],
        8.0,
    );
    for i in 0..2 {
        let s0 = run.s[0][i].abs();
        let s_300ms = run.s[300][i].abs();
        let rate = (s0 / s_300ms).ln() / 0.3;
        assert!(rate >= 9.5, "joint {i}: s decays at {rate:.2} 1/s");
        // Once s ~ 0, e_dot = -alpha_e e: e(6 s) / e(3 s) = exp(-0.5 * 3).
        let ratio = run.e[6000][i] / run.e[3000][i];
        assert!((ratio - (-1.5f64).exp()).abs() < 0.03, "joint {i}: e decays by {ratio} over 3 s, expected {}", (-1.5f64).exp());
        let st = run.controllers[i].checkpoint();
        assert!(
            st.friction_integral
                .iter()
                .chain([&st.coupling_u_integral, &st.coupling_v_integral])
                .all(|v| v.is_finite() && v.abs() < 10.0)
        );
    }
}

// ---------------------------------------------------------------------------------------
// Properties 5, 6, 7: learning law
// ---------------------------------------------------------------------------------------

/// Scalar residual game `s_dot = -lambda s + B u3 + p`, basis [s^2]: the critic converges to
/// `w* = [-lambda + sqrt(lambda^2 + Q (B^2/R - gamma^-2))] / (B^2/R - gamma^-2)`
/// (0.4305 for (lambda, B, Q, R, gamma) = (1, 1, 1, 1, 2)). Returns the residual history.
fn scalar_game(lambda: f64, b: f64, q: f64, r: f64, gamma: f64, rate: f64, seconds: f64) -> (f64, Vec<f64>) {
    let mut w = [0.0];
    let dt = 1e-3;
    let mut residuals = vec![];
    for k in 0..(seconds / dt) as usize {
        let t = k as f64 * dt;
        // Exciting trajectory of s (the law only needs s and the model-based s_dot).
        let s = (1.3 * t).sin() + 0.5 * (3.7 * t).cos();
        let grad_j = 2.0 * w[0] * s;
        let u3 = critic::critic_control(grad_j, b, r);
        let p = critic::worst_disturbance(grad_j, gamma);
        let s_dot = -lambda * s + b * u3 + p;
        let omega = critic::utility(s, u3, p, q, r, gamma);
        let residual = critic::critic_step(&mut w, &[2.0 * s * s_dot], omega, rate, dt);
        residuals.push(residual);
    }
    (w[0], residuals)
}

#[test]
fn p05_scalar_residual_game_critic_reaches_the_analytic_weight() {
    let analytic = |lambda: f64, b: f64, q: f64, r: f64, gamma: f64| {
        let k = b * b / r - 1.0 / (gamma * gamma);
        (-lambda + (lambda * lambda + q * k).sqrt()) / k
    };
    let w_star = analytic(1.0, 1.0, 1.0, 1.0, 2.0);
    assert!((w_star - 0.4305).abs() < 5e-5, "analytic {w_star}");
    let (w, _) = scalar_game(1.0, 1.0, 1.0, 1.0, 2.0, 5.0, 200.0);
    assert!((w - w_star).abs() < 1e-4, "learned {w}, analytic {w_star}");
    // B != R != 1, so that B and R swapped, or a missing 1/2, give another weight:
    // (lambda, B, Q, R, gamma) = (1.5, 2, 3, 5, 1.2): k = 4/5 - 1/1.44 = 0.10556, w* = 0.96709.
    let w_star = analytic(1.5, 2.0, 3.0, 5.0, 1.2);
    assert!((w_star - 0.967_09).abs() < 5e-5, "analytic {w_star}");
    let (w, _) = scalar_game(1.5, 2.0, 3.0, 5.0, 1.2, 5.0, 200.0);
    assert!((w - w_star).abs() < 1e-3, "learned {w}, analytic {w_star}");
    assert!((analytic(1.5, 5.0, 3.0, 2.0, 1.2) - w_star).abs() > 0.5, "swapping B and R changes w*");
    // Another point: strong damping drives w to ~Q/(2 lambda) (docs/paper.md §3).
    let (w, _) = scalar_game(10.0, 1.0, 1.0, 1.0, 2.0, 5.0, 200.0);
    assert!((w - analytic(10.0, 1.0, 1.0, 1.0, 2.0)).abs() < 1e-4);
}

/// The Vamvoudakis-Lewis benchmark: f = [-x1 + x2; -x1/2 - x2 (1 - (cos 2x1 + 2)^2)/2],
/// g = [0; cos 2x1 + 2], Q = I, R = 1, basis [x1^2, x1 x2, x2^2]: W -> [0.5, 0, 1]
/// (V* = x1^2/2 + x2^2), with the paper's law (eq. 40) and u from the critic (eq. 43).
#[test]
fn p06_vamvoudakis_lewis_benchmark_converges_to_the_known_optimum() {
    // VL start from a stabilising policy (the open loop is unstable); so does this test.
    let mut w = [1.0f64, 1.0, 1.0];
    let (mut x1, mut x2) = (1.0f64, -1.0f64);
    let dt = 1e-3;
    for k in 0..150_000 {
        let t = k as f64 * dt;
        let g2 = (2.0 * x1).cos() + 2.0;
        let grad = [[2.0 * x1, 0.0], [x2, x1], [0.0, 2.0 * x2]];
        let dj_dx2: f64 = (0..3).map(|j| grad[j][1] * w[j]).sum();
        let u = -0.5 * g2 * dj_dx2;
        let f1 = -x1 + x2;
        let f2 = -0.5 * x1 - 0.5 * x2 * (1.0 - g2 * g2);
        let x_dot = [f1, f2 + g2 * u];
        let p_c: [f64; 3] = std::array::from_fn(|j| grad[j][0] * x_dot[0] + grad[j][1] * x_dot[1]);
        let omega = x1 * x1 + x2 * x2 + u * u;
        critic::critic_step(&mut w, &p_c, omega, 20.0, dt);
        // Probing (sum of sinusoids) on the applied input keeps the state exciting.
        let probe = if t < 100.0 {
            2.0 * ((t.sin().powi(2) * (0.3 * t).cos())
                + (2.5 * t).sin().powi(2) * (1.7 * t).cos()
                + (7.0 * t).sin() * (0.9 * t).cos())
        } else {
            0.0
        };
        x1 += dt * f1;
        x2 += dt * (f2 + g2 * (u + probe));
    }
    let expected = [0.5, 0.0, 1.0];
    for j in 0..3 {
        assert!((w[j] - expected[j]).abs() < 1e-6, "W = {w:?}, expected {expected:?}");
    }
}

/// The HJI residual decreases under excitation; without excitation (p_c = 0) the weights do
/// not move.
#[test]
fn p07_hji_residual_decreases_under_excitation_and_weights_rest_without_it() {
    let (_, res) = scalar_game(1.0, 1.0, 1.0, 1.0, 2.0, 5.0, 60.0);
    let rms = |w: &[f64]| (w.iter().map(|r| r * r).sum::<f64>() / w.len() as f64).sqrt();
    let first = rms(&res[..5000]);
    let last = rms(&res[res.len() - 5000..]);
    assert!(last < 1e-3 * first, "residual RMS {first} -> {last}");

    // p_c = grad sigma(s) s_dot = 0 although the residual is not: a constant s != 0 with the
    // finite-difference s_dot (0 from the second step) and the RBF basis (grad sigma(s) != 0).
    // The weights must rest; with s_dot != 0 they move.
    let mut p = params(Profile::Paper);
    p.basis = joint_agent::params::BasisKind::GaussianRbf;
    p.s_dot_source = SDotSource::FiniteDifference;
    p.critic_initial_weights = [0.01, 0.002, -0.003, 0.001, 0.0];
    let mut c = JointController::new(p, Variant::Full);
    let r = ReferenceSample { position_rad: 0.4, velocity_rad_s: 0.0, acceleration_rad_s2: 0.0 };
    let first = c.step(&input(0.5, 0.0, 1.0, r, 0.0), 1e-3);
    assert_eq!(first.s_dot, 0.0, "no previous s yet");
    let rested = first.critic_weights;
    for k in 1..500 {
        let out = c.step(&input(0.5, 0.0, 1.0, r, k as f64 * 1e-3), 1e-3);
        assert!(out.s > 0.0 && out.s_dot == 0.0);
        assert!(out.hji_residual.abs() > 1e-4, "the residual is not zero: only p_c is");
        assert_eq!(out.critic_weights, rested, "step {k}: p_c = 0 must leave the weights");
    }
    // The same controller with a moving s: the weights move.
    let moved = c.step(&input(0.51, 0.0, 1.0, r, 0.5), 1e-3);
    assert_ne!(moved.critic_weights, rested);
}

// ---------------------------------------------------------------------------------------
// Property 8
// ---------------------------------------------------------------------------------------

/// Saddle-point signs: for w > 0, sign(u3) = -sign(s) (minimiser), sign(p_hat) = +sign(s).
#[test]
fn p08_saddle_point_signs() {
    let p = params(Profile::Paper);
    let basis = Basis::even_polynomial(1.0);
    let w = [0.01, 0.003, 0.001, 0.0005, 0.0001];
    for s in [-2.0, -0.3, -1e-3, 1e-3, 0.4, 3.0] {
        let (_, grad) = basis.eval(s);
        let g = critic::value_gradient(&grad, &w);
        let u3 = critic::critic_control(g, p.input_gain(), p.r_weight);
        let p_hat = critic::worst_disturbance(g, p.gamma_p);
        assert_eq!(u3.signum(), -s.signum(), "u3 at s = {s}");
        assert_eq!(p_hat.signum(), s.signum(), "p_hat at s = {s}");
    }
    // And through the controller.
    let mut pp = p;
    pp.critic_initial_weights = w;
    let mut c = JointController::new(pp, Variant::Full);
    let r = ReferenceSample::default();
    let out = c.step(&input(0.0, 0.5, 0.0, r, 0.0), 1e-3);
    assert!(out.s > 0.0 && out.u3 < 0.0 && out.p_hat > 0.0);
}

// ---------------------------------------------------------------------------------------
// Property 9
// ---------------------------------------------------------------------------------------

/// The game's existence condition B^2/R > gamma_p^-2 holds for the shipped profiles, and the
/// constants `lyapunov_constants` picks satisfy eq. (49): then the paper's own bound on the
/// Lyapunov derivative (eq. 48) is negative for every s != 0 and any u1, u2, u3, p. A delta_s
/// 1 % beyond what (49) allows makes the bound positive somewhere.
#[test]
fn p09_existence_condition_and_eq49_hold_for_the_shipped_profiles() {
    // Eq. (48): Vdot <= -(dO Q - 2 ds) s^2 - dO R u1^2 - dO R u2^2 - (dO R - ds B^2) u3^2
    //                   + (ds + (dO - dp) gamma^2) p^2.
    let vdot_bound = |p: &ControllerParams, c: &joint_agent::params::LyapunovConstants, x: [f64; 5]| {
        let [s, u1, u2, u3, pp] = x;
        let b = p.input_gain();
        let g2 = p.gamma_p * p.gamma_p;
        -(c.delta_omega * p.q_weight - 2.0 * c.delta_s) * s * s
            - c.delta_omega * p.r_weight * (u1 * u1 + u2 * u2)
            - (c.delta_omega * p.r_weight - c.delta_s * b * b) * u3 * u3
            + (c.delta_s + (c.delta_omega - c.delta_p) * g2) * pp * pp
    };
    let samples: Vec<[f64; 5]> = (0..400)
        .map(|k| {
            let f = |m: f64| ((k as f64 + 1.0) * m).sin();
            [f(0.37) + 1e-3, 0.1 * f(1.9), 0.05 * f(2.3), 0.02 * f(3.1), 3.0 * f(0.77)]
        })
        .collect();
    for profile in [Profile::Paper, Profile::Paper1khzSafe, Profile::PaperNm, Profile::ModuleScaled] {
        let p = params(profile);
        assert!(p.saddle_point_exists(), "{profile:?}: B^2/R = {} <= 1/gamma^2", p.input_gain().powi(2) / p.r_weight);
        let c = p.lyapunov_constants(1.0);
        assert!(p.satisfies_eq49(&c), "{profile:?}: {c:?}");
        for x in &samples {
            let v = vdot_bound(&p, &c, *x);
            assert!(v < 0.0, "{profile:?}: eq. 48 bound {v} >= 0 at {x:?}");
        }
        // Just beyond the limit of (49): ds 1 % above what Q or R allows.
        let im_gamma = p.rotor_inertia_kgm2 * p.gear_ratio;
        let limit = (p.q_weight / 2.0).min(p.r_weight * im_gamma * im_gamma);
        let beyond = joint_agent::params::LyapunovConstants { delta_s: 1.01 * limit, ..c };
        assert!(!p.satisfies_eq49(&beyond));
        let worst = samples
            .iter()
            .map(|x| {
                let hit = if limit == p.q_weight / 2.0 { [x[0], 0.0, 0.0, 0.0, 0.0] } else { [0.0, 0.0, 0.0, x[3], 0.0] };
                vdot_bound(&p, &beyond, hit)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(worst > 0.0, "{profile:?}: eq. 48 should fail beyond (49)");
    }
}

/// Eq. (48)'s coefficients for constants `c`: of s^2 and u3^2 (must be > 0 for a negative
/// bound) and of p^2 (must be <= 0).
fn eq48_coefficients(p: &ControllerParams, c: &joint_agent::params::LyapunovConstants) -> (f64, f64, f64) {
    let b = p.input_gain();
    (
        c.delta_omega * p.q_weight - 2.0 * c.delta_s,
        c.delta_omega * p.r_weight - c.delta_s * b * b,
        c.delta_s + (c.delta_omega - c.delta_p) * p.gamma_p * p.gamma_p,
    )
}

/// For any delta_Omega, and whichever of Q or R limits delta_s, the constants make eq. (48)
/// negative definite with delta_s at exactly half its limit (doubling it zeroes the binding
/// coefficient), and `satisfies_eq49` refuses constants that violate any single condition.
#[test]
fn p09b_eq49_constants_for_any_delta_omega_and_either_binding_weight() {
    let mut q_binds = params(Profile::Paper1khzSafe);
    q_binds.q_weight = 1e-4; // Q/2 = 5e-5 < R I_m^2 gamma^2 = 1.44e-3
    let r_binds = params(Profile::Paper1khzSafe); // Q/2 = 0.5 > 1.44e-3
    for (name, p, q_is_binding) in [("Q binds", q_binds, true), ("R binds", r_binds, false)] {
        for delta_omega in [0.37, 1.0, 4.0] {
            let c = p.lyapunov_constants(delta_omega);
            assert_eq!(c.delta_omega, delta_omega);
            assert!(p.satisfies_eq49(&c), "{name}, dO {delta_omega}: {c:?}");
            let (a_s, a_u3, a_p) = eq48_coefficients(&p, &c);
            assert!(a_s > 0.0 && a_u3 > 0.0, "{name}: {a_s} {a_u3}");
            assert!(
                a_p.abs() <= 1e-12 * c.delta_p * p.gamma_p * p.gamma_p,
                "{name}: delta_p meets the third condition with equality, {a_p}"
            );
            // Twice delta_s is the limit: the binding coefficient vanishes.
            let limit = joint_agent::params::LyapunovConstants {
                delta_s: 2.0 * c.delta_s,
                delta_p: delta_omega + 2.0 * c.delta_s / (p.gamma_p * p.gamma_p),
                ..c
            };
            let (l_s, l_u3, _) = eq48_coefficients(&p, &limit);
            let (binding, scale) = if q_is_binding { (l_s, delta_omega * p.q_weight) } else { (l_u3, delta_omega * p.r_weight) };
            assert!(binding.abs() <= 1e-12 * scale, "{name}, dO {delta_omega}: binding coefficient {binding}");
            let just_inside = joint_agent::params::LyapunovConstants {
                delta_s: (1.0 - 1e-9) * limit.delta_s,
                delta_p: delta_omega + (1.0 - 1e-9) * limit.delta_s / (p.gamma_p * p.gamma_p),
                ..c
            };
            assert!(p.satisfies_eq49(&just_inside), "{name}, dO {delta_omega}: just inside the limit");
            let beyond = joint_agent::params::LyapunovConstants {
                delta_s: 2.02 * c.delta_s,
                delta_p: delta_omega + 2.02 * c.delta_s / (p.gamma_p * p.gamma_p),
                ..c
            };
            assert!(!p.satisfies_eq49(&beyond), "{name}, dO {delta_omega}: 1 % beyond the limit");
            // Each condition violated alone.
            let fails = |what: &str, bad: joint_agent::params::LyapunovConstants| {
                assert!(!p.satisfies_eq49(&bad), "{name}, dO {delta_omega}: {what} accepted: {bad:?}");
            };
            fails("delta_s = 0", joint_agent::params::LyapunovConstants { delta_s: 0.0, delta_p: delta_omega, ..c });
            fails("delta_Omega = 0", joint_agent::params::LyapunovConstants { delta_omega: 0.0, ..c });
            fails(
                "delta_p short of the third condition",
                joint_agent::params::LyapunovConstants { delta_p: c.delta_p * (1.0 - 1e-9), ..c },
            );
            fails("delta_p < delta_Omega", joint_agent::params::LyapunovConstants { delta_p: 0.5 * delta_omega, ..c });
        }
    }
}

// ---------------------------------------------------------------------------------------
// Property 10
// ---------------------------------------------------------------------------------------

/// The same physical torque whether the controller is computed in SI or in mNm.
#[test]
fn p10_same_physical_torque_in_si_and_mnm() {
    for profile in [Profile::Paper, Profile::Paper1khzSafe] {
        let mut si = params(profile);
        si.probing_amplitude_nm = 0.002;
        si.probing_end_s = 10.0;
        let mnm = si.in_torque_unit(1e-3);
        let mut a = JointController::new(si, Variant::Full);
        let mut b = JointController::new(mnm, Variant::Full);
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let q = 0.3 * (1.1 * t).sin();
            let qd = 0.33 * (1.1 * t).cos() + 0.05 * (9.0 * t).sin();
            let tau_s = 2.0 + 0.5 * (3.0 * t).sin(); // N m
            let r = ReferenceSample {
                position_rad: 0.25 * (1.0 * t).sin(),
                velocity_rad_s: 0.25 * t.cos(),
                acceleration_rad_s2: -0.25 * t.sin(),
            };
            let oa = a.step(&input(q, qd, tau_s, r, t), 1e-3);
            let ob = b.step(&input(q, qd, tau_s * 1e3, r, t), 1e-3);
            let rel = (oa.torque_nm - ob.torque_nm * 1e-3).abs() / oa.torque_nm.abs().max(1e-6);
            assert!(rel < 1e-9, "{profile:?} step {k}: {} N m vs {} mNm", oa.torque_nm, ob.torque_nm);
            for j in 0..5 {
                assert!((oa.critic_weights[j] - ob.critic_weights[j]).abs() <= 1e-9 * oa.critic_weights[j].abs().max(1e-12));
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Property 11
// ---------------------------------------------------------------------------------------

/// Locality: the controller's only input is this joint's (q, qd, tau_s, reference, t), the time
/// since its last step and the control period. The struct literal lists every field: adding a
/// field (e.g. another joint's state) breaks this test at compile time, and the size check
/// catches arrays or pointers.
#[test]
fn p11_the_controller_api_is_local_to_one_joint() {
    let local = LocalInput {
        time_s: 0.0,
        dt_s: 1e-3,
        control_period_s: 1e-3,
        encoder_position_rad: 0.1,
        velocity_rad_s: 0.0,
        torque_sensor_nm: 1.0,
        reference: ReferenceSample { position_rad: 0.0, velocity_rad_s: 0.0, acceleration_rad_s2: 0.0 },
    };
    assert_eq!(std::mem::size_of::<LocalInput>(), 9 * std::mem::size_of::<f64>());
    let mut c = JointController::new(params(Profile::Paper), Variant::Full);
    let step: fn(&mut JointController, &LocalInput, f64) -> joint_agent::ControlOutput = JointController::step;
    let out = step(&mut c, &local, 1e-3);
    assert!(out.torque_nm.is_finite());
}

// ---------------------------------------------------------------------------------------
// Property 12
// ---------------------------------------------------------------------------------------

/// The docs/paper.md §4 experiment without collision: both joints with `p` and `variant` on the exact-
/// rotor 2-DOF plant, from rest, the paper's cosine references, for `seconds`.
fn paper_two_dof_run(p: ControllerParams, variant: Variant, seconds: f64) -> LoopRun {
    let refs = [
        joint_agent::Reference::Cosine { offset_rad: 0.0, amplitude_rad: 0.5, period_s: 8.0 },
        joint_agent::Reference::Cosine { offset_rad: 0.0, amplitude_rad: -0.3, period_s: 8.0 },
    ];
    let ctrl = (0..2).map(|_| JointController::new(p, variant)).collect();
    closed_loop(
        RotorModel::Exact,
        FrictionParams::default(),
        TorqueSensorParams::default(),
        ctrl,
        refs,
        [0.0, 0.0],
        [0.0, 0.0],
        seconds,
    )
}

/// Cold start: with w(0) = 0 and u2 disabled nothing is learned (model-based s_dot = B u3 + p
/// = 0); with the robust term on, learning starts.
#[test]
fn p12_cold_start_learns_nothing_without_the_robust_term() {
    let p = params(Profile::Paper1khzSafe);
    let run = |variant| paper_two_dof_run(p, variant, 3.0);
    let adp_only = run(Variant::AdpOnly);
    for o in &adp_only.outputs {
        assert_eq!(o[0].critic_weights, [0.0; 5]);
        assert_eq!(o[1].critic_weights, [0.0; 5]);
    }
    let full = run(Variant::Full);
    let last = full.outputs.last().unwrap();
    assert!(last.iter().all(|o| o.critic_weights.iter().any(|w| *w != 0.0)), "the robust term should start learning");
}

/// A probing torque enters the model-based s_dot (it is applied with u3): from a cold start
/// without the robust term, a probe alone starts the critic learning. Regression: the probe was
/// once left out of s_dot_hat, and `adp_only` + probing learned exactly nothing.
#[test]
fn p12b_a_probe_alone_excites_the_critic_from_a_cold_start() {
    let mut p = params(Profile::Paper1khzSafe);
    p.probing_amplitude_nm = 0.002;
    let run = paper_two_dof_run(p, Variant::AdpOnly, 1.0);
    let last = run.outputs.last().unwrap();
    for o in last {
        assert!(o.critic_weights.iter().all(|w| w.is_finite()));
        assert!(o.critic_weights.iter().any(|w| *w != 0.0), "the probe excited nothing: {:?}", o.critic_weights);
    }
}

// ---------------------------------------------------------------------------------------
// Checkpoint / restore and closed loops
// ---------------------------------------------------------------------------------------

/// Checkpoint at step 500 of 1000, restore into a fresh controller: steps 500-1000 equal bit
/// for bit (weights, integrators, filters, estimator).
#[test]
fn checkpoint_at_500_restored_into_a_fresh_controller_continues_bit_for_bit() {
    let mut p = params(Profile::Paper1khzSafe);
    p.probing_amplitude_nm = 0.003;
    p.s_dot_source = SDotSource::FiniteDifference;
    let inputs: Vec<LocalInput> = (0..1000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let r = ReferenceSample {
                position_rad: 0.5 * (1.0 - (0.785 * t).cos()),
                velocity_rad_s: 0.39 * (0.785 * t).sin(),
                acceleration_rad_s2: 0.31 * (0.785 * t).cos(),
            };
            // No velocity from the module: the estimator is part of the state.
            input(r.position_rad + 0.01 * (5.0 * t).sin(), f64::NAN, 3.0 + (2.0 * t).cos(), r, t)
        })
        .collect();
    let mut a = JointController::new(p, Variant::Full);
    let mut outs_a = vec![];
    let mut saved = None;
    for (k, inp) in inputs.iter().enumerate() {
        if k == 500 {
            saved = Some(a.checkpoint());
        }
        outs_a.push(a.step(inp, 1e-3));
    }
    let mut b = JointController::new(p, Variant::Full);
    b.restore(&saved.unwrap());
    for (k, inp) in inputs.iter().enumerate().skip(500) {
        let ob = b.step(inp, 1e-3);
        let oa = outs_a[k];
        assert_eq!(ob.torque_nm.to_bits(), oa.torque_nm.to_bits(), "step {k}");
        assert_eq!(ob.critic_weights.map(f64::to_bits), oa.critic_weights.map(f64::to_bits), "step {k}");
        assert_eq!(ob.velocity_rad_s.to_bits(), oa.velocity_rad_s.to_bits());
    }
    assert_eq!(a.checkpoint(), b.checkpoint());
}

/// Both profiles on the docs/paper.md §4 plant (exact rotors, true friction with f_p, noisy delayed
/// filtered torque sensors): s -> 0, torque within the motor limit, weights finite.
#[test]
fn both_profiles_track_the_paper_reference_on_the_two_dof_plant() {
    for profile in [Profile::Paper, Profile::Paper1khzSafe] {
        let run = paper_two_dof_run(params(profile), Variant::Full, 10.0);
        for i in 0..2 {
            let late: Vec<f64> = run.s[8000..].iter().map(|s| s[i].abs()).collect();
            let mean_s = late.iter().sum::<f64>() / late.len() as f64;
            assert!(mean_s < 0.05, "{profile:?} joint {i}: mean |s| over 8-10 s = {mean_s}");
            let e_max = run.e[5000..].iter().map(|e| e[i].abs()).fold(0.0, f64::max);
            assert!(e_max < 0.05, "{profile:?} joint {i}: |e| up to {e_max} rad");
            let peak = run.torque.iter().map(|t| t[i].abs()).fold(0.0, f64::max);
            assert!(peak < 0.5, "{profile:?} joint {i}: peak torque {peak} N m");
            assert!(run.outputs.iter().all(|o| o[i].critic_weights.iter().all(|w| w.is_finite())));
        }
    }
}

/// The basis choices: the RBF basis evaluates and differentiates consistently.
#[test]
fn basis_gradients_match_finite_differences() {
    for basis in [Basis::even_polynomial(0.8), Basis::gaussian_rbf([-1.0, -0.5, 0.0, 0.5, 1.0], 0.5)] {
        assert!(matches!(basis.kind(), BasisKind::EvenPolynomial | BasisKind::GaussianRbf));
        for s in [-1.3, -0.2, 0.0, 0.37, 1.1] {
            let (_, g) = basis.eval(s);
            let (a, _) = basis.eval(s - 1e-6);
            let (b, _) = basis.eval(s + 1e-6);
            for k in 0..5 {
                let fd = (b[k] - a[k]) / 2e-6;
                assert!((fd - g[k]).abs() < 1e-6 * fd.abs().max(1.0), "{:?} neuron {k} at {s}", basis.kind());
            }
        }
    }
}
