//! From the exported continuous model to the sampled one: the change to output (joint) coordinates
//! (thesis eq. 9-10) and the zero-order-hold discretization (thesis eq. 11-13).
//!
//! Not here: the linearization that produces `(A, B, C)`; that is the dynamics model's job.

use nalgebra::DMatrix;

use crate::ControlError;
use crate::check;

/// Largest accepted 2-norm condition number of the output map `C` in [`to_output_coordinates`].
pub const OUTPUT_MAP_CONDITION_MAX: f64 = 1e10;

/// A sampled linear plant `x_{t+1} = Φ x_t + Γ u_t` (thesis eq. 11).
#[derive(Debug, Clone, PartialEq)]
pub struct Discrete {
    /// State transition `Φ = e^{A h}` (n×n).
    pub phi: DMatrix<f64>,
    /// Input matrix `Γ = ∫₀ʰ e^{A s} ds · B` (n×m).
    pub gamma: DMatrix<f64>,
    /// Sampling period `h` in seconds.
    pub period_s: f64,
}

/// Zero-order-hold discretization of `ẋ = A x + B u` with sampling period `period_s` (thesis eq. 12-13).
///
/// Computed in one matrix exponential of the augmented matrix
/// `exp([[A, B], [0, 0]] · h) = [[Φ, Γ], [0, I]]`, which gives `Φ = e^{Ah}` and
/// `Γ = ∫₀ʰ e^{As} ds · B` without inverting `A` (valid for singular `A`, e.g. integrators).
///
/// # Errors
/// [`ControlError::InvalidPeriod`] unless `period_s` is positive and finite; shape errors unless `A` is a
/// non-empty square n×n matrix and `B` is n×m with m ≥ 1; [`ControlError::NonFinite`] for NaN/∞ entries;
/// [`ControlError::NumericalBreakdown`] if the exponential overflows.
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, period_s: f64) -> Result<Discrete, ControlError> {
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(ControlError::InvalidPeriod { period_s });
    }
    let n = check::square(a, "A")?;
    check::non_empty(b, "B")?;
    check::shape(b, "B", n, b.ncols(), "one row per state of A")?;
    check::finite(a, "A")?;
    check::finite(b, "B")?;
    let m = b.ncols();

    let mut augmented = DMatrix::<f64>::zeros(n + m, n + m);
    augmented.view_mut((0, 0), (n, n)).copy_from(&(a * period_s));
    augmented.view_mut((0, n), (n, m)).copy_from(&(b * period_s));
    let exponential = augmented.exp();
    check::finite_result(&exponential, "exp([[A, B], [0, 0]]·h) overflowed; is A·h too large?")?;

    Ok(Discrete {
        phi: exponential.view((0, 0), (n, n)).into_owned(),
        gamma: exponential.view((0, n), (n, m)).into_owned(),
        period_s,
    })
}

/// A continuous model expressed in output coordinates `x̃ = C x` (thesis eq. 10).
#[derive(Debug, Clone, PartialEq)]
pub struct OutputCoordinates {
    /// `Ã = C A C⁻¹` (n×n).
    pub a_tilde: DMatrix<f64>,
    /// `B̃ = C B` (n×m).
    pub b_tilde: DMatrix<f64>,
    /// 2-norm condition number of `C` (how much the change of basis can amplify errors).
    pub condition: f64,
}

/// Changes the state of `ẋ = A x + B u, y = C x` to `x̃ = y` (thesis eq. 9-10): `Ã = C A C⁻¹`,
/// `B̃ = C B`, and the new output matrix is the identity.
///
/// For the TAU, `C` maps the solver-chosen ADAMS states to `[q̇1..q̇6, q1..q6]`, so the designed gains act
/// on joint velocities and angles that the encoders measure. `C⁻¹` is never formed: `Ã` is obtained from
/// an LU solve `Cᵀ Ãᵀ = (C A)ᵀ`.
///
/// # Errors
/// Shape errors unless `A` is square n×n, `B` is n×m and `C` is n×n (one output per state: a change of
/// basis); [`ControlError::NonFinite`] for NaN/∞ entries; [`ControlError::IllConditioned`] (with the
/// condition number) if `cond₂(C) >` [`OUTPUT_MAP_CONDITION_MAX`].
pub fn to_output_coordinates(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Result<OutputCoordinates, ControlError> {
    let n = check::square(a, "A")?;
    check::non_empty(b, "B")?;
    check::shape(b, "B", n, b.ncols(), "one row per state of A")?;
    check::shape(c, "C", n, n, "square: one output per state, so that x̃ = C x is a change of basis")?;
    check::finite(a, "A")?;
    check::finite(b, "B")?;
    check::finite(c, "C")?;

    let condition = check::condition_number(c, "SVD of C did not converge")?;
    if condition > OUTPUT_MAP_CONDITION_MAX {
        return Err(ControlError::IllConditioned { matrix: "C", condition, limit: OUTPUT_MAP_CONDITION_MAX });
    }

    let ca = c * a;
    let a_tilde_t = c
        .transpose()
        .lu()
        .solve(&ca.transpose())
        .ok_or(ControlError::SingularSolve { what: "Cᵀ in Ã = C A C⁻¹" })?;
    let a_tilde = a_tilde_t.transpose();
    check::finite_result(&a_tilde, "C A C⁻¹ is not finite")?;
    Ok(OutputCoordinates { a_tilde, b_tilde: c * b, condition })
}
