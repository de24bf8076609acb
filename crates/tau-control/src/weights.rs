//! Initial LQR weights by Bryson's rule (thesis §3.4.3): `w_i = 1 / x_i,max²`.
//!
//! Not here: the tuned TAU weights themselves; those are configuration, not code.

use nalgebra::{DMatrix, DVector};

use crate::ControlError;

/// Diagonal weight matrix `diag(1 / x_max,i²)` from the largest allowed magnitude of each signal
/// (states or outputs for `Q`, inputs for `R`), in the signal's own unit.
///
/// # Errors
/// [`ControlError::Empty`] for an empty slice; [`ControlError::InvalidWeight`] with the index for an
/// entry that is zero, negative, NaN or infinite, or so small that its weight overflows.
pub fn bryson_weights(max_abs: &[f64]) -> Result<DMatrix<f64>, ControlError> {
    if max_abs.is_empty() {
        return Err(ControlError::Empty { matrix: "Bryson bounds", rows: 0, cols: 0 });
    }
    let mut diagonal = DVector::<f64>::zeros(max_abs.len());
    for (index, &value) in max_abs.iter().enumerate() {
        let weight = 1.0 / (value * value);
        if !(value.is_finite() && value > 0.0 && weight.is_finite()) {
            return Err(ControlError::InvalidWeight { index, value });
        }
        diagonal[index] = weight;
    }
    Ok(DMatrix::from_diagonal(&diagonal))
}
