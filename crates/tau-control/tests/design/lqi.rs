//! LQR with integral action on the TAU-like plant (thesis eq. 14-17, weights of §3.4.3).
//!
//! Not here: generic DARE properties (see `dare`).

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use tau_control::{ControlError, DareOptions, LqiDesign, design_lqi, dlqr, to_output_coordinates, zoh};

use crate::support::{
    JOINTS, PERIOD_S, Rng, check_err, joint_angle_selector, ok, orthogonal, rel_diff, spectral_radius,
    tau_like_continuous, tau_like_discrete, thesis_weights,
};

fn tau_design(coupled: bool) -> LqiDesign {
    let plant = tau_like_discrete(coupled);
    let (q, r) = thesis_weights();
    ok(design_lqi(&plant.phi, &plant.gamma, &joint_angle_selector(), PERIOD_S, &q, &r))
}

#[test]
fn tau_like_design_meets_the_acceptance_criteria() {
    for coupled in [false, true] {
        let started = Instant::now();
        let design = tau_design(coupled);
        let elapsed = started.elapsed();
        eprintln!(
            "TAU-like LQI (coupled = {coupled}): {} SDA steps, residual {:.3e}, spectral radius {:.9}, {:?}",
            design.iterations, design.residual_rel, design.spectral_radius, elapsed
        );
        assert!(design.residual_rel < 1e-9, "residual {:e}", design.residual_rel);
        assert_eq!(design.refinement_steps, 0, "SDA alone should reach rounding level here");
        assert!(design.spectral_radius < 1.0);
        assert_eq!(design.spectral_radius, spectral_radius(&design.closed_loop_eigenvalues));
        assert_eq!(design.closed_loop_eigenvalues.len(), 3 * JOINTS);
        assert_eq!((design.l.nrows(), design.l.ncols()), (JOINTS, 2 * JOINTS));
        assert_eq!((design.l_i.nrows(), design.l_i.ncols()), (JOINTS, JOINTS));
        assert_eq!((design.phi_aug.nrows(), design.gamma_aug.ncols()), (3 * JOINTS, JOINTS));
        assert_eq!(design.period_s, PERIOD_S);
        // Sign convention: i accumulates r − q, so the integral gain is negative on the diagonal and the
        // position gain positive.
        for j in 0..JOINTS {
            assert!(design.l_i[(j, j)] < 0.0, "l_i[{j}][{j}] = {}", design.l_i[(j, j)]);
            assert!(design.l[(j, JOINTS + j)] > 0.0, "L position gain of joint {j}");
        }
        // The design's residual agrees with an independent evaluation on the augmented system.
        let (q, r) = thesis_weights();
        let residual =
            ok(tau_control::dare_residual_rel(&design.phi_aug, &design.gamma_aug, &q, &r, &design.p_riccati));
        assert!(residual < 1e-9);
    }
}

/// Simulates the linear closed loop with a constant reference on every joint; returns the final state,
/// integral state and input.
fn simulate_step(
    design: &LqiDesign,
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    reference_rad: f64,
    steps: usize,
) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
    let c_q = joint_angle_selector();
    let reference = DVector::from_element(JOINTS, reference_rad);
    let mut x = DVector::zeros(2 * JOINTS);
    let mut i = DVector::zeros(JOINTS);
    let mut u = DVector::zeros(JOINTS);
    for _ in 0..steps {
        u = -(&design.l * &x) - &design.l_i * &i;
        let error = &reference - &c_q * &x;
        x = phi * &x + gamma * &u;
        i += error * design.period_s;
    }
    (x, i, u)
}

#[test]
fn step_reference_is_tracked_with_zero_steady_state_error() {
    for coupled in [false, true] {
        let plant = tau_like_discrete(coupled);
        let design = tau_design(coupled);
        let reference = 0.01;
        let (x, _, u) = simulate_step(&design, &plant.phi, &plant.gamma, reference, 2000);
        let worst = (0..JOINTS).map(|j| (x[JOINTS + j] - reference).abs()).fold(0.0, f64::max);
        eprintln!("step 0.01 rad (coupled = {coupled}): max |q − r| after 2 s = {worst:.3e}");
        for j in 0..JOINTS {
            let q = x[JOINTS + j];
            assert!((q - reference).abs() < 1e-9, "joint {j}: q = {q}, error {:e}", q - reference);
            assert!(x[j].abs() < 1e-9, "joint {j} still moving: q̇ = {:e}", x[j]);
        }
        // No gravity or friction offset in this plant: the hold torque goes to zero.
        assert!(u.amax() < 1e-6, "residual torque {:e}", u.amax());
    }
}

#[test]
fn integral_action_rejects_a_constant_torque_disturbance() {
    // Without the integral the position loop would settle at an offset of d / K_q; with it, at zero.
    let plant = tau_like_discrete(true);
    let design = tau_design(true);
    let disturbance = DVector::from_fn(JOINTS, |j, _| 0.05 * (j as f64 - 2.5));
    let c_q = joint_angle_selector();
    let mut x = DVector::zeros(2 * JOINTS);
    let mut i = DVector::zeros(JOINTS);
    for _ in 0..3000 {
        let u = -(&design.l * &x) - &design.l_i * &i + &disturbance;
        let error = -(&c_q * &x);
        x = &plant.phi * &x + &plant.gamma * u;
        i += error * PERIOD_S;
    }
    assert!((&c_q * &x).amax() < 1e-9, "position offset {:e} under disturbance", (&c_q * &x).amax());
}

#[test]
fn design_from_solver_coordinates_equals_design_in_joint_coordinates() {
    // Thesis pipeline: ADAMS states x = C⁻¹ x̃ → to_output_coordinates → zoh → design_lqi must give the
    // gains of the direct joint-coordinate design.
    let (a_joint, b_joint) = tau_like_continuous(true);
    let n = 2 * JOINTS;
    let mut rng = Rng::new(99);
    let c = orthogonal(n, &mut rng) * DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 + 0.1 * i as f64 } else { 0.0 });
    let c_inv = ok(c.clone().try_inverse().ok_or(ControlError::SingularSolve { what: "test C" }));
    let a_solver = &c_inv * &a_joint * &c;
    let b_solver = &c_inv * &b_joint;

    let joint = ok(to_output_coordinates(&a_solver, &b_solver, &c));
    let plant = ok(zoh(&joint.a_tilde, &joint.b_tilde, PERIOD_S));
    let (q, r) = thesis_weights();
    let via_solver = ok(design_lqi(&plant.phi, &plant.gamma, &joint_angle_selector(), PERIOD_S, &q, &r));
    let direct = tau_design(true);
    assert!(rel_diff(&via_solver.l, &direct.l) < 1e-8, "L: {:e}", rel_diff(&via_solver.l, &direct.l));
    assert!(rel_diff(&via_solver.l_i, &direct.l_i) < 1e-8, "l_i: {:e}", rel_diff(&via_solver.l_i, &direct.l_i));
}

#[test]
fn plain_lqr_on_the_tau_like_plant_is_stable() {
    // Without the integral the same plant is stabilizable too (the joint integrators are driven).
    let plant = tau_like_discrete(true);
    let q = DMatrix::from_diagonal(&DVector::from_fn(2 * JOINTS, |i, _| if i < JOINTS { 1.0 } else { 1e6 }));
    let lqr = ok(dlqr(&plant.phi, &plant.gamma, &q, &DMatrix::identity(JOINTS, JOINTS)));
    assert!(lqr.residual_rel < 1e-9 && lqr.spectral_radius < 1.0);
}

#[test]
fn tracking_more_outputs_than_inputs_is_not_stabilizable() {
    // Integrating q and q̇ of one joint with one torque: the two integrators cannot both be held.
    let a = DMatrix::from_row_slice(2, 2, &[-0.2, 0.0, 1.0, 0.0]);
    let b = DMatrix::from_row_slice(2, 1, &[200.0, 0.0]);
    let plant = ok(zoh(&a, &b, PERIOD_S));
    check_err(
        design_lqi(
            &plant.phi,
            &plant.gamma,
            &DMatrix::identity(2, 2),
            PERIOD_S,
            &DMatrix::identity(4, 4),
            &DMatrix::identity(1, 1),
        ),
        |e| matches!(e, ControlError::NotStabilizable { eigenvalue, .. } if (eigenvalue.norm() - 1.0).abs() < 1e-6),
        &["not stabilizable"],
    );
}

#[test]
fn thesis_weights_converge_at_every_sda_tolerance() {
    // Loose and tight tolerances both end below the acceptance residual.
    let plant = tau_like_discrete(true);
    let (q, r) = thesis_weights();
    for tolerance in [1e-8, 1e-12, 1e-15] {
        let opts = DareOptions { tolerance, ..DareOptions::default() };
        let design = ok(tau_control::design_lqi_with(
            &plant.phi,
            &plant.gamma,
            &joint_angle_selector(),
            PERIOD_S,
            &q,
            &r,
            &opts,
        ));
        assert!(design.residual_rel < 1e-9, "tolerance {tolerance:e}: residual {:e}", design.residual_rel);
    }
}
