//! Every equation of the controller against independent values.
//!
//! - `oracle_*`: `tests/fixtures/controller_oracle.py` implements one joint's controller again,
//!   in Python, from the paper's equations and the readings of docs/controller.md, for 12
//!   parameter sets (B = 1000, R = 310, Q = 2.7, gamma_p = 1.7, non-zero initial weights and
//!   integrals, every option and variant) over scripted inputs that cross zero velocity and
//!   the boundary layers. Every output and state of `JointController::step` must agree to
//!   1e-12 relative at every step.
//! - `eqNN_*`: one test per equation with values worked out by hand below each assertion,
//!   chosen so that the plausible wrong implementations (a flipped sign, B for R, a missing
//!   1/2, the desired for the measured variable, a missing integral or decay) give other numbers.

use joint_agent::controller::critic::{self, Basis};
use joint_agent::controller::jtf::{self, FrictionEstimate};
use joint_agent::controller::robust;
use joint_agent::params::{ControllerParams, Eq25Reading, Profile};
use joint_agent::{ControllerState, JointController, LocalInput, ReferenceSample, Variant};
use serde_json::Value;

const TOL: f64 = 1e-12;

/// Relative 1e-12, with an absolute floor of 1e-15 for values that underflow (an RBF far from
/// its centres gives 1e-154).
fn close(a: f64, b: f64, what: &str) {
    let scale = a.abs().max(b.abs());
    assert!((a - b).abs() <= TOL * scale + 1e-15, "{what}: {a} vs {b} (expected)");
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn oracle() -> Vec<Value> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/controller_oracle.json")).unwrap();
    serde_json::from_str::<Value>(&text).unwrap().as_array().unwrap().clone()
}

#[test]
fn oracle_every_output_and_state_agrees_with_an_independent_implementation() {
    let cases = oracle();
    assert_eq!(cases.len(), 12);
    for case in &cases {
        let name = case["name"].as_str().unwrap();
        let params: ControllerParams = serde_json::from_value(case["params"].clone()).unwrap();
        let variant: Variant = serde_json::from_value(case["variant"].clone()).unwrap();
        assert!((params.input_gain() - 1000.0).abs() < 1e-9);
        let mut c = JointController::new(params, variant);
        for (k, step) in case["steps"].as_array().unwrap().iter().enumerate() {
            let i = &step["input"];
            let v = i["v"].as_f64().unwrap_or(f64::NAN);
            let input = LocalInput {
                time_s: i["t"].as_f64().unwrap(),
                encoder_position_rad: i["q"].as_f64().unwrap(),
                velocity_rad_s: v,
                torque_sensor_nm: i["tau_s"].as_f64().unwrap(),
                reference: ReferenceSample {
                    position_rad: i["xd"].as_f64().unwrap(),
                    velocity_rad_s: i["xd_dot"].as_f64().unwrap(),
                    acceleration_rad_s2: i["xd_ddot"].as_f64().unwrap(),
                },
                ..Default::default()
            };
            let out = c.step(&input, i["dt"].as_f64().unwrap());
            let o = &step["output"];
            let at = |f: &str| format!("{name} step {k} {f}");
            for (f, ours) in [
                ("velocity", out.velocity_rad_s),
                ("e", out.e),
                ("e_dot", out.e_dot),
                ("s", out.s),
                ("u1", out.u1),
                ("u2f", out.u2f),
                ("u2h", out.u2h),
                ("u3", out.u3),
                ("probe", out.probe),
                ("p_hat", out.p_hat),
                ("s_dot", out.s_dot),
                ("hji_residual", out.hji_residual),
                ("torque", out.torque_nm),
            ] {
                close(ours, o[f].as_f64().unwrap(), &at(f));
            }
            for (f, ours) in [
                ("critic_weights", out.critic_weights),
                ("actor_weights", out.actor_weights),
                ("disturbance_weights", out.disturbance_weights),
            ] {
                for (n, (a, b)) in ours.iter().zip(floats(&o[f])).enumerate() {
                    close(*a, b, &at(&format!("{f}[{n}]")));
                }
            }
            let st = c.checkpoint();
            for (n, (a, b)) in st.friction_integral.iter().zip(floats(&o["friction_integral"])).enumerate() {
                close(*a, b, &at(&format!("friction_integral[{n}]")));
            }
            let ci = floats(&o["coupling_integrals"]);
            close(st.coupling_u_integral, ci[0], &at("coupling_u_integral"));
            close(st.coupling_v_integral, ci[1], &at("coupling_v_integral"));
        }
    }
}

/// The oracle's cases differ from each other where their option acts: a test that cannot tell
/// the options apart would pass them all with one implementation.
#[test]
fn oracle_cases_exercise_what_they_name() {
    let cases = oracle();
    let series = |name: &str, f: &str| -> Vec<f64> {
        let c = cases.iter().find(|c| c["name"] == name).unwrap();
        c["steps"].as_array().unwrap().iter().map(|s| s["output"][f].as_f64().unwrap()).collect()
    };
    for (name, field) in [
        ("literal_eq25", "u2f"),
        ("rbf_actor_u3", "u3"),
        ("finite_difference_s_dot", "s_dot"),
        ("cost_total", "hji_residual"),
        ("friction_sign_reference", "u1"),
        ("robust_only", "u3"),
        ("adp_only", "u2f"),
        ("pd_torque_feedback", "u2h"),
        ("no_torque_feedback", "u1"),
        ("estimated_velocity", "velocity"),
    ] {
        assert_ne!(series(name, field), series("base", field), "{name} must change {field}");
    }
    assert_ne!(series("probing", "torque"), series("base", "torque"));
    let probing = cases.iter().find(|c| c["name"] == "probing").unwrap();
    let probes: Vec<f64> = probing["steps"].as_array().unwrap().iter().map(|s| s["output"]["probe"].as_f64().unwrap()).collect();
    assert_eq!(probes[0], 0.0, "before the window");
    assert!(probes[3] != 0.0 && probes[8] == 0.0, "inside, then after the window: {probes:?}");
}

// ---------------------------------------------------------------------------------------
// One test per equation, values by hand.
// ---------------------------------------------------------------------------------------

fn friction() -> FrictionEstimate {
    FrictionEstimate { viscous: 0.011, coulomb: 0.027, stribeck: 0.043, shape: 17.0 }
}

/// Eq. (3): Y = [x2, sgn, e^{-f_tau x2^2} sgn, -f_s x2^2 e^{-f_tau x2^2} sgn].
#[test]
fn eq03_regressor_values() {
    let y = robust::regressor(0.3, 1.0, &friction());
    // decay = exp(-17 * 0.09) = exp(-1.53) = 0.216535667316...
    let decay = 0.216_535_667_316_007;
    assert!((y[0] - 0.3).abs() < 1e-15);
    assert_eq!(y[1], 1.0);
    assert!((y[2] - decay).abs() < 1e-14, "{}", y[2]);
    // -0.043 * 0.09 * decay = -8.379808e-4
    assert!((y[3] - (-0.043 * 0.09 * decay)).abs() < 1e-16, "{}", y[3]);
    // The sign enters the last three, not the first.
    let yn = robust::regressor(0.3, -1.0, &friction());
    assert_eq!([yn[0], yn[1], yn[2], yn[3]], [y[0], -y[1], -y[2], -y[3]]);
}

/// Eq. (10): s = e_dot + alpha_e e with e = q - x_d (measured minus desired).
#[test]
fn eq10_filtered_error_values() {
    let e = jtf::filtered_error(0.5, 0.2, 0.3, 0.05, 0.7);
    assert!((e.e - 0.2).abs() < 1e-15 && (e.e_dot - 0.15).abs() < 1e-15);
    assert!((e.s - (0.15 + 0.7 * 0.2)).abs() < 1e-15);
}

/// Eq. (18) with B = 1000, gamma = 50, alpha_e = 0.7:
/// u1 = (f_s e^{-f_tau x2^2} + f_c) sgn + f_b x2 + xd_ddot / B + tau_s / gamma - alpha_e e_dot / B.
#[test]
fn eq18_model_compensation_values() {
    let u1 = jtf::model_compensation(0.3, 1.0, 0.4, 0.05, 2.0, &friction(), 0.7, 1000.0, 50.0);
    // (0.043 * 0.2165356617 + 0.027) + 0.0033 + 0.0004 + 0.04 - 0.000035
    let expected = (0.043 * 0.216_535_667_316_007 + 0.027) + 0.011 * 0.3 + 0.4 / 1000.0 + 2.0 / 50.0 - 0.7 * 0.05 / 1000.0;
    assert!((u1 - expected).abs() < 1e-15, "{u1} vs {expected}");
    assert!((expected - 0.079_976_033_694_588).abs() < 1e-14);
    // Without torque feedback the tau_s / gamma term (0.04 N m) is gone.
    let no_tf = jtf::model_compensation(0.3, 1.0, 0.4, 0.05, 0.0, &friction(), 0.7, 1000.0, 50.0);
    assert!((u1 - no_tf - 0.04).abs() < 1e-15);
}

/// Eq. (24): u_fu = -rho_fp sat(s / eps_fu).
#[test]
fn eq24_position_friction_values() {
    assert!((robust::position_friction_term(0.05, 6e-4, 0.13) - (-6e-4 * 0.05 / 0.13)).abs() < 1e-18);
    assert_eq!(robust::position_friction_term(0.3, 6e-4, 0.13), -6e-4);
    assert_eq!(robust::position_friction_term(-0.3, 6e-4, 0.13), 6e-4);
}

/// Eq. (25) with non-zero integrals: regressor reading `-eps_n (I_n + Y_n s)`, literal `-eps_n (I_n + s)`.
#[test]
fn eq25_constant_friction_values_with_integrals() {
    let y = [0.3, 1.0, 0.2, -8e-4];
    let integral = [0.01, -0.02, 0.004, 1e-5];
    let eps = [0.0011, 0.0013, 0.0017, 1900.0];
    let s = 0.12;
    let reg = robust::constant_friction_term(&y, s, &integral, &eps, Eq25Reading::Regressor);
    let lit = robust::constant_friction_term(&y, s, &integral, &eps, Eq25Reading::Literal);
    let expect_reg = [-0.0011 * (0.01 + 0.036), -0.0013 * (-0.02 + 0.12), -0.0017 * (0.004 + 0.024), -1900.0 * (1e-5 - 9.6e-5)];
    let expect_lit = [-0.0011 * (0.01 + 0.12), -0.0013 * (-0.02 + 0.12), -0.0017 * (0.004 + 0.12), -1900.0 * (1e-5 + 0.12)];
    for n in 0..4 {
        assert!(
            (reg[n] - expect_reg[n]).abs() < 1e-15 * expect_reg[n].abs().max(1.0),
            "reg {n}: {} vs {}",
            reg[n],
            expect_reg[n]
        );
        assert!(
            (lit[n] - expect_lit[n]).abs() < 1e-12 * expect_lit[n].abs().max(1.0),
            "lit {n}: {} vs {}",
            lit[n],
            expect_lit[n]
        );
    }
}

/// Eq. (26) elementwise and eq. (23) as an inner product.
#[test]
fn eq26_and_eq23_values() {
    let y = [0.3, 1.0, 0.2, -8e-4];
    let rho = [0.029, 0.061, 0.083, 47.0];
    let eps = [0.11, 0.17, 0.19, 2.3e-4];
    let s = 0.12;
    let u = robust::variable_friction_term(&y, s, &rho, &eps);
    // Y s = [0.036, 0.12, 0.024, -9.6e-5]: all inside their layers.
    let expect = [-0.029 * 0.036 / 0.11, -0.061 * 0.12 / 0.17, -0.083 * 0.024 / 0.19, 47.0 * 9.6e-5 / 2.3e-4];
    for n in 0..4 {
        assert!((u[n] - expect[n]).abs() < 1e-14 * expect[n].abs().max(1.0), "{n}: {} vs {}", u[n], expect[n]);
    }
    // Outside the second layer: saturated at -rho.
    assert_eq!(robust::variable_friction_term(&y, 0.5, &rho, &eps)[1], -0.061);
    let u_fc = [0.001, -0.002, 0.0005, 0.3];
    let u2f = robust::friction_robust(-2e-4, &y, &u_fc, &u);
    let expect_u2f = -2e-4 + (0..4).map(|n| y[n] * (u_fc[n] + expect[n])).sum::<f64>();
    assert!((u2f - expect_u2f).abs() < 1e-15, "{u2f} vs {expect_u2f}");
}

/// Eqs. (29)-(31): `-eps_gain (I + s) - rho sat(eps_weight s / eps_b)` with a non-zero integral.
#[test]
fn eq30_31_coupling_values_with_integral() {
    let u = robust::coupling_term(0.4, 0.03, 2.3e-5, 0.031, 0.0027, 0.023);
    // eps_weight s / eps_b = 0.0124 / 0.023 = 0.5391 (inside the layer).
    let expect = -2.3e-5 * (0.03 + 0.4) - 0.0027 * (0.031 * 0.4 / 0.023);
    assert!((u - expect).abs() < 1e-17, "{u} vs {expect}");
    let outside = robust::coupling_term(1.0, 0.03, 2.3e-5, 0.031, 0.0027, 0.023);
    assert!((outside - (-2.3e-5 * 1.03 - 0.0027)).abs() < 1e-17);
}

/// Eq. (43): u3 = -R^-1 B grad J / 2 and p_hat = grad J / (2 gamma_p^2), with B != R.
#[test]
fn eq43_critic_control_and_worst_disturbance_values() {
    // grad J = 0.02, B = 1000, R = 310: u3 = -0.5 * 1000 * 0.02 / 310.
    assert!((critic::critic_control(0.02, 1000.0, 310.0) - (-10.0 / 310.0)).abs() < 1e-15);
    // gamma_p = 1.7: p = 0.02 / 5.78.
    assert!((critic::worst_disturbance(0.02, 1.7) - 0.02 / 5.78).abs() < 1e-16);
}

/// Eqs. (33), (34), (37): the bases and grad J = grad sigma^T w.
#[test]
fn eq34_basis_and_value_gradient_values() {
    let (sigma, grad) = Basis::even_polynomial(0.8).eval(0.4);
    // x = 0.5: sigma = [0.25, 0.0625, 0.015625, 0.00390625, 0.0009765625];
    // grad = 2k x^(2k-1) / c = [1.25, 0.625, 0.234375, 0.078125, 0.0244140625].
    let expect_sigma = [0.25, 0.0625, 0.015625, 0.003_906_25, 0.000_976_562_5];
    let expect_grad = [1.25, 0.625, 0.234_375, 0.078_125, 0.024_414_062_5];
    for k in 0..5 {
        assert!((sigma[k] - expect_sigma[k]).abs() < 1e-15 && (grad[k] - expect_grad[k]).abs() < 1e-15, "{k}");
    }
    let w = [0.013, -0.004, 0.002, 0.0007, -0.0003];
    let g = critic::value_gradient(&grad, &w);
    let expect = 1.25 * 0.013 - 0.625 * 0.004 + 0.234_375 * 0.002 + 0.078_125 * 0.0007 - 0.024_414_062_5 * 0.0003;
    assert!((g - expect).abs() < 1e-17);
    // RBF: sigma = exp(-((s - c)/w)^2), grad = -2 (s - c)/w^2 sigma.
    let (s2, g2) = Basis::gaussian_rbf([-1.1, -0.4, 0.05, 0.6, 1.3], 0.45).eval(0.4);
    let d = 0.4 - 0.05;
    assert!((s2[2] - (-(d / 0.45f64).powi(2)).exp()).abs() < 1e-15);
    assert!((g2[2] - (-2.0 * d / 0.2025 * s2[2])).abs() < 1e-15);
}

/// Eqs. (12), (38), (40): utility, residual and one step of the normalised gradient law.
#[test]
fn eq40_critic_step_values() {
    // Omega = Q s^2 + R u^2 - gamma^2 p^2 with Q = 2.7, R = 310, gamma = 1.7.
    let omega = critic::utility(0.4, -0.01, 0.003, 2.7, 310.0, 1.7);
    assert!((omega - (2.7 * 0.16 + 310.0 * 1e-4 - 2.89 * 9e-6)).abs() < 1e-15);
    let mut w = vec![0.013, -0.004];
    let p_c = [0.5, -0.25];
    let residual = critic::critic_step(&mut w, &p_c, omega, 0.9, 1e-3);
    // e_c = p_c . w + Omega = 0.0065 + 0.001 + Omega; norm = 0.3125 + 1.
    let ec = 0.5 * 0.013 + 0.25 * 0.004 + omega;
    assert!((residual - ec).abs() < 1e-15);
    let k = -0.9 * ec / (1.3125f64 * 1.3125) * 1e-3;
    assert!((w[0] - (0.013 + k * 0.5)).abs() < 1e-17 && (w[1] - (-0.004 - k * 0.25)).abs() < 1e-17, "{w:?}");
    // The step moves the residual towards zero.
    assert!((critic::hji_residual(&p_c, &w, omega)).abs() < ec.abs());
}

/// Eqs. (44), (45): the action-NN laws move their output towards the target.
#[test]
fn eq44_45_action_nn_step_values() {
    let sigma = [0.25, 0.0625, 0.015625, 0.003_906_25, 0.000_976_562_5];
    let mut w = [0.1, 0.0, 0.0, 0.0, 0.0];
    critic::actor_step(&mut w, &sigma, -0.02, 0.6, 1e-3);
    // err = w.sigma - target = 0.025 + 0.02 = 0.045; w_k -= 0.6 sigma_k 0.045 1e-3.
    let expect = [
        0.1 - 0.6 * 0.25 * 0.045e-3,
        -0.6 * 0.0625 * 0.045e-3,
        -0.6 * 0.015625 * 0.045e-3,
        -0.6 * 0.003_906_25 * 0.045e-3,
        -0.6 * 0.000_976_562_5 * 0.045e-3,
    ];
    for k in 0..5 {
        assert!((w[k] - expect[k]).abs() < 1e-18, "{k}: {} vs {}", w[k], expect[k]);
    }
    assert!(critic::dot(&w, &sigma) < 0.025, "the output moved towards the target");
}

/// Eq. (42): with `u3_source = actor` the applied u3 is `w_a^T sigma(s)`, not the critic's.
#[test]
fn eq42_actor_output_is_what_is_applied() {
    let mut p = ControllerParams::profile(Profile::Paper1khzSafe, 1.2e-5, 100.0);
    p.basis = joint_agent::params::BasisKind::GaussianRbf;
    p.u3_source = joint_agent::params::U3Source::Actor;
    p.critic_initial_weights = [0.01, 0.0, 0.0, 0.0, 0.0];
    let mut c = JointController::new(p, Variant::Full);
    let wa = [0.002, -0.001, 0.003, 0.0005, -0.0007];
    c.restore(&ControllerState { actor_weights: wa, critic_weights: p.critic_initial_weights, ..Default::default() });
    let r = ReferenceSample { position_rad: 0.0, velocity_rad_s: 0.0, acceleration_rad_s2: 0.0 };
    let out = c.step(
        &LocalInput {
            time_s: 0.0,
            encoder_position_rad: 0.1,
            velocity_rad_s: 0.2,
            torque_sensor_nm: 0.0,
            reference: r,
            ..Default::default()
        },
        1e-3,
    );
    let (sigma, grad) = Basis::gaussian_rbf(p.rbf_centers_rad_s, p.rbf_width_rad_s).eval(0.2 + p.alpha_e_per_s * 0.1);
    assert!((out.u3 - critic::dot(&wa, &sigma)).abs() < 1e-16, "applied {} vs actor {}", out.u3, critic::dot(&wa, &sigma));
    let critic_u3 = critic::critic_control(critic::value_gradient(&grad, &p.critic_initial_weights), p.input_gain(), p.r_weight);
    assert!((out.u3 - critic_u3).abs() > 1e-6, "the critic's u3 ({critic_u3}) is not what is applied");
}
