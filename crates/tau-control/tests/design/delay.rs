//! The delay-aware LQR with integral action and the Kalman gain of the observer.
//!
//! Not here: the delay-free design (`lqi`), DARE properties (`dare`).

use nalgebra::DMatrix;
use tau_control::{DareOptions, InputCost, design_lqi, design_lqi_delayed, kalman_gain, lqi_spectral_radius};

use crate::support::{JOINTS, PERIOD_S, block_diag, joint_angle_selector, ok, tau_like_discrete, thesis_weights};

/// The closed loop of a law designed for `u` acting one period late, on the plant with that delay:
/// `[x; w; z]` with `w = u_{t−1}`, `z` the integral torque, `u = −L x − l_u w + z`, `z⁺ = z + l_i h q`.
fn delayed_loop_radius(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    l: &DMatrix<f64>,
    l_u: &DMatrix<f64>,
    l_i: &DMatrix<f64>,
) -> f64 {
    let n = phi.nrows();
    let m = gamma.ncols();
    let size = n + 2 * m;
    let mut a = DMatrix::<f64>::zeros(size, size);
    a.view_mut((0, 0), (n, n)).copy_from(phi);
    a.view_mut((0, n), (n, m)).copy_from(gamma);
    // w⁺ = u
    a.view_mut((n, 0), (m, n)).copy_from(&(-l));
    a.view_mut((n, n), (m, m)).copy_from(&(-l_u));
    a.view_mut((n, n + m), (m, m)).fill_with_identity();
    // z⁺ = z + l_i h q
    let c = joint_angle_selector();
    a.view_mut((n + m, 0), (m, n)).copy_from(&(l_i * &c * PERIOD_S));
    a.view_mut((n + m, n + m), (m, m)).fill_with_identity();
    a.complex_eigenvalues().iter().map(|e| e.norm()).fold(0.0, f64::max)
}

#[test]
fn the_delay_aware_design_is_stable_behind_the_delay_and_the_delay_free_one_loses_margin() {
    let plant = tau_like_discrete(true);
    let (q, r) = thesis_weights();
    let i6 = DMatrix::identity(JOINTS, JOINTS);
    let q_delayed = block_diag(&[i6.clone(), &i6 * 1e6, &i6 * 0.0, &i6 * 1e8]);
    let aware = ok(design_lqi_delayed(
        &plant.phi,
        &plant.gamma,
        &joint_angle_selector(),
        PERIOD_S,
        &q_delayed,
        &r,
        InputCost::Torque,
        &DareOptions::default(),
    ));
    assert_eq!((aware.l.nrows(), aware.l.ncols(), aware.l_u.nrows(), aware.l_u.ncols()), (6, 12, 6, 6));
    assert!(aware.l_u.amax() > 0.0, "a delay-aware design feeds back the previous command");
    let radius = delayed_loop_radius(&plant.phi, &plant.gamma, &aware.l, &aware.l_u, &aware.l_i);
    // The analysed loop is the design's own closed loop: same spectral radius (ordering of states differs).
    assert!((radius - aware.spectral_radius).abs() < 1e-9, "{radius} vs {}", aware.spectral_radius);
    assert!(radius < 1.0);

    let unaware = ok(design_lqi(&plant.phi, &plant.gamma, &joint_angle_selector(), PERIOD_S, &q, &r));
    assert_eq!(unaware.l_u.amax(), 0.0);
    let behind = delayed_loop_radius(&plant.phi, &plant.gamma, &unaware.l, &unaware.l_u, &unaware.l_i);
    assert!(behind > aware.spectral_radius, "delay-free design behind the delay: {behind}");
}

#[test]
fn kalman_gain_of_a_measured_random_walk_matches_the_scalar_closed_form() {
    // x⁺ = x + w, y = x + v: P = (W + sqrt(W² + 4WV)) / 2, K = P / (P + V).
    let (w, v) = (0.3, 2.0);
    let k = ok(kalman_gain(
        &DMatrix::from_element(1, 1, 1.0),
        &DMatrix::from_element(1, 1, 1.0),
        &DMatrix::from_element(1, 1, w),
        &DMatrix::from_element(1, 1, v),
        &DareOptions::default(),
    ));
    let p = (w + (w * w + 4.0 * w * v).sqrt()) / 2.0;
    assert!((k[(0, 0)] - p / (p + v)).abs() < 1e-12, "{k}");
}

#[test]
fn kalman_gain_rejects_an_undetectable_pair() {
    // A diverging state the output never sees.
    let phi = DMatrix::from_row_slice(2, 2, &[1.5, 0.0, 0.0, 0.5]);
    let c = DMatrix::from_row_slice(1, 2, &[0.0, 1.0]);
    let err = kalman_gain(&phi, &c, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1), &DareOptions::default());
    assert!(err.is_err(), "{err:?}");
}

#[test]
fn weighing_the_torque_rate_keeps_the_previous_command_gain_below_one_and_the_delayed_loop_stable() {
    let plant = tau_like_discrete(true);
    let i6 = DMatrix::identity(JOINTS, JOINTS);
    // Stiff weights: q_angle 1e8. Torque cost (R on u) vs rate cost (R on Δu, the torque weight on u_prev).
    let torque_cost = block_diag(&[i6.clone(), &i6 * 1e8, &i6 * 0.0, &i6 * 1e10]);
    let rate_cost = block_diag(&[i6.clone(), &i6 * 1e8, i6.clone(), &i6 * 1e10]);
    let design = |q: &DMatrix<f64>, r: DMatrix<f64>, cost| {
        ok(design_lqi_delayed(
            &plant.phi,
            &plant.gamma,
            &joint_angle_selector(),
            PERIOD_S,
            q,
            &r,
            cost,
            &DareOptions::default(),
        ))
    };
    let by_torque = design(&torque_cost, i6.clone(), InputCost::Torque);
    let by_rate = design(&rate_cost, &i6 * 30.0, InputCost::TorqueRate);
    let largest = |m: &DMatrix<f64>| m.complex_eigenvalues().iter().map(|e| e.norm()).fold(0.0, f64::max);
    eprintln!("|eig(l_u)| max: torque cost {:.3}, rate cost {:.3}", largest(&by_torque.l_u), largest(&by_rate.l_u));
    assert!(largest(&by_rate.l_u) < 1.0, "rate cost: {}", largest(&by_rate.l_u));
    assert!(largest(&by_rate.l_u) < largest(&by_torque.l_u));
    let radius = delayed_loop_radius(&plant.phi, &plant.gamma, &by_rate.l, &by_rate.l_u, &by_rate.l_i);
    assert!(radius < 1.0 && (radius - by_rate.spectral_radius).abs() < 1e-9, "{radius} vs {}", by_rate.spectral_radius);
}

#[test]
fn the_spectral_radius_of_given_gains_is_the_designs_and_that_of_the_loop_they_close() {
    let plant = tau_like_discrete(true);
    let (q, r) = thesis_weights();
    let i6 = DMatrix::identity(JOINTS, JOINTS);
    let c = joint_angle_selector();
    let q_delayed = block_diag(&[i6.clone(), &i6 * 1e6, &i6 * 0.0, &i6 * 1e8]);
    let rate_cost = block_diag(&[i6.clone(), &i6 * 1e8, i6.clone(), &i6 * 1e10]);
    let opts = DareOptions::default();
    let delayed = |q: &DMatrix<f64>, r: &DMatrix<f64>, cost| {
        ok(design_lqi_delayed(&plant.phi, &plant.gamma, &c, PERIOD_S, q, r, cost, &opts))
    };
    for d in [delayed(&q_delayed, &r, InputCost::Torque), delayed(&rate_cost, &(&i6 * 30.0), InputCost::TorqueRate)] {
        let given = ok(lqi_spectral_radius(&plant.phi, &plant.gamma, &c, PERIOD_S, &d.l, &d.l_i, &d.l_u, true));
        assert!((given - d.spectral_radius).abs() < 1e-9, "{given} vs the design's {}", d.spectral_radius);
        let other = delayed_loop_radius(&plant.phi, &plant.gamma, &d.l, &d.l_u, &d.l_i);
        assert!((given - other).abs() < 1e-9, "{given} vs the integral-torque form's {other}");
    }
    let free = ok(design_lqi(&plant.phi, &plant.gamma, &c, PERIOD_S, &q, &r));
    let given = ok(lqi_spectral_radius(&plant.phi, &plant.gamma, &c, PERIOD_S, &free.l, &free.l_i, &free.l_u, false));
    assert!((given - free.spectral_radius).abs() < 1e-9, "{given} vs the design's {}", free.spectral_radius);
    // The delay-free gains behind the delay lose margin, as the integral-torque form says.
    let behind = ok(lqi_spectral_radius(&plant.phi, &plant.gamma, &c, PERIOD_S, &free.l, &free.l_i, &free.l_u, true));
    let other = delayed_loop_radius(&plant.phi, &plant.gamma, &free.l, &free.l_u, &free.l_i);
    assert!((behind - other).abs() < 1e-9 && behind > free.spectral_radius, "{behind} vs {other}");
    // The angle feedback with its sign flipped (positive feedback): unstable, and said so by the radius.
    let mut flipped = free.l.clone();
    flipped.columns_mut(6, 6).scale_mut(-1.0);
    let hot = ok(lqi_spectral_radius(&plant.phi, &plant.gamma, &c, PERIOD_S, &flipped, &free.l_i, &free.l_u, false));
    assert!(hot > 1.0, "{hot}");
    // A wrong shape is named.
    let err = lqi_spectral_radius(&plant.phi, &plant.gamma, &c, PERIOD_S, &free.l_i, &free.l_i, &free.l_u, false);
    assert!(err.unwrap_err().to_string().contains('L'));
}
