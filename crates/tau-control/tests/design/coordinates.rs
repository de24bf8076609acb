//! The change to output coordinates `Ã = C A C⁻¹`, `B̃ = C B` (thesis eq. 9-10).
//!
//! Not here: the ZOH that follows it (see `zoh`).

use nalgebra::DMatrix;
use tau_control::{ControlError, to_output_coordinates};

use crate::support::{Rng, check_err, diag, mat, ok, orthogonal, rel_diff};

#[test]
fn rotated_and_scaled_basis_is_undone() {
    // The original model (A₀, B₀) seen through a basis with a closed-form inverse:
    // C = U S (U orthogonal, S diagonal), C⁻¹ = S⁻¹ Uᵀ. With A = C⁻¹ A₀ C, B = C⁻¹ B₀ the change back
    // must return A₀ and B₀.
    let mut rng = Rng::new(5);
    for n in [2, 4, 12] {
        let a0 = rng.matrix(n, n) * 3.0;
        let b0 = rng.matrix(n, 3);
        let u = orthogonal(n, &mut rng);
        let s: Vec<f64> = (0..n).map(|i| 0.25 * 1.5f64.powi(i as i32)).collect();
        let s_inv: Vec<f64> = s.iter().map(|x| 1.0 / x).collect();
        let c = &u * diag(&s);
        let c_inv = diag(&s_inv) * u.transpose();
        let a = &c_inv * &a0 * &c;
        let b = &c_inv * &b0;

        let changed = ok(to_output_coordinates(&a, &b, &c));
        assert!(rel_diff(&changed.a_tilde, &a0) < 1e-12, "Ã, n = {n}: {:e}", rel_diff(&changed.a_tilde, &a0));
        assert!(rel_diff(&changed.b_tilde, &b0) < 1e-12, "B̃, n = {n}");
        let condition = s.iter().fold(0.0f64, |x, &y| x.max(y)) / s.iter().fold(f64::INFINITY, |x, &y| x.min(y));
        assert!((changed.condition - condition).abs() < 1e-9 * condition, "condition, n = {n}");
    }
}

#[test]
fn permutation_reorders_states() {
    // ADAMS order [q, q̇] to the thesis order [q̇, q] for one joint with damping.
    let a = mat(2, 2, &[0.0, 1.0, 0.0, -0.4]);
    let b = mat(2, 1, &[0.0, 200.0]);
    let c = mat(2, 2, &[0.0, 1.0, 1.0, 0.0]);
    let changed = ok(to_output_coordinates(&a, &b, &c));
    assert!(rel_diff(&changed.a_tilde, &mat(2, 2, &[-0.4, 0.0, 1.0, 0.0])) < 1e-15);
    assert!(rel_diff(&changed.b_tilde, &mat(2, 1, &[200.0, 0.0])) < 1e-15);
    assert!((changed.condition - 1.0).abs() < 1e-15);
}

#[test]
fn ill_conditioned_or_singular_output_map_is_rejected() {
    let a = DMatrix::identity(2, 2);
    let b = mat(2, 1, &[1.0, 1.0]);
    check_err(
        to_output_coordinates(&a, &b, &mat(2, 2, &[1.0, 0.0, 0.0, 1e-12])),
        |e| matches!(e, ControlError::IllConditioned { matrix: "C", condition, .. } if (*condition - 1e12).abs() < 1e3),
        &["matrix C is ill-conditioned", "1.000e12"],
    );
    check_err(
        to_output_coordinates(&a, &b, &mat(2, 2, &[1.0, 2.0, 2.0, 4.0])),
        |e| matches!(e, ControlError::IllConditioned { matrix: "C", .. }),
        &["matrix C is ill-conditioned"],
    );
}
