//! Small SO(3) and matrix helpers: the cross-product matrix, the exponential map of a rotation vector and the
//! inverse of its differential (`dexp⁻¹`), which the Lie-group integrator and the linearization need.
//!
//! Convention: orientations are left-perturbed in the world frame, `R = exp([ξ]×) R₀`; a world-frame angular
//! velocity ω then gives `ξ̇ = dexp⁻¹_ξ(ω) = ω − ½ ξ×ω + c(θ) ξ×(ξ×ω)`, `c(θ) = (1 − (θ/2)cot(θ/2))/θ²`.
//!
//! Not here: anything about the device.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// `[v]×`, the cross-product matrix: `[v]× w = v × w`.
#[inline]
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// `exp([ξ]×)` as a unit quaternion, for a rotation vector ξ (rad).
#[inline]
pub(crate) fn exp(xi: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*xi)
}

/// `dexp⁻¹_ξ(ω)`: the rate of the rotation vector ξ (with `R = exp(ξ) R₀`) for a world angular velocity ω.
#[inline]
pub(crate) fn dexp_inv(xi: &Vector3<f64>, omega: &Vector3<f64>) -> Vector3<f64> {
    let c = dexp_inv_coefficient(xi.norm_squared());
    let xw = xi.cross(omega);
    omega - 0.5 * xw + c * xi.cross(&xw)
}

/// Below this θ² the series of `c(θ)` is used (its truncation error there is below 1e-18; the closed form
/// loses about 1e-11 relative to cancellation).
const SERIES_BELOW_THETA_SQ: f64 = 1e-4;

/// `c(θ) = (1 − (θ/2)cot(θ/2))/θ²` from θ².
#[inline]
fn dexp_inv_coefficient(theta_sq: f64) -> f64 {
    if theta_sq < SERIES_BELOW_THETA_SQ { coefficient_series(theta_sq) } else { coefficient_closed(theta_sq) }
}

/// `c(θ) = 1/12 + θ²/720 + θ⁴/30240 + …`
#[inline]
fn coefficient_series(theta_sq: f64) -> f64 {
    1.0 / 12.0 + theta_sq * (1.0 / 720.0 + theta_sq / 30240.0)
}

#[inline]
fn coefficient_closed(theta_sq: f64) -> f64 {
    let half = 0.5 * theta_sq.sqrt();
    (1.0 - half * half.cos() / half.sin()) / theta_sq
}

/// The rotation vector ξ with `exp(ξ) = q`, ‖ξ‖ ≤ π.
#[cfg(test)]
pub(crate) fn log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.scaled_axis()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `dexp_ξ(ξ̇)`, the forward map, by central differences of `exp`: ω with `d/dt exp(ξ + t ξ̇) = [ω]× exp(ξ)`.
    fn dexp_numeric(xi: &Vector3<f64>, xi_dot: &Vector3<f64>) -> Vector3<f64> {
        let h = 1e-6;
        let plus = exp(&(xi + xi_dot * h));
        let minus = exp(&(xi - xi_dot * h));
        log(&(plus * minus.inverse())) / (2.0 * h)
    }

    #[test]
    fn dexp_inv_inverts_the_differential_of_exp() {
        for xi in [Vector3::new(1e-7, 0.0, 0.0), Vector3::new(0.003, -0.002, 0.001), Vector3::new(0.4, -1.1, 0.7)] {
            let omega = Vector3::new(0.3, 0.5, -0.8);
            let xi_dot = dexp_inv(&xi, &omega);
            let back = dexp_numeric(&xi, &xi_dot);
            assert!((back - omega).amax() < 1e-9, "ξ = {xi:?}: {back:?} vs {omega:?}");
        }
    }

    #[test]
    fn series_and_closed_form_agree_at_the_switch() {
        let t = SERIES_BELOW_THETA_SQ;
        let rel = (coefficient_series(t) - coefficient_closed(t)).abs() * 12.0;
        assert!(rel < 1e-10, "relative difference {rel:e}");
    }
}
