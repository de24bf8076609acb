//! DARE (SDA) and LQR: closed forms, random systems against the Riccati recursion, the PBH checks.
//!
//! Not here: the TAU-like LQI design (see `lqi`).

use approx::assert_relative_eq;
use nalgebra::{Complex, DMatrix};
use proptest::prelude::*;
use tau_control::{
    ControlError, DareOptions, check_detectable, check_stabilizable, dare_residual_rel, dlqr, dlqr_with, solve_dare,
};

use crate::support::{Rng, check_err, diag, mat, ok, rel_diff, riccati_recursion, spectral_radius};

/// Positive root of the scalar DARE `p = a²p − a²b²p²/(r + b²p) + q`, i.e. of
/// `b² p² + (r(1 − a²) − q b²) p − q r = 0`, in a cancellation-free form.
fn scalar_dare(a: f64, b: f64, q: f64, r: f64) -> f64 {
    let beta = r * (1.0 - a * a) - q * b * b;
    let disc = (beta * beta + 4.0 * b * b * q * r).sqrt();
    if beta <= 0.0 { (disc - beta) / (2.0 * b * b) } else { 2.0 * q * r / (beta + disc) }
}

#[test]
fn scalar_dare_matches_quadratic_formula() {
    // (a, b, q, r): stable, marginal, unstable plants; cheap and expensive control; singular q with a
    // stable a (detectable).
    let cases = [
        (0.5, 1.0, 1.0, 1.0),
        (1.0, 1.0, 1.0, 1.0),
        (2.0, 1.0, 1.0, 1.0),
        (1.0, 1e-3, 1e6, 1.0),
        (0.999, 0.3, 1e8, 1e-2),
        (-1.7, 0.2, 3.0, 50.0),
        (1.2, -2.0, 1e-4, 1e4),
        (0.3, 1.0, 0.0, 1.0),
    ];
    for (a, b, q, r) in cases {
        let expected = scalar_dare(a, b, q, r);
        let lqr = ok(dlqr(&mat(1, 1, &[a]), &mat(1, 1, &[b]), &mat(1, 1, &[q]), &mat(1, 1, &[r])));
        let p = lqr.p[(0, 0)];
        assert_relative_eq!(p, expected, epsilon = 0.0, max_relative = 1e-12);
        let k = b * p * a / (r + b * b * p);
        assert_relative_eq!(lqr.k[(0, 0)], k, epsilon = 0.0, max_relative = 1e-12);
        assert_relative_eq!((a - b * k).abs(), lqr.spectral_radius, epsilon = 1e-12);
        assert!(lqr.spectral_radius < 1.0);
    }
}

/// A random problem: A with spectral radius around `radius`, generic B, Q = FᵀF (possibly singular),
/// R = GᵀG + 0.1 I.
fn random_problem(
    rng: &mut Rng,
    n: usize,
    m: usize,
    radius: f64,
    q_rank: usize,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let a = rng.matrix(n, n) * (radius / (n as f64 / 3.0).sqrt());
    let b = rng.matrix(n, m);
    let f = rng.matrix(q_rank, n);
    let g = rng.matrix(m, m);
    let q = f.transpose() * f;
    let r = g.transpose() * g + DMatrix::identity(m, m) * 0.1;
    (a, b, q, r)
}

/// Closed loops with `‖A − BK‖_F` above this are outside what `f64` can solve to a `1e-10` residual by
/// any method: the residual of the exactly rounded solution is already of order `ε‖A − BK‖²`. Measured
/// over 3000 random cases: below the bound the worst residual was `1.3e-11`; above it, up to `3e-10`
/// after refinement (SDA alone: up to `7e-3`), while the Riccati recursion reached only `7e-8`.
const WELL_CONDITIONED_CLOSED_LOOP_NORM: f64 = 1e3;

/// Checks all properties a DARE/LQR result must have, against the plain Riccati recursion. Returns
/// whether the problem was in the well-conditioned class (where the `1e-10` residual is required).
fn check_dare_properties(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> bool {
    let opts = DareOptions { residual_rel_max: f64::INFINITY, ..DareOptions::default() };
    let lqr = ok(dlqr_with(a, b, q, r, &opts));
    let p = &lqr.p;
    let closed_loop = a - b * &lqr.k;
    let closed_loop_norm = closed_loop.norm();

    assert_eq!(p, &p.transpose(), "P must be exactly symmetric");
    let min_eig = p.clone().symmetric_eigenvalues().min();
    assert!(min_eig >= -1e-10 * p.norm(), "P not PSD: λ_min = {min_eig:e}");
    assert!(lqr.spectral_radius < 1.0, "closed loop unstable: {}", lqr.spectral_radius);

    // Eigenvalues cross-checked against trace and determinant of A − BK (tolerances scaled by the
    // rounding bounds: ‖A − BK‖ for the trace, the Hadamard bound Π‖column‖ for the determinant).
    let values = &lqr.closed_loop_eigenvalues;
    assert_eq!(values.len(), a.nrows());
    assert_eq!(spectral_radius(values), lqr.spectral_radius);
    let sum: Complex<f64> = values.iter().sum();
    let product: Complex<f64> = values.iter().product();
    let hadamard: f64 = closed_loop.column_iter().map(|c| c.norm()).product();
    assert!(
        (sum - Complex::new(closed_loop.trace(), 0.0)).norm() < 1e-12 * closed_loop_norm.max(1.0) * a.nrows() as f64,
        "trace of A − BK"
    );
    assert!(
        (product - Complex::new(closed_loop.determinant(), 0.0)).norm() < 1e-12 * hadamard.max(1.0),
        "det of A − BK"
    );

    // Riccati recursion: its error decreases by about ρ² per step.
    let rho = lqr.spectral_radius.max(1e-3);
    let steps = ((1e-14f64.ln() / (2.0 * rho.ln())).ceil() as usize + 50).min(200_000);
    let recursion = riccati_recursion(a, b, q, r, steps);
    let recursion_residual = ok(dare_residual_rel(a, b, q, r, &recursion));
    let independent = ok(dare_residual_rel(a, b, q, r, p));
    assert_eq!(independent, lqr.residual_rel, "reported residual must be the documented formula");

    let well_conditioned = closed_loop_norm <= WELL_CONDITIONED_CLOSED_LOOP_NORM;
    if well_conditioned {
        assert!(lqr.residual_rel < 1e-10, "residual {:e} (‖A − BK‖ = {closed_loop_norm:.1e})", lqr.residual_rel);
        let diff = rel_diff(p, &recursion);
        assert!(diff < 1e-8, "SDA vs Riccati recursion ({steps} steps, ρ = {rho}): {diff:e}");
    } else {
        // Beyond f64's reach for 1e-10; SDA + refinement must still beat the reference method.
        assert!(
            lqr.residual_rel <= recursion_residual.max(1e-10),
            "residual {:e} worse than the recursion's {recursion_residual:e}",
            lqr.residual_rel
        );
    }
    well_conditioned
}

#[test]
fn seeded_random_systems_of_several_sizes() {
    let mut rng = Rng::new(2024);
    let mut checked = 0;
    for n in 1..=8 {
        for m in 1..=3 {
            for (radius, q_rank) in [(0.6, n), (1.4, n), (1.1, 1.max(n / 2))] {
                let (a, b, q, r) = random_problem(&mut rng, n, m, radius, q_rank);
                // Generic data is stabilizable and detectable; skip the measure-zero exceptions.
                let q_sqrt = matrix_sqrt(&q);
                if check_stabilizable(&a, &b, 1e-6).is_err() || check_detectable(&a, &q_sqrt, 1e-6).is_err() {
                    continue;
                }
                assert!(check_dare_properties(&a, &b, &q, &r), "seeded system n={n} m={m} is ill-conditioned");
                checked += 1;
            }
        }
    }
    assert!(checked >= 60, "only {checked} of 72 seeded systems were usable");
}

fn matrix_sqrt(q: &DMatrix<f64>) -> DMatrix<f64> {
    let eigen = q.clone().symmetric_eigen();
    let roots = eigen.eigenvalues.map(|l| l.max(0.0).sqrt());
    &eigen.eigenvectors * DMatrix::from_diagonal(&roots) * eigen.eigenvectors.transpose()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn random_stabilizable_systems_satisfy_the_dare(
        (n, m, a, b, f, g) in (1usize..=8, 1usize..=3).prop_flat_map(|(n, m)| (
            Just(n),
            Just(m),
            proptest::collection::vec(-1.0f64..1.0, n * n),
            proptest::collection::vec(-1.0f64..1.0, n * m),
            proptest::collection::vec(-1.0f64..1.0, n * n),
            proptest::collection::vec(-1.0f64..1.0, m * m),
        )),
        radius in 0.2f64..1.6,
    ) {
        let a = DMatrix::from_vec(n, n, a) * (radius / (n as f64 / 3.0).sqrt());
        let b = DMatrix::from_vec(n, m, b);
        let f = DMatrix::from_vec(n, n, f);
        let g = DMatrix::from_vec(m, m, g);
        let q = f.transpose() * &f + DMatrix::identity(n, n) * 1e-3;
        let r = g.transpose() * g + DMatrix::identity(m, m) * 0.1;
        prop_assume!(check_stabilizable(&a, &b, 1e-6).is_ok());
        check_dare_properties(&a, &b, &q, &r);
    }
}

#[test]
fn weight_scaling_leaves_gain_unchanged() {
    let mut rng = Rng::new(77);
    let (a, b, q, r) = random_problem(&mut rng, 5, 2, 1.2, 5);
    let base = ok(dlqr(&a, &b, &q, &r));
    for scale in [1e-6, 1e3, 1e8] {
        let scaled = ok(dlqr(&a, &b, &(&q * scale), &(&r * scale)));
        assert!(rel_diff(&scaled.k, &base.k) < 1e-9, "K changed under scale {scale}");
        assert!(rel_diff(&(scaled.p / scale), &base.p) < 1e-9, "P/scale changed under scale {scale}");
        assert!(scaled.residual_rel < 1e-10);
    }
}

#[test]
fn unstable_uncontrollable_real_mode_is_rejected_by_name() {
    // Mode 1.5 is not driven by the input.
    let a = diag(&[1.5, 0.5]);
    let b = mat(2, 1, &[0.0, 1.0]);
    let q = DMatrix::identity(2, 2);
    let r = DMatrix::identity(1, 1);
    let is_15 = |e: &ControlError| matches!(e, ControlError::NotStabilizable { eigenvalue, .. } if (eigenvalue - Complex::new(1.5, 0.0)).norm() < 1e-12);
    check_err(check_stabilizable(&a, &b, 0.0), is_15, &["not stabilizable", "1.500000000", "|λ| = 1.500000"]);
    check_err(solve_dare(&a, &b, &q, &r, &DareOptions::default()), is_15, &["not stabilizable"]);
    check_err(dlqr(&a, &b, &q, &r), is_15, &["add or reroute an actuator"]);
}

#[test]
fn unstable_uncontrollable_complex_pair_is_rejected_by_name() {
    // A rotation by 0.4 rad growing by 1.2 per step, decoupled from the input; one controlled state.
    let (s, c) = 0.4f64.sin_cos();
    let a = mat(3, 3, &[1.2 * c, -1.2 * s, 0.0, 1.2 * s, 1.2 * c, 0.0, 0.0, 0.0, 0.9]);
    let b = mat(3, 1, &[0.0, 0.0, 1.0]);
    check_err(
        check_stabilizable(&a, &b, 0.0),
        |e| {
            matches!(e, ControlError::NotStabilizable { eigenvalue, .. }
                if (eigenvalue - Complex::from_polar(1.2, 0.4)).norm() < 1e-12)
        },
        &["not stabilizable", "i (|λ| = 1.200000)"],
    );
}

#[test]
fn uncontrollable_integrator_is_rejected_and_stable_uncontrollable_mode_is_accepted() {
    // A sampled double integrator whose position is not driven (input only on a separate state).
    let a = mat(3, 3, &[1.0, 1e-3, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5]);
    let b = mat(3, 1, &[0.0, 0.0, 1.0]);
    check_err(
        check_stabilizable(&a, &b, 1e-6),
        |e| matches!(e, ControlError::NotStabilizable { eigenvalue, .. } if (eigenvalue.norm() - 1.0).abs() < 1e-6),
        &["not stabilizable"],
    );

    // An uncontrollable but stable mode (0.5) is fine: stabilizable, not controllable.
    let a = diag(&[2.0, 0.5]);
    let b = mat(2, 1, &[1.0, 0.0]);
    assert_eq!(check_stabilizable(&a, &b, 1e-6), Ok(()));
    let lqr = ok(dlqr(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)));
    assert!(lqr.spectral_radius < 1.0 && lqr.residual_rel < 1e-12);
    assert!((lqr.closed_loop_eigenvalues.iter().filter(|z| (*z - Complex::new(0.5, 0.0)).norm() < 1e-12)).count() == 1);
}

#[test]
fn undetectable_unstable_mode_is_rejected_by_name() {
    // Mode 2 carries no cost: the DARE's PSD solution would not stabilize it.
    let a = diag(&[2.0, 0.5]);
    let b = mat(2, 1, &[1.0, 1.0]);
    let q = diag(&[0.0, 1.0]);
    check_err(
        solve_dare(&a, &b, &q, &DMatrix::identity(1, 1), &DareOptions::default()),
        |e| matches!(e, ControlError::NotDetectable { eigenvalue, .. } if (eigenvalue - Complex::new(2.0, 0.0)).norm() < 1e-12),
        &["not detectable", "2.000000000", "give that mode a positive weight in Q"],
    );
    check_err(
        check_detectable(&a, &mat(1, 2, &[0.0, 1.0]), 0.0),
        |e| matches!(e, ControlError::NotDetectable { .. }),
        &["not detectable"],
    );
    // Singular Q that does see the unstable mode: detectable, solvable.
    let q = diag(&[1.0, 0.0]);
    let solution = ok(solve_dare(&a, &b, &q, &DMatrix::identity(1, 1), &DareOptions::default()));
    assert!(solution.residual_rel < 1e-12);
}

#[test]
fn iteration_bound_is_an_error_with_iterations_and_last_change() {
    let a = mat(2, 2, &[1.0, 1e-3, 0.0, 1.0]);
    let b = mat(2, 1, &[5e-7, 1e-3]);
    let opts = DareOptions { max_iterations: 2, ..DareOptions::default() };
    check_err(
        solve_dare(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1), &opts),
        |e| matches!(e, ControlError::DidNotConverge { iterations: 2, last_change_rel, .. } if *last_change_rel > 1e-12),
        &["did not converge in 2 iterations", "raise max_iterations"],
    );
    // The same problem with the default bound converges.
    let solution = ok(solve_dare(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1), &DareOptions::default()));
    assert!(solution.iterations > 2 && solution.iterations < 40, "{} iterations", solution.iterations);
    assert!(solution.residual_rel < 1e-12 && solution.last_change_rel <= 1e-12);
}

#[test]
fn residual_of_a_wrong_candidate_is_large() {
    let a = mat(1, 1, &[2.0]);
    let b = mat(1, 1, &[1.0]);
    let q = mat(1, 1, &[1.0]);
    let r = mat(1, 1, &[1.0]);
    let exact = scalar_dare(2.0, 1.0, 1.0, 1.0);
    assert!(ok(dare_residual_rel(&a, &b, &q, &r, &mat(1, 1, &[exact]))) < 1e-15);
    assert!(ok(dare_residual_rel(&a, &b, &q, &r, &mat(1, 1, &[1.01 * exact]))) > 1e-3);
}

#[test]
fn regression_sda_alone_misses_the_residual_and_newton_refinement_recovers_it() {
    // Seed found by search: a single input stabilizing a six-state plant with spectral radius 1.6.
    // SDA alone stops at a residual of 2.3e-9 (rejected by the default bound); one or two Newton steps
    // bring it to about 2e-13.
    let mut rng = Rng::new(2578);
    let (a, b, q, r) = random_problem(&mut rng, 6, 1, 1.6, 6);
    let sda_only = DareOptions { max_refinement_steps: 0, ..DareOptions::default() };
    check_err(
        solve_dare(&a, &b, &q, &r, &sda_only),
        |e| matches!(e, ControlError::ResidualTooLarge { residual_rel, .. } if *residual_rel > 1e-9),
        &["DARE solution is inaccurate"],
    );
    let refined = ok(solve_dare(&a, &b, &q, &r, &DareOptions::default()));
    assert!(refined.refinement_steps >= 1);
    assert!(refined.residual_rel < 1e-12, "refined residual {:e}", refined.residual_rel);
    assert!(check_dare_properties(&a, &b, &q, &r));
}
