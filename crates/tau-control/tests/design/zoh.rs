//! ZOH discretization against closed forms and a truncated Taylor series.
//!
//! Not here: input validation (see `inputs`).

use approx::assert_relative_eq;
use nalgebra::DMatrix;
use proptest::prelude::*;
use tau_control::zoh;

use crate::support::{Rng, mat, ok, rel_diff};

/// `Φ ≈ Σ (Ah)^k / k!`, `Γ ≈ Σ A^k h^{k+1} / (k+1)! · B`, with `terms` terms.
fn taylor(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64, terms: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let mut phi = DMatrix::zeros(n, n);
    let mut integral = DMatrix::zeros(n, n);
    // term_k = (A h)^k / k!
    let mut term = DMatrix::<f64>::identity(n, n);
    for k in 0..terms {
        phi += &term;
        integral += &term * (h / (k + 1) as f64);
        term = &term * a * (h / (k + 1) as f64);
    }
    (phi, integral * b)
}

#[test]
fn matches_truncated_taylor_series_for_small_and_moderate_periods() {
    let mut rng = Rng::new(11);
    for (n, m) in [(1, 1), (3, 2), (6, 3), (12, 6)] {
        let a = rng.matrix(n, n) * 2.0;
        let b = rng.matrix(n, m);
        for (h, terms) in [(1e-4, 8), (1e-3, 10), (1e-2, 16)] {
            let d = ok(zoh(&a, &b, h));
            let (phi, gamma) = taylor(&a, &b, h, terms);
            assert!(rel_diff(&d.phi, &phi) < 1e-12, "Φ, n = {n}, h = {h}: {:e}", rel_diff(&d.phi, &phi));
            assert!(rel_diff(&d.gamma, &gamma) < 1e-12, "Γ, n = {n}, h = {h}: {:e}", rel_diff(&d.gamma, &gamma));
            assert_eq!(d.period_s, h);
        }
    }
}

#[test]
fn double_integrator_is_exact() {
    for h in [1e-4, 1e-3, 0.1, 1.0, 3.0] {
        // State [q, q̇]: Φ = [[1, h], [0, 1]], Γ = [h²/2, h].
        let d = ok(zoh(&mat(2, 2, &[0.0, 1.0, 0.0, 0.0]), &mat(2, 1, &[0.0, 1.0]), h));
        assert!(rel_diff(&d.phi, &mat(2, 2, &[1.0, h, 0.0, 1.0])) < 1e-14, "Φ, h = {h}");
        assert!(rel_diff(&d.gamma, &mat(2, 1, &[h * h / 2.0, h])) < 1e-14, "Γ, h = {h}");

        // The TAU state order [q̇, q]: Φ = [[1, 0], [h, 1]], Γ = [h, h²/2].
        let d = ok(zoh(&mat(2, 2, &[0.0, 0.0, 1.0, 0.0]), &mat(2, 1, &[1.0, 0.0]), h));
        assert!(rel_diff(&d.phi, &mat(2, 2, &[1.0, 0.0, h, 1.0])) < 1e-14, "Φ, h = {h}");
        assert!(rel_diff(&d.gamma, &mat(2, 1, &[h, h * h / 2.0])) < 1e-14, "Γ, h = {h}");
    }
}

#[test]
fn scalar_first_order_lag_matches_closed_form() {
    for (a, b, h) in [(-3.0, 2.0, 0.01), (-200.0, 1.0, 1e-3), (0.5, -4.0, 0.2), (-1e-6, 1.0, 1e-3)] {
        let d = ok(zoh(&mat(1, 1, &[a]), &mat(1, 1, &[b]), h));
        let phi = (a * h).exp();
        let gamma = (a * h).exp_m1() / a * b;
        assert_relative_eq!(d.phi[(0, 0)], phi, epsilon = 0.0, max_relative = 1e-14);
        assert_relative_eq!(d.gamma[(0, 0)], gamma, epsilon = 0.0, max_relative = 1e-14);
    }
}

#[test]
fn harmonic_oscillator_matches_closed_form() {
    // ẍ = −ω² x + u, state [x, ẋ].
    let (omega, h) = (30.0_f64, 1e-3);
    let d = ok(zoh(&mat(2, 2, &[0.0, 1.0, -omega * omega, 0.0]), &mat(2, 1, &[0.0, 1.0]), h));
    let (s, c) = (omega * h).sin_cos();
    let phi = mat(2, 2, &[c, s / omega, -omega * s, c]);
    let gamma = mat(2, 1, &[(1.0 - c) / (omega * omega), s / omega]);
    assert!(rel_diff(&d.phi, &phi) < 1e-14);
    assert!(rel_diff(&d.gamma, &gamma) < 1e-13);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Sampling twice at h equals sampling once at 2h: Φ₂ₕ = Φₕ², Γ₂ₕ = Φₕ Γₕ + Γₕ.
    #[test]
    fn semigroup_property(
        (n, m, a, b) in (1usize..=6, 1usize..=3).prop_flat_map(|(n, m)| (
            Just(n),
            Just(m),
            proptest::collection::vec(-3.0f64..3.0, n * n),
            proptest::collection::vec(-1.0f64..1.0, n * m),
        )),
        h in 1e-4f64..0.05,
    ) {
        let a = DMatrix::from_vec(n, n, a);
        let b = DMatrix::from_vec(n, m, b);
        let once = ok(zoh(&a, &b, h));
        let twice = ok(zoh(&a, &b, 2.0 * h));
        prop_assert!(rel_diff(&twice.phi, &(&once.phi * &once.phi)) < 1e-12);
        prop_assert!(rel_diff(&twice.gamma, &(&once.phi * &once.gamma + &once.gamma)) < 1e-12);
    }
}
