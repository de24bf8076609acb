//! The Kalman joint-state observer against its own model: it converges to the true velocity and torque
//! disturbance, accounts for the transport delay, and a bad input leaves it unchanged.
//!
//! Not here: the design of its gains in the project's chain (`tau-design`).

use nalgebra::{DMatrix, DVector, Vector6};
use tau_control::{DareOptions, kalman_gain, zoh};
use tau_law::{GainsError, OBSERVER_STATES, Observer, ObserverGains};

const H: f64 = 1e-3;
const INERTIA_KG_M2: f64 = 2e-3;

/// Six decoupled joints `q̈ = (u + d) / I`, with the disturbance as a state: Φ (18 × 18), Γ (18 × 6), K (18 × 6).
fn model(delay_periods: u32) -> (DMatrix<f64>, DMatrix<f64>, ObserverGains) {
    let mut a = DMatrix::<f64>::zeros(12, 12);
    let mut b = DMatrix::<f64>::zeros(12, 6);
    for j in 0..6 {
        a[(6 + j, j)] = 1.0;
        b[(j, j)] = 1.0 / INERTIA_KG_M2;
    }
    let plant = zoh(&a, &b, H).expect("zoh");
    let mut phi = DMatrix::<f64>::identity(18, 18);
    phi.view_mut((0, 0), (12, 12)).copy_from(&plant.phi);
    phi.view_mut((0, 12), (12, 6)).copy_from(&plant.gamma);
    let mut gamma = DMatrix::<f64>::zeros(18, 6);
    gamma.view_mut((0, 0), (12, 6)).copy_from(&plant.gamma);
    let c = DMatrix::from_fn(6, 18, |i, j| f64::from(u8::from(j == i + 6)));
    let w = DMatrix::from_fn(18, 18, |i, j| match (i == j, i) {
        (true, 0..6) => 1e-4,
        (true, 12..18) => 1e-4,
        _ => 0.0,
    });
    let k = kalman_gain(&phi, &c, &w, &(DMatrix::identity(6, 6) * 1e-10), &DareOptions::default()).expect("kalman");
    let gains = ObserverGains {
        phi: std::array::from_fn(|r| std::array::from_fn(|c| phi[(r, c)])),
        gamma: std::array::from_fn(|r| std::array::from_fn(|c| gamma[(r, c)])),
        k: std::array::from_fn(|r| std::array::from_fn(|c| k[(r, c)])),
        delay_periods,
    };
    (phi, gamma, gains)
}

/// Runs the true model with a constant disturbance and a sinusoidal command for `cycles`, the command acting
/// `delay_periods` late; returns the observer and the true state.
fn run(delay_periods: u32, observer_delay: u32, cycles: usize) -> (Observer, DVector<f64>) {
    let (phi, gamma, mut gains) = model(delay_periods);
    gains.delay_periods = observer_delay;
    let mut obs = Observer::new(&gains).expect("valid");
    let disturbance_nm = Vector6::new(0.05, -0.02, 0.0, 0.01, 0.03, -0.04);
    let mut x = DVector::<f64>::zeros(18);
    x.rows_mut(12, 6).copy_from(&disturbance_nm);
    x.rows_mut(6, 6).fill(0.3);
    let mut in_flight = Vector6::zeros();
    for k in 0..cycles {
        let q = Vector6::from_iterator(x.rows(6, 6).iter().copied());
        obs.update(&q);
        let u = Vector6::repeat((k as f64 * 0.05).sin() * 0.1);
        obs.commanded(&u);
        let acting = if delay_periods == 0 { u } else { std::mem::replace(&mut in_flight, u) };
        x = &phi * &x + &gamma * DVector::from_iterator(6, acting.iter().copied());
    }
    (obs, x)
}

#[test]
fn converges_to_the_true_velocity_and_disturbance_with_and_without_delay() {
    for delay in [0, 1] {
        let (mut obs, x) = run(delay, delay, 3000);
        let q = Vector6::from_iterator(x.rows(6, 6).iter().copied());
        let (q_hat, v_hat) = obs.update(&q);
        let v = Vector6::from_iterator(x.rows(0, 6).iter().copied());
        let d = Vector6::from_iterator(x.rows(12, 6).iter().copied());
        // One period of prediction without the last command's effect: compare against the state it predicted.
        assert!((q_hat - q).amax() < 1e-6, "delay {delay}: angle error {:e}", (q_hat - q).amax());
        assert!((v_hat - v).amax() < 2e-2, "delay {delay}: velocity error {:e}", (v_hat - v).amax());
        assert!((obs.disturbance_nm() - d).amax() < 5e-3, "delay {delay}: disturbance {:?}", obs.disturbance_nm());
    }
}

#[test]
fn ignoring_the_delay_biases_the_velocity() {
    let (mut right, x) = run(1, 1, 3000);
    let (mut wrong, _) = run(1, 0, 3000);
    let q = Vector6::from_iterator(x.rows(6, 6).iter().copied());
    let v = Vector6::from_iterator(x.rows(0, 6).iter().copied());
    let error_right = (right.update(&q).1 - v).amax();
    let error_wrong = (wrong.update(&q).1 - v).amax();
    assert!(error_wrong > 2.0 * error_right, "with delay model {error_right:e}, without {error_wrong:e}");
}

#[test]
fn a_non_finite_measurement_leaves_the_estimate_unchanged_and_bad_gains_are_named() {
    let (_, _, gains) = model(1);
    let mut obs = Observer::new(&gains).expect("valid");
    let (q0, v0) = obs.update(&Vector6::repeat(0.1));
    let (q1, v1) = obs.update(&Vector6::new(f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0));
    assert_eq!((q0, v0), (q1, v1));
    let mut bad = gains.clone();
    bad.k[OBSERVER_STATES - 1][2] = f64::INFINITY;
    assert!(matches!(Observer::new(&bad), Err(GainsError::NonFinite { matrix: "observer K", row: 17, col: 2 })));
    bad = gains;
    bad.delay_periods = 2;
    assert!(matches!(Observer::new(&bad), Err(GainsError::InvalidDelay { delay_periods: 2 })));
}

/// The first measurement starts the estimate there, at rest (not at zero); `reset` starts it again wherever it is.
#[test]
fn the_estimate_starts_at_the_first_measurement_at_rest_and_reset_starts_it_again() {
    let (_, _, gains) = model(1);
    let mut obs = Observer::new(&gains).expect("valid");
    let q0 = Vector6::new(0.3, -0.2, 0.1, 0.4, -0.5, 0.6);
    assert_eq!(obs.update(&q0), (q0, Vector6::zeros()));
    for k in 0..50 {
        obs.update(&(q0 + Vector6::repeat(1e-3 * f64::from(k))));
        obs.commanded(&Vector6::repeat(0.05));
    }
    assert!(obs.update(&(q0 + Vector6::repeat(0.05))).1.amax() > 0.1, "moving before the reset");
    let q1 = Vector6::new(-0.1, 0.2, 0.0, 0.1, 0.0, -0.3);
    obs.reset(&q1);
    assert_eq!(obs.disturbance_nm(), Vector6::zeros());
    assert_eq!(obs.update(&q1), (q1, Vector6::zeros()), "at rest at q1 with nothing in flight");
    // Nothing in flight: with one period of delay the next update acts on the torque commanded before the reset,
    // which the reset must have cleared too.
    obs.commanded(&Vector6::zeros());
    assert_eq!(obs.update(&q1), (q1, Vector6::zeros()), "still at rest: no torque from before the reset");
}

/// `set_matrices` replaces Φ, Γ, K (a schedule's blend): an observer built with other matrices and given these
/// behaves from then on exactly as one built with them; one that is not given them does not.
#[test]
fn set_matrices_makes_an_observer_run_on_the_new_matrices() {
    let (_, _, ours) = model(0);
    let mut other = ours.clone();
    for row in &mut other.k {
        for v in row.iter_mut() {
            *v *= 0.5;
        }
    }
    let matrix =
        |rows: &[[f64; 6]; OBSERVER_STATES]| nalgebra::SMatrix::<f64, OBSERVER_STATES, 6>::from_fn(|r, c| rows[r][c]);
    let phi = nalgebra::SMatrix::<f64, OBSERVER_STATES, OBSERVER_STATES>::from_fn(|r, c| ours.phi[r][c]);
    let mut reference = Observer::new(&ours).expect("valid");
    let mut switched = Observer::new(&other).expect("valid");
    let mut unswitched = Observer::new(&other).expect("valid");
    switched.set_matrices(&phi, &matrix(&ours.gamma), &matrix(&ours.k));
    let mut differs = false;
    for k in 0..30 {
        let q = Vector6::repeat(0.01 * (f64::from(k) * 0.3).sin());
        let a = reference.update(&q);
        assert_eq!(switched.update(&q), a, "cycle {k}");
        differs |= unswitched.update(&q) != a;
    }
    assert!(differs, "the other matrices do give another estimate");
    // A non-finite matrix is not taken: the observer goes on exactly as the reference (a taken NaN would reset it
    // to the measurement, finite but not the same estimate).
    let mut bad = phi;
    bad[(0, 0)] = f64::NAN;
    switched.set_matrices(&bad, &matrix(&ours.gamma), &matrix(&ours.k));
    for k in 0..10 {
        let q = Vector6::repeat(0.02 * (f64::from(k) * 0.7).cos());
        assert_eq!(switched.update(&q), reference.update(&q), "cycle {k} after a refused matrix");
    }
}
