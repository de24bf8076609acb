//! Shared test helpers: matrix builders, a seeded generator, the TAU-like plant, reference algorithms.
//!
//! Not here: assertions about the crate; each feature module owns its checks.

use nalgebra::{DMatrix, DVector};
use tau_control::Discrete;

/// Row-major matrix literal.
pub fn mat(rows: usize, cols: usize, row_major: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(rows, cols, row_major)
}

/// `‖x − y‖_F / ‖y‖_F` (absolute when `y = 0`).
pub fn rel_diff(x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
    let scale = y.norm();
    let diff = (x - y).norm();
    if scale > 0.0 { diff / scale } else { diff }
}

/// Block-diagonal matrix of square blocks.
pub fn block_diag(blocks: &[DMatrix<f64>]) -> DMatrix<f64> {
    let n: usize = blocks.iter().map(|b| b.nrows()).sum();
    let mut out = DMatrix::zeros(n, n);
    let mut at = 0;
    for b in blocks {
        out.view_mut((at, at), (b.nrows(), b.ncols())).copy_from(b);
        at += b.nrows();
    }
    out
}

/// Diagonal matrix from a slice.
pub fn diag(values: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_row_slice(values))
}

/// SplitMix64: a tiny deterministic generator, so sweeps are reproducible without extra dependencies.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[-1, 1)`.
    pub fn uniform(&mut self) -> f64 {
        let unit = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        2.0 * unit - 1.0
    }

    pub fn matrix(&mut self, rows: usize, cols: usize) -> DMatrix<f64> {
        DMatrix::from_fn(rows, cols, |_, _| self.uniform())
    }
}

/// A random orthogonal matrix (Q factor of a seeded random matrix).
pub fn orthogonal(n: usize, rng: &mut Rng) -> DMatrix<f64> {
    rng.matrix(n, n).qr().q()
}

/// Number of joints of the TAU.
pub use tau_kinematics::JOINTS;
/// TAU control period, 1 kHz.
pub const PERIOD_S: f64 = 1e-3;

/// Continuous TAU-like plant in joint coordinates `x = [q̇; q]`: `M q̈ = τ − D q̇`, with an SPD inertia
/// `M` whose eigenvalues span 2.5e-3..7.9e-3 kg·m² and a small viscous damping `D`.
///
/// `coupled = false` keeps `M` and `D` diagonal (six decoupled joints); `true` rotates them by a fixed
/// orthogonal matrix (the joints share inertia, as in the parallel robot).
pub fn tau_like_continuous(coupled: bool) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = JOINTS;
    let inertia: Vec<f64> = (0..n).map(|i| 2.5e-3 + (7.9e-3 - 2.5e-3) * i as f64 / (n - 1) as f64).collect();
    let damping: Vec<f64> = (0..n).map(|i| 1e-3 * (1.0 + 0.2 * i as f64)).collect();
    let v = if coupled { orthogonal(n, &mut Rng::new(0x7A0)) } else { DMatrix::identity(n, n) };
    let m = &v * diag(&inertia) * v.transpose();
    let d = &v * diag(&damping) * v.transpose();
    let m_inv = m.clone().cholesky().map(|c| c.inverse()).unwrap_or_else(|| DMatrix::zeros(n, n));
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, 0), (n, n)).copy_from(&(-&m_inv * d));
    a.view_mut((n, 0), (n, n)).fill_with_identity();
    let mut b = DMatrix::zeros(2 * n, n);
    b.view_mut((0, 0), (n, n)).copy_from(&m_inv);
    (a, b)
}

/// The thesis weights: `Q = blockdiag(I₆, 10⁶ I₆, 10⁸ I₆)`, `R = I₆`.
pub fn thesis_weights() -> (DMatrix<f64>, DMatrix<f64>) {
    let i6 = DMatrix::identity(JOINTS, JOINTS);
    let q = block_diag(&[i6.clone(), &i6 * 1e6, &i6 * 1e8]);
    (q, i6)
}

/// `C_q = [0₆ I₆]`: the joint angles out of `[q̇; q]`.
pub fn joint_angle_selector() -> DMatrix<f64> {
    let mut c = DMatrix::zeros(JOINTS, 2 * JOINTS);
    c.view_mut((0, JOINTS), (JOINTS, JOINTS)).fill_with_identity();
    c
}

/// The TAU-like plant sampled at 1 kHz.
pub fn tau_like_discrete(coupled: bool) -> Discrete {
    let (a, b) = tau_like_continuous(coupled);
    match tau_control::zoh(&a, &b, PERIOD_S) {
        Ok(d) => d,
        Err(e) => panic!("ZOH of the TAU-like plant failed: {e}"),
    }
}

/// Plain Riccati recursion `P ← AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA + Q` from `P = Q`, `steps` times.
pub fn riccati_recursion(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    steps: usize,
) -> DMatrix<f64> {
    let mut p = q.clone();
    for _ in 0..steps {
        let s = r + b.transpose() * &p * b;
        let bt_p_a = b.transpose() * &p * a;
        let k = match s.cholesky() {
            Some(c) => c.solve(&bt_p_a),
            None => panic!("R + BᵀPB lost definiteness in the Riccati recursion"),
        };
        let next = a.transpose() * &p * a - bt_p_a.transpose() * k + q;
        p = (&next + next.transpose()) * 0.5;
    }
    p
}

/// Asserts that `result` is an error accepted by `expected` whose message contains every fragment.
pub fn check_err<T: std::fmt::Debug>(
    result: Result<T, tau_control::ControlError>,
    expected: impl Fn(&tau_control::ControlError) -> bool,
    fragments: &[&str],
) {
    let error = match result {
        Ok(value) => panic!("expected an error, got Ok({value:?})"),
        Err(e) => e,
    };
    assert!(expected(&error), "unexpected error variant: {error:?}");
    let message = error.to_string();
    for fragment in fragments {
        assert!(message.contains(fragment), "message {message:?} lacks {fragment:?}");
    }
}

/// Unwraps a design result, failing the test with the error's message.
pub fn ok<T>(result: Result<T, tau_control::ControlError>) -> T {
    match result {
        Ok(value) => value,
        Err(e) => panic!("unexpected error: {e}"),
    }
}

/// `max |λ|` over a list of eigenvalues.
pub fn spectral_radius(values: &[nalgebra::Complex<f64>]) -> f64 {
    values.iter().map(|z| z.norm()).fold(0.0, f64::max)
}
