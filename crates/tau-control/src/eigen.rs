//! Eigenvalues of a general real matrix: balancing, Householder reduction to Hessenberg form, then the
//! Francis implicit double-shift QR iteration with deflation and exceptional shifts.
//!
//! Written here because `nalgebra::Schur` (0.35) stagnates on exactly the matrices this crate meets:
//! sampled plants at 1 kHz, `Φ ≈ I` with clusters of eigenvalues at 1 (it fails to converge on the coupled
//! TAU-like `Φ` even with 10⁶ iterations). The algorithm is the textbook one (Golub & Van Loan,
//! *Matrix Computations*, §7.5; Parlett & Reinsch balancing), with an iteration bound per eigenvalue.
//!
//! Not here: eigenvectors or the Schur vectors; the design only needs eigenvalues.

use nalgebra::{Complex, DMatrix};

/// QR sweeps allowed per eigenvalue before giving up (LAPACK allows 30 per eigenvalue; exceptional
/// shifts are applied every 10 sweeps without deflation). 60 was not enough for the delay-aware designs at a
/// 2 ms period (six eigenvalues clustered at 1 from the held torques on top of the integrators); 300 is.
const SWEEPS_PER_EIGENVALUE: usize = 300;

/// Bound on balancing sweeps (it converges in a handful).
const BALANCE_SWEEPS: usize = 100;

/// Eigenvalues of the real square matrix `m` in no particular order, or `None` if the QR iteration did
/// not converge within its bound or produced a non-finite value.
pub(crate) fn eigenvalues(m: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let n = m.nrows();
    if n != m.ncols() {
        return None;
    }
    if n == 0 {
        return Some(Vec::new());
    }
    let mut balanced = m.clone();
    balance(&mut balanced);
    let mut h = balanced.hessenberg().unpack_h();
    let values = hessenberg_qr(&mut h)?;
    values.iter().all(|z| z.re.is_finite() && z.im.is_finite()).then_some(values)
}

/// Parlett-Reinsch balancing: a diagonal similarity by powers of two (exact in floating point) that
/// makes each row and column of similar 1-norm, which improves the accuracy of the eigenvalues.
fn balance(a: &mut DMatrix<f64>) {
    const RADIX: f64 = 2.0;
    let n = a.nrows();
    for _ in 0..BALANCE_SWEEPS {
        let mut changed = false;
        for i in 0..n {
            let mut col = 0.0;
            let mut row = 0.0;
            for j in 0..n {
                if j != i {
                    col += a[(j, i)].abs();
                    row += a[(i, j)].abs();
                }
            }
            if col == 0.0 || row == 0.0 {
                continue;
            }
            let total = col + row;
            let mut factor = 1.0;
            let mut scaled_col = col;
            // Bounded by the f64 exponent range: each pass moves scaled_col by a factor of 4.
            for _ in 0..1100 {
                if scaled_col >= row / RADIX {
                    break;
                }
                factor *= RADIX;
                scaled_col *= RADIX * RADIX;
            }
            for _ in 0..1100 {
                if scaled_col <= row * RADIX {
                    break;
                }
                factor /= RADIX;
                scaled_col /= RADIX * RADIX;
            }
            if (scaled_col + row) / factor < 0.95 * total {
                changed = true;
                let inverse = 1.0 / factor;
                for j in 0..n {
                    a[(i, j)] *= inverse;
                    a[(j, i)] *= factor;
                }
            }
        }
        if !changed {
            break;
        }
    }
}

/// Francis double-shift QR on an upper Hessenberg matrix (destroyed), eigenvalues only.
///
/// The active window is rows/columns `lo..=hi`. Each pass first looks for a negligible subdiagonal entry
/// `h[k][k-1]` (negligible: adding it to `|h[k-1][k-1]| + |h[k][k]|` changes nothing) to split off the
/// bottom; a 1×1 or 2×2 bottom block yields one or two eigenvalues and shrinks the window. Otherwise a
/// double-shift bulge is chased from the lowest row `m` where two consecutive small subdiagonal entries
/// allow it to start.
fn hessenberg_qr(h: &mut DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let n = h.nrows();
    let mut values = Vec::with_capacity(n);
    let norm_1: f64 = h.iter().map(|x| x.abs()).sum();
    // Sum of exceptional shifts already subtracted from the diagonal.
    let mut shift_total = 0.0;
    let mut remaining = n;

    while remaining > 0 {
        let hi = remaining - 1;
        let mut sweeps = 0;
        loop {
            // Deflation: the lowest lo ≤ hi with a negligible h[lo][lo-1] (or lo = 0).
            let mut lo = hi;
            while lo > 0 {
                let mut scale = h[(lo - 1, lo - 1)].abs() + h[(lo, lo)].abs();
                if scale == 0.0 {
                    scale = norm_1;
                }
                if h[(lo, lo - 1)].abs() + scale == scale {
                    h[(lo, lo - 1)] = 0.0;
                    break;
                }
                lo -= 1;
            }

            let mut x = h[(hi, hi)];
            if lo == hi {
                values.push(Complex::new(x + shift_total, 0.0));
                remaining -= 1;
                break;
            }
            let mut y = h[(hi - 1, hi - 1)];
            let mut w = h[(hi, hi - 1)] * h[(hi - 1, hi)];
            if lo + 1 == hi {
                values.extend(two_by_two(x, y, w, shift_total));
                remaining -= 2;
                break;
            }

            if sweeps >= SWEEPS_PER_EIGENVALUE {
                return None;
            }
            if sweeps > 0 && sweeps % 10 == 0 {
                // Exceptional shift: break a cycle of the standard shifts.
                shift_total += x;
                for i in 0..=hi {
                    h[(i, i)] -= x;
                }
                let s = h[(hi, hi - 1)].abs() + h[(hi - 1, hi - 2)].abs();
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            sweeps += 1;

            // Where the bulge starts, and the first column of (H − σ₁I)(H − σ₂I) there (scaled).
            let mut m = hi - 2;
            let (mut p, mut q, mut r);
            loop {
                let z = h[(m, m)];
                let rr = x - z;
                let ss = y - z;
                p = (rr * ss - w) / h[(m + 1, m)] + h[(m, m + 1)];
                q = h[(m + 1, m + 1)] - z - rr - ss;
                r = h[(m + 2, m + 1)];
                let s = p.abs() + q.abs() + r.abs();
                if s == 0.0 || !s.is_finite() {
                    return None;
                }
                p /= s;
                q /= s;
                r /= s;
                if m == lo {
                    break;
                }
                let u = h[(m, m - 1)].abs() * (q.abs() + r.abs());
                let v = p.abs() * (h[(m - 1, m - 1)].abs() + z.abs() + h[(m + 1, m + 1)].abs());
                if u + v == v {
                    break;
                }
                m -= 1;
            }
            for i in (m + 2)..=hi {
                h[(i, i - 2)] = 0.0;
                if i != m + 2 {
                    h[(i, i - 3)] = 0.0;
                }
            }

            // Chase the bulge with 3×3 Householder reflectors.
            for k in m..hi {
                let last = k + 1 == hi;
                let mut scale = 1.0;
                if k != m {
                    p = h[(k, k - 1)];
                    q = h[(k + 1, k - 1)];
                    r = if last { 0.0 } else { h[(k + 2, k - 1)] };
                    scale = p.abs() + q.abs() + r.abs();
                    if scale == 0.0 {
                        continue;
                    }
                    p /= scale;
                    q /= scale;
                    r /= scale;
                }
                let s = (p * p + q * q + r * r).sqrt().copysign(p);
                if s == 0.0 {
                    continue;
                }
                if k == m {
                    if lo != m {
                        h[(k, k - 1)] = -h[(k, k - 1)];
                    }
                } else {
                    h[(k, k - 1)] = -s * scale;
                }
                p += s;
                let vx = p / s;
                let vy = q / s;
                let vz = r / s;
                q /= p;
                r /= p;
                for j in k..=hi {
                    let mut t = h[(k, j)] + q * h[(k + 1, j)];
                    if !last {
                        t += r * h[(k + 2, j)];
                        h[(k + 2, j)] -= t * vz;
                    }
                    h[(k + 1, j)] -= t * vy;
                    h[(k, j)] -= t * vx;
                }
                let i_max = hi.min(k + 3);
                for i in lo..=i_max {
                    let mut t = vx * h[(i, k)] + vy * h[(i, k + 1)];
                    if !last {
                        t += vz * h[(i, k + 2)];
                        h[(i, k + 2)] -= t * r;
                    }
                    h[(i, k + 1)] -= t * q;
                    h[(i, k)] -= t;
                }
            }
        }
    }
    Some(values)
}

/// Eigenvalues of the trailing 2×2 block `[[y, ·], [·, x]]` with `w` the product of its off-diagonal
/// entries, plus the accumulated shift.
fn two_by_two(x: f64, y: f64, w: f64, shift_total: f64) -> [Complex<f64>; 2] {
    let p = 0.5 * (y - x);
    let discriminant = p * p + w;
    let root = discriminant.abs().sqrt();
    let x = x + shift_total;
    if discriminant >= 0.0 {
        // Real pair; avoid cancellation by taking the larger root first.
        let z = p + root.copysign(p);
        let first = x + z;
        let second = if z != 0.0 { x - w / z } else { first };
        [Complex::new(first, 0.0), Complex::new(second, 0.0)]
    } else {
        [Complex::new(x + p, root), Complex::new(x + p, -root)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted(mut v: Vec<Complex<f64>>) -> Vec<Complex<f64>> {
        v.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        v
    }

    fn assert_close(found: Vec<Complex<f64>>, expected: Vec<Complex<f64>>, tol: f64) {
        let found = sorted(found);
        let expected = sorted(expected);
        assert_eq!(found.len(), expected.len());
        for (f, e) in found.iter().zip(&expected) {
            assert!((f - e).norm() <= tol, "eigenvalue {f} differs from {e} by more than {tol:e}");
        }
    }

    #[test]
    fn diagonal_and_triangular_matrices_give_their_diagonal() {
        let upper = DMatrix::from_row_slice(3, 3, &[2.0, 5.0, -1.0, 0.0, -3.0, 4.0, 0.0, 0.0, 0.5]);
        let expected = [2.0, -3.0, 0.5].map(|x| Complex::new(x, 0.0)).to_vec();
        assert_close(eigenvalues(&upper).unwrap_or_default(), expected, 1e-14);
    }

    #[test]
    fn rotation_gives_a_conjugate_pair() {
        let (s, c) = 0.3f64.sin_cos();
        let rot = DMatrix::from_row_slice(2, 2, &[1.2 * c, -1.2 * s, 1.2 * s, 1.2 * c]);
        let expected = vec![Complex::from_polar(1.2, 0.3), Complex::from_polar(1.2, -0.3)];
        assert_close(eigenvalues(&rot).unwrap_or_default(), expected, 1e-14);
    }

    #[test]
    fn similarity_of_a_known_spectrum_is_recovered() {
        // T = V D V⁻¹ with D block diagonal (real eigenvalues and a rotation block), V well conditioned.
        let (s, c) = 0.7f64.sin_cos();
        let d = DMatrix::from_row_slice(
            5,
            5,
            &[
                0.9,
                0.0,
                0.0,
                0.0,
                0.0, //
                0.0,
                -0.4,
                0.0,
                0.0,
                0.0, //
                0.0,
                0.0,
                0.8 * c,
                -0.8 * s,
                0.0, //
                0.0,
                0.0,
                0.8 * s,
                0.8 * c,
                0.0, //
                0.0,
                0.0,
                0.0,
                0.0,
                1.0,
            ],
        );
        let v = DMatrix::from_fn(5, 5, |i, j| if i == j { 2.0 } else { 0.1 * (i as f64 - j as f64) });
        let v_inv = v.clone().try_inverse().unwrap_or_default();
        let t = &v * d * v_inv;
        let expected = vec![
            Complex::new(0.9, 0.0),
            Complex::new(-0.4, 0.0),
            Complex::from_polar(0.8, 0.7),
            Complex::from_polar(0.8, -0.7),
            Complex::new(1.0, 0.0),
        ];
        assert_close(eigenvalues(&t).unwrap_or_default(), expected, 1e-12);
    }

    #[test]
    fn repeated_eigenvalues_near_one_converge() {
        // Sampled chains of integrators: Φ = exp(N h) with N nilpotent, plus a coupling similarity.
        let n = 12;
        let mut a = DMatrix::<f64>::identity(n, n);
        for i in 0..n - 1 {
            a[(i + 1, i)] = 1e-3;
        }
        let v = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.05 * ((i * 7 + j * 3) % 5) as f64 });
        let v_inv = v.clone().try_inverse().unwrap_or_default();
        let t = &v * a * v_inv;
        let values = eigenvalues(&t).unwrap_or_default();
        assert_eq!(values.len(), n);
        // A 12×12 Jordan block: eigenvalues split by about (ε‖T‖)^(1/12) · (1e-3)^(11/12).
        for z in values {
            assert!((z - Complex::new(1.0, 0.0)).norm() < 1e-3, "eigenvalue {z} far from 1");
        }
    }

    #[test]
    fn trace_and_determinant_match_on_seeded_matrices() {
        let mut state = 0x1234_5678_u64;
        let mut uniform = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for n in 1..=20 {
            let m = DMatrix::from_fn(n, n, |_, _| uniform());
            let values = eigenvalues(&m).unwrap_or_default();
            assert_eq!(values.len(), n, "n = {n}");
            let sum: Complex<f64> = values.iter().sum();
            let product: Complex<f64> = values.iter().product();
            let det = m.clone().determinant();
            assert!((sum.re - m.trace()).abs() < 1e-12 * n as f64, "trace, n = {n}");
            assert!(sum.im.abs() < 1e-12 * n as f64, "imaginary trace, n = {n}");
            assert!((product.re - det).abs() < 1e-11 * det.abs().max(1.0), "determinant, n = {n}");
        }
    }
}
