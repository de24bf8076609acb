//! The integrator: energy conservation of the frictionless model over 10 s (free motion without gravity, and
//! gravity with a conservative joint-spring torque law), convergence order 4 when the step is halved, and the
//! accuracy at the control rate.
//!
//! Not here: the equations of motion themselves (`model.rs`).

mod common;

use common::*;
use nalgebra::{Vector3, Vector6};
use tau_dynamics::{Dynamics, State};
use tau_kinematics::Joints;

/// Integrates `steps` steps and returns the largest |E(t) − E(0)| with `extra(q)` added to the energy.
fn max_energy_drift(
    model: &Dynamics,
    start: State,
    dt: f64,
    steps: usize,
    law: impl Fn(&Joints) -> Vector6<f64> + Copy,
    extra: impl Fn(&Joints) -> f64,
) -> (f64, f64) {
    let total = |s: &State| {
        let (q, _) = model.joint_state(s).expect("reachable");
        model.energy(s).expect("regular").total_j() + extra(&q)
    };
    let e0 = total(&start);
    let mut state = start;
    let mut drift = 0.0_f64;
    for i in 1..=steps {
        state = model.step_with(&state, |q, _| law(q), &Vector3::zeros(), dt).expect("stays in the workspace");
        if i % 10 == 0 {
            drift = drift.max((total(&state) - e0).abs());
        }
    }
    (e0, drift)
}

#[test]
fn free_motion_without_gravity_conserves_energy_over_10_s() {
    let mut p = frictionless();
    p.gravity_m_per_s2 = 0.0;
    let model = model_with(p);
    let start = State { platform: model.home(), twist: Vector6::new(1.0e-3, -0.8e-3, 0.6e-3, 1.0e-2, -0.8e-2, 1.2e-2) };
    let (e0, drift) = max_energy_drift(&model, start, 1e-4, 100_000, |_| Vector6::zeros(), |_| 0.0);
    let rel = drift / e0;
    eprintln!("free motion, 10 s at 10 kHz: E0 = {e0:.6e} J, max |ΔE|/E0 = {rel:.3e}");
    // Stated bound: relative drift < 1e-10 over 10 s at 10 kHz.
    assert!(rel < 1e-10, "relative drift {rel:e}");
}

#[test]
fn gravity_with_a_joint_spring_conserves_energy_over_10_s() {
    // τ(q) = τ_eq − K (q − q0) is conservative (potential −τ_eqᵀ(q − q0) + ½ K |q − q0|²) and, with K above the
    // negative stiffness of gravity at home, makes home a stable equilibrium: the platform swings about it.
    let model = model_with(frictionless());
    let home = model.home();
    let q0 = model.joints(&home).expect("home");
    let tau_eq = model.equilibrium_torques(&home).expect("home");
    let k = 2.0; // N·m/rad per joint
    let law = move |q: &Joints| tau_eq - (q - q0) * k;
    let extra = move |q: &Joints| -tau_eq.dot(&(q - q0)) + 0.5 * k * (q - q0).norm_squared();
    let rest = State::at_rest(home);
    let e_rest = model.energy(&rest).expect("home").total_j();
    let start = State {
        platform: pose_near_home(&model, [0.01, -0.008, 0.012], [0.05, -0.04, 0.06]),
        twist: Vector6::new(0.05, 0.03, -0.04, 0.3, -0.2, 0.25),
    };
    let (e0, drift) = max_energy_drift(&model, start, 1e-4, 100_000, law, extra);
    let swing = e0 - e_rest;
    let rel = drift / swing;
    eprintln!("gravity + spring, 10 s at 10 kHz: oscillation energy {swing:.6e} J, max |ΔE|/E_osc = {rel:.3e}");
    assert!(swing > 1e-4, "a real oscillation: {swing:e} J");
    // Stated bound: drift < 1e-10 of the oscillation energy over 10 s at 10 kHz.
    assert!(rel < 1e-10, "relative drift {rel:e}");
    // And at the 1 kHz control rate: < 1e-7 (RK4 is not symplectic: the drift is secular, ∝ dt⁴).
    let (_, drift_1k) = max_energy_drift(&model, start, 1e-3, 10_000, law, extra);
    eprintln!("gravity + spring, 10 s at 1 kHz: max |ΔE|/E_osc = {:.3e}", drift_1k / swing);
    assert!(drift_1k / swing < 1e-7, "relative drift at 1 kHz {:e}", drift_1k / swing);
}

/// Joint angles after `t` s from a moving state under constant torques, with step `dt`.
fn trajectory_end(model: &Dynamics, start: &State, tau: &Vector6<f64>, f: &Vector3<f64>, t: f64, dt: f64) -> Joints {
    let n = (t / dt).round() as usize;
    let mut s = *start;
    for _ in 0..n {
        s = model.step(&s, tau, f, dt).expect("stays in the workspace");
    }
    model.joint_state(&s).expect("reachable").0
}

#[test]
fn convergence_order_is_four() {
    let model = model();
    let start = State {
        platform: pose_near_home(&model, [0.005, -0.01, 0.008], [0.05, -0.1, 0.08]),
        twist: Vector6::new(0.1, -0.05, 0.08, 1.0, -0.5, 0.8),
    };
    let tau = model.equilibrium_torques(&start.platform).expect("reachable")
        + Vector6::new(0.05, -0.03, 0.02, 0.04, -0.02, 0.06);
    let f = Vector3::new(0.5, -0.3, -1.0);
    let horizon = 0.128;
    let steps_ms = [8.0, 4.0, 2.0, 1.0];
    let reference = trajectory_end(&model, &start, &tau, &f, horizon, 1e-3 / 32.0);
    let errors: Vec<f64> = steps_ms
        .iter()
        .map(|dt_ms| (trajectory_end(&model, &start, &tau, &f, horizon, dt_ms * 1e-3) - reference).amax())
        .collect();
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    let shown: Vec<String> = errors.iter().map(|e| format!("{e:.3e}")).collect();
    eprintln!("max joint error after {horizon} s at dt = {steps_ms:?} ms: {shown:?} rad; orders {orders:.3?}");
    for order in &orders {
        // RK4: 4 ± 0.3.
        assert!((order - 4.0).abs() < 0.3, "measured orders {orders:?} (errors {errors:?})");
    }
    // At the 1 kHz control rate the step error is far below the encoder resolution (3e-4 rad).
    assert!(errors[3] < 1e-9, "{errors:?}");
}

#[test]
fn step_at_equilibrium_stays_still_and_on_so3() {
    let model = model();
    let pose = pose_near_home(&model, [0.01, 0.01, -0.01], [0.1, 0.0, -0.1]);
    let tau = model.equilibrium_torques(&pose).expect("reachable");
    let mut s = State::at_rest(pose);
    for _ in 0..1000 {
        s = model.step(&s, &tau, &Vector3::zeros(), 1e-3).expect("regular");
    }
    // 1 s under the holding torques of an unstable equilibrium: rounding grows by e^(7.4 s⁻¹ · 1 s) ≈ 1600.
    assert!(
        (s.platform.position_m - pose.position_m).amax() < 1e-9,
        "{:e}",
        (s.platform.position_m - pose.position_m).amax()
    );
    assert!((s.platform.orientation.into_inner().norm() - 1.0).abs() < 1e-15);
}

#[test]
fn a_stiff_tcp_spring_evaluated_at_every_stage_conserves_energy() {
    // A 1e4 N/m spring from the TCP to its home position (a hand or a wall) plus the joint spring of the test
    // above; both conservative, both evaluated at every RK4 stage through `step_with_inputs`.
    let model = model_with(frictionless());
    let home = model.home();
    let anchor = model.tcp_pose(&home).position_m;
    let q0 = model.joints(&home).expect("home");
    let tau_eq = model.equilibrium_torques(&home).expect("home");
    let (k_joint, k_tcp) = (2.0, 1e4);
    let tcp = |s: &State| model.tcp_pose(&s.platform).position_m;
    let total = |s: &State| {
        let (q, _) = model.joint_state(s).expect("reachable");
        model.energy(s).expect("regular").total_j() - tau_eq.dot(&(q - q0))
            + 0.5 * k_joint * (q - q0).norm_squared()
            + 0.5 * k_tcp * (tcp(s) - anchor).norm_squared()
    };
    let mut state = State { platform: home, twist: Vector6::new(0.05, -0.04, 0.03, 0.2, -0.1, 0.15) };
    let e0 = total(&state);
    let e_rest = total(&State::at_rest(home));
    let mut drift = 0.0_f64;
    for _ in 0..10_000 {
        state = model
            .step_with_inputs(
                &state,
                |s, q, _| (tau_eq - (q - q0) * k_joint, (anchor - model.tcp_pose(&s.platform).position_m) * k_tcp),
                1e-4,
            )
            .expect("stays in the workspace");
        drift = drift.max((total(&state) - e0).abs());
    }
    let rel = drift / (e0 - e_rest);
    eprintln!("TCP spring 1e4 N/m + joint spring, 1 s at 10 kHz: max |ΔE|/E_osc = {rel:.3e}");
    // Stated bound: 1e-8 of the oscillation energy.
    assert!(rel < 1e-8, "relative drift {rel:e}");
}
