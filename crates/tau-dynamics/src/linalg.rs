//! A fixed-size Cholesky solve for the 6 × 6 mass matrix, written out for speed (nalgebra's generic
//! decomposition costs several times more at this size).
//!
//! Not here: general-purpose linear algebra (nalgebra).

use nalgebra::{Matrix6, Vector6};

/// Solves `M x = b` for symmetric positive definite M (only its lower triangle is read) by Cholesky,
/// `None` if M is not positive definite (a pivot ≤ `1e-14 ·` the largest diagonal entry) or not finite.
#[inline]
pub(crate) fn cholesky_solve6(m: &Matrix6<f64>, b: &Vector6<f64>) -> Option<Vector6<f64>> {
    let mut l = [[0.0_f64; 6]; 6];
    let scale = (0..6).fold(0.0_f64, |s, i| s.max(m[(i, i)]));
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let floor = 1e-14 * scale;
    for j in 0..6 {
        let d = m[(j, j)] - l[j][..j].iter().map(|x| x * x).sum::<f64>();
        // Also refuses NaN.
        if d.is_nan() || d <= floor {
            return None;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        let inv = 1.0 / ljj;
        for i in j + 1..6 {
            let s = m[(i, j)] - l[i][..j].iter().zip(&l[j][..j]).map(|(a, b)| a * b).sum::<f64>();
            l[i][j] = s * inv;
        }
    }
    // L y = b, then Lᵀ x = y.
    let mut y = [0.0_f64; 6];
    for i in 0..6 {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = Vector6::zeros();
    for i in (0..6).rev() {
        let mut s = y[i];
        for k in i + 1..6 {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_positive_definite_system_and_refuses_an_indefinite_one() {
        let a = Matrix6::<f64>::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 - 4.0);
        let m = a.transpose() * a + Matrix6::identity() * 0.5;
        let b = Vector6::new(1.0, -2.0, 3.0, 0.5, -0.25, 4.0);
        let x = cholesky_solve6(&m, &b).expect("positive definite");
        assert!((m * x - b).amax() < 1e-10 * b.amax() * m.amax(), "{:e}", (m * x - b).amax());
        let mut bad = m;
        bad[(3, 3)] = -1.0;
        assert!(cholesky_solve6(&bad, &b).is_none());
        assert!(cholesky_solve6(&(m * f64::NAN), &b).is_none());
    }
}
