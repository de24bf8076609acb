//! Popov-Belevitch-Hautus tests of discrete-time stabilizability and detectability.
//!
//! For each eigenvalue `λ` of the discrete `A` with `|λ| ≥ 1 − margin`, `[λI − A, B]` must have full row
//! rank (stabilizability), or `[λI − A; C]` full column rank (detectability). Complex `λ` are handled
//! through the real embedding `M = X + iY ↦ [[X, −Y], [Y, X]]`, whose singular values are those of `M`,
//! each twice; rank is decided by an SVD with the relative threshold [`PBH_RANK_RTOL`].
//!
//! Not here: continuous-time tests (`Re λ ≥ 0`); the design works on the sampled plant only.

use nalgebra::{Complex, DMatrix};

use crate::ControlError;
use crate::check;

/// `[λI − A, B]` counts as rank deficient when `σ_min ≤ PBH_RANK_RTOL · σ_max`.
///
/// An eigenvalue computed in floating point is the exact eigenvalue of a matrix within about `ε‖A‖`, so
/// at an uncontrollable mode `σ_min / σ_max` is of order `1e-16` for a simple eigenvalue and up to about
/// `√ε ≈ 1e-8` for a defective one. On the augmented TAU-like plant at 1 kHz the ratio is `2.5e-3` for
/// stabilizability and `1e-4` for detectability with the thesis weights, so the threshold leaves five
/// orders of magnitude on either side for well-posed problems.
pub const PBH_RANK_RTOL: f64 = 1e-9;

/// Checks that the discrete pair `(A, B)` is stabilizable: no eigenvalue with `|λ| ≥ 1 − margin` is
/// unreachable from the inputs.
///
/// `margin ≥ 0` widens the unit circle inward, so that modes that are stable only on paper
/// (`|λ| = 1 − 1e-12`, or an integrator computed as `0.99999999`) must also be controllable.
/// Returns `Ok(())` or the first offending eigenvalue (largest magnitude first).
///
/// # Errors
/// Shape/finiteness errors for `A` (n×n) and `B` (n×m); [`ControlError::InvalidOption`] unless
/// `0 ≤ margin < 1`; [`ControlError::NotStabilizable`] with the eigenvalue;
/// [`ControlError::NumericalBreakdown`] if an eigenvalue or singular value computation does not converge.
pub fn check_stabilizable(a: &DMatrix<f64>, b: &DMatrix<f64>, margin: f64) -> Result<(), ControlError> {
    let n = check::square(a, "A")?;
    check::non_empty(b, "B")?;
    check::shape(b, "B", n, b.ncols(), "one row per state of A")?;
    check::finite(a, "A")?;
    check::finite(b, "B")?;
    check_margin(margin)?;
    match first_unreachable_mode(a, b, margin)? {
        None => Ok(()),
        Some((eigenvalue, sigma_ratio)) => Err(ControlError::NotStabilizable { eigenvalue, sigma_ratio }),
    }
}

/// Checks that the discrete pair `(A, C)` is detectable: no eigenvalue with `|λ| ≥ 1 − margin` is
/// invisible in the output `C` (p×n).
///
/// For the DARE the output is `C = Q^{1/2}`: a mode that is not detectable carries no cost, so the
/// Riccati solution would leave it (unstable) alone. With `Q` positive definite the pair is always
/// detectable; the check matters for singular weights.
///
/// # Errors
/// As [`check_stabilizable`], with [`ControlError::NotDetectable`] naming the eigenvalue.
pub fn check_detectable(a: &DMatrix<f64>, c: &DMatrix<f64>, margin: f64) -> Result<(), ControlError> {
    let n = check::square(a, "A")?;
    check::non_empty(c, "C")?;
    check::shape(c, "C", c.nrows(), n, "one column per state of A")?;
    check::finite(a, "A")?;
    check::finite(c, "C")?;
    check_margin(margin)?;
    // (A, C) detectable ⇔ (Aᵀ, Cᵀ) stabilizable: the eigenvalues are the same and
    // rank [λI − A; C] = rank [λI − Aᵀ, Cᵀ] (for real A, C and conjugate λ, which is also an eigenvalue).
    match first_unreachable_mode(&a.transpose(), &c.transpose(), margin)? {
        None => Ok(()),
        Some((eigenvalue, sigma_ratio)) => Err(ControlError::NotDetectable { eigenvalue, sigma_ratio }),
    }
}

fn check_margin(margin: f64) -> Result<(), ControlError> {
    if !(0.0..1.0).contains(&margin) {
        return Err(ControlError::InvalidOption {
            option: "margin",
            value: margin,
            rule: "the unit-circle margin must satisfy 0 ≤ margin < 1",
        });
    }
    Ok(())
}

/// The first eigenvalue with `|λ| ≥ 1 − margin` at which `[λI − A, B]` is rank deficient, with its
/// `σ_min / σ_max`. Inputs are already validated.
pub(crate) fn first_unreachable_mode(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    margin: f64,
) -> Result<Option<(Complex<f64>, f64)>, ControlError> {
    let eigenvalues = check::eigenvalues(a, "QR eigenvalue iteration on A did not converge")?;
    let mut tested: Vec<Complex<f64>> = Vec::new();
    for lambda in eigenvalues {
        if lambda.norm() < 1.0 - margin {
            // Sorted by decreasing magnitude: all further ones are inside too.
            break;
        }
        if lambda.im < 0.0 {
            // The conjugate (tested too) gives the same rank.
            continue;
        }
        if tested.contains(&lambda) {
            // Repeated eigenvalue (e.g. six joint integrators at exactly 1): same matrix, same rank.
            continue;
        }
        tested.push(lambda);
        let ratio = pbh_sigma_ratio(a, b, lambda)?;
        if ratio <= PBH_RANK_RTOL {
            return Ok(Some((lambda, ratio)));
        }
    }
    Ok(None)
}

/// `σ_min / σ_max` of `[λI − A, B]` (0 if the matrix is zero).
pub(crate) fn pbh_sigma_ratio(a: &DMatrix<f64>, b: &DMatrix<f64>, lambda: Complex<f64>) -> Result<f64, ControlError> {
    let n = a.nrows();
    let m = b.ncols();
    let mut re = DMatrix::<f64>::zeros(n, n + m);
    re.view_mut((0, 0), (n, n)).copy_from(&(-a));
    for i in 0..n {
        re[(i, i)] += lambda.re;
    }
    re.view_mut((0, n), (n, m)).copy_from(b);

    let matrix = if lambda.im == 0.0 {
        re
    } else {
        // Imaginary part of [λI − A, B] is [Im(λ)·I, 0].
        let mut im = DMatrix::<f64>::zeros(n, n + m);
        for i in 0..n {
            im[(i, i)] = lambda.im;
        }
        let mut embedded = DMatrix::<f64>::zeros(2 * n, 2 * (n + m));
        embedded.view_mut((0, 0), (n, n + m)).copy_from(&re);
        embedded.view_mut((0, n + m), (n, n + m)).copy_from(&(-&im));
        embedded.view_mut((n, 0), (n, n + m)).copy_from(&im);
        embedded.view_mut((n, n + m), (n, n + m)).copy_from(&re);
        embedded
    };
    let sigma = check::singular_values(&matrix, "SVD in the PBH rank test did not converge")?;
    let max = sigma.max();
    let min = sigma.min();
    Ok(if max > 0.0 { min / max } else { 0.0 })
}
