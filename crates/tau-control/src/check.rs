//! Input validation and bounded decompositions shared by the design functions.
//!
//! Every check turns a bad input into a [`ControlError`] naming the matrix; every decomposition runs with
//! an iteration bound and reports non-convergence as a value instead of looping or panicking.
//!
//! Not here: any design math; this module only says whether inputs are usable.

use nalgebra::{Cholesky, Complex, DMatrix, DVector, Dyn, SVD, SymmetricEigen};

use crate::ControlError;

/// Largest accepted `‖M − Mᵀ‖_F / ‖M‖_F` for a matrix that must be symmetric.
pub(crate) const SYMMETRY_RTOL: f64 = 1e-10;

/// A symmetric matrix is accepted as positive semidefinite if `λ_min ≥ −PSD_RTOL · max|λ|`.
pub(crate) const PSD_RTOL: f64 = 1e-12;

/// A symmetric matrix is accepted as positive definite if `λ_min > 0` and `λ_max / λ_min ≤ PD_CONDITION_MAX`.
pub(crate) const PD_CONDITION_MAX: f64 = 1e12;

/// Iteration budget per dimension for the iterative decompositions (QR sweeps, Jacobi/SVD steps).
const DECOMPOSITION_ITERATIONS_PER_DIM: usize = 1_000;

fn decomposition_budget(dim: usize) -> usize {
    DECOMPOSITION_ITERATIONS_PER_DIM.saturating_mul(dim.max(1))
}

/// Fails if `m` has no rows or no columns.
pub(crate) fn non_empty(m: &DMatrix<f64>, name: &'static str) -> Result<(), ControlError> {
    if m.nrows() == 0 || m.ncols() == 0 {
        return Err(ControlError::Empty { matrix: name, rows: m.nrows(), cols: m.ncols() });
    }
    Ok(())
}

/// Checks that `m` is non-empty and square; returns its dimension.
pub(crate) fn square(m: &DMatrix<f64>, name: &'static str) -> Result<usize, ControlError> {
    non_empty(m, name)?;
    if m.nrows() != m.ncols() {
        return Err(ControlError::NotSquare { matrix: name, rows: m.nrows(), cols: m.ncols() });
    }
    Ok(m.nrows())
}

/// Checks that `m` is exactly `rows × cols`.
pub(crate) fn shape(
    m: &DMatrix<f64>,
    name: &'static str,
    rows: usize,
    cols: usize,
    rule: &'static str,
) -> Result<(), ControlError> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(ControlError::ShapeMismatch {
            matrix: name,
            found_rows: m.nrows(),
            found_cols: m.ncols(),
            expected_rows: rows,
            expected_cols: cols,
            rule,
        });
    }
    Ok(())
}

/// Checks that every entry of `m` is finite.
pub(crate) fn finite(m: &DMatrix<f64>, name: &'static str) -> Result<(), ControlError> {
    for col in 0..m.ncols() {
        for row in 0..m.nrows() {
            if !m[(row, col)].is_finite() {
                return Err(ControlError::NonFinite { matrix: name, row, col });
            }
        }
    }
    Ok(())
}

/// Checks that an intermediate result is finite; reports a breakdown otherwise.
pub(crate) fn finite_result(m: &DMatrix<f64>, what: &'static str) -> Result<(), ControlError> {
    if m.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(ControlError::NumericalBreakdown { what }) }
}

/// Checks that the square matrix `m` is symmetric up to [`SYMMETRY_RTOL`]; returns `(m + mᵀ) / 2`.
pub(crate) fn symmetric(m: &DMatrix<f64>, name: &'static str) -> Result<DMatrix<f64>, ControlError> {
    let norm = m.norm();
    let asymmetry = (m - m.transpose()).norm();
    let asymmetry_rel = if norm > 0.0 { asymmetry / norm } else { 0.0 };
    if asymmetry_rel > SYMMETRY_RTOL {
        return Err(ControlError::NotSymmetric { matrix: name, asymmetry_rel, limit: SYMMETRY_RTOL });
    }
    Ok(symmetrize(m))
}

/// `(m + mᵀ) / 2`.
pub(crate) fn symmetrize(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// Eigen-decomposition of a symmetric matrix with a bounded iteration count.
pub(crate) fn symmetric_eigen(m: &DMatrix<f64>, what: &'static str) -> Result<SymmetricEigen<f64, Dyn>, ControlError> {
    SymmetricEigen::try_new(m.clone(), f64::EPSILON, decomposition_budget(m.nrows()))
        .ok_or(ControlError::NumericalBreakdown { what })
}

/// Checks that the symmetric matrix `m` is positive semidefinite up to [`PSD_RTOL`].
pub(crate) fn positive_semidefinite(m: &DMatrix<f64>, name: &'static str) -> Result<(), ControlError> {
    let eigen = symmetric_eigen(m, "symmetric eigen-decomposition of a weight matrix did not converge")?;
    let min = eigen.eigenvalues.min();
    let max_abs = eigen.eigenvalues.amax();
    if min < -PSD_RTOL * max_abs {
        return Err(ControlError::NotPositiveSemidefinite { matrix: name, min_eigenvalue: min });
    }
    Ok(())
}

/// Checks that the symmetric matrix `m` is positive definite and not worse conditioned than
/// [`PD_CONDITION_MAX`]; returns its Cholesky factor.
pub(crate) fn positive_definite(m: &DMatrix<f64>, name: &'static str) -> Result<Cholesky<f64, Dyn>, ControlError> {
    let eigen = symmetric_eigen(m, "symmetric eigen-decomposition of a weight matrix did not converge")?;
    let min = eigen.eigenvalues.min();
    let max = eigen.eigenvalues.max();
    if min <= 0.0 {
        return Err(ControlError::NotPositiveDefinite { matrix: name, min_eigenvalue: min });
    }
    let condition = max / min;
    if condition > PD_CONDITION_MAX {
        return Err(ControlError::IllConditioned { matrix: name, condition, limit: PD_CONDITION_MAX });
    }
    Cholesky::new(m.clone()).ok_or(ControlError::NotPositiveDefinite { matrix: name, min_eigenvalue: min })
}

/// Symmetric square root of a positive semidefinite matrix (negative rounding eigenvalues clipped to 0).
pub(crate) fn psd_sqrt(m: &DMatrix<f64>) -> Result<DMatrix<f64>, ControlError> {
    let eigen = symmetric_eigen(m, "symmetric eigen-decomposition of Q did not converge")?;
    let roots = eigen.eigenvalues.map(|l| l.max(0.0).sqrt());
    let v = &eigen.eigenvectors;
    Ok(symmetrize(&(v * DMatrix::from_diagonal(&roots) * v.transpose())))
}

/// Eigenvalues of a general real square matrix (see [`crate::eigen`]), sorted by decreasing magnitude.
pub(crate) fn eigenvalues(m: &DMatrix<f64>, what: &'static str) -> Result<Vec<Complex<f64>>, ControlError> {
    let mut values = crate::eigen::eigenvalues(m).ok_or(ControlError::NumericalBreakdown { what })?;
    values.sort_by(|x, y| y.norm().total_cmp(&x.norm()).then(y.im.total_cmp(&x.im)));
    Ok(values)
}

/// Singular values of `m` (unordered), with a bounded iteration count.
pub(crate) fn singular_values(m: &DMatrix<f64>, what: &'static str) -> Result<DVector<f64>, ControlError> {
    let budget = decomposition_budget(m.nrows().max(m.ncols()));
    SVD::try_new_unordered(m.clone(), false, false, f64::EPSILON, budget)
        .map(|svd| svd.singular_values)
        .ok_or(ControlError::NumericalBreakdown { what })
}

/// 2-norm condition number `σ_max / σ_min` (infinite if singular).
pub(crate) fn condition_number(m: &DMatrix<f64>, what: &'static str) -> Result<f64, ControlError> {
    let s = singular_values(m, what)?;
    let max = s.max();
    let min = s.min();
    Ok(if min > 0.0 { max / min } else { f64::INFINITY })
}
