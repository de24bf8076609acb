//! The discrete algebraic Riccati equation (DARE), solved by the structure-preserving doubling
//! algorithm (SDA).
//!
//! `P = AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA + Q`, for the stabilizing solution `P = Pᵀ ⪰ 0`.
//!
//! Not here: the gains derived from `P` (see the `lqr` module) and any fixed-size, real-time variant.

use nalgebra::{Cholesky, DMatrix};

use crate::ControlError;
use crate::check;
use crate::pbh;

/// Bounds and tolerances of [`solve_dare`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DareOptions {
    /// Upper bound on SDA doubling steps. Step `k` accounts for `2^k` Riccati steps, so 60 is already
    /// beyond any closed-loop pole that `f64` can tell from the unit circle. Default 100.
    pub max_iterations: usize,
    /// Stop when `‖H_{k+1} − H_k‖_F ≤ tolerance · ‖H_{k+1}‖_F`. SDA converges quadratically, so the error
    /// after that step is of order `tolerance²`. Default `1e-12`.
    pub tolerance: f64,
    /// Reject the solution if its relative residual ([`dare_residual_rel`]) exceeds this. Default `1e-9`.
    pub residual_rel_max: f64,
    /// Upper bound on Newton refinement steps after SDA (each solves one Stein equation by Smith
    /// doubling). A step is kept only if it lowers the residual. 0 disables refinement. Default 8.
    pub max_refinement_steps: usize,
    /// Unit-circle margin for the stabilizability/detectability checks (see
    /// [`check_stabilizable`](crate::check_stabilizable)). Default `1e-6`: a mode with `|λ| > 0.999999`
    /// (a time constant above 10⁶ samples) must be controllable and penalised.
    pub unit_circle_margin: f64,
}

impl Default for DareOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            tolerance: 1e-12,
            residual_rel_max: 1e-9,
            max_refinement_steps: 8,
            unit_circle_margin: 1e-6,
        }
    }
}

/// The stabilizing solution of a DARE and how it was obtained.
#[derive(Debug, Clone, PartialEq)]
pub struct DareSolution {
    /// `P`, symmetric positive semidefinite (n×n).
    pub p: DMatrix<f64>,
    /// SDA doubling steps performed.
    pub iterations: usize,
    /// Relative change `‖H_{k+1} − H_k‖_F / ‖H_{k+1}‖_F` in the last step.
    pub last_change_rel: f64,
    /// Newton refinement steps kept after SDA (0 when SDA alone was already at rounding level).
    pub refinement_steps: usize,
    /// Relative residual of `P`, see [`dare_residual_rel`].
    pub residual_rel: f64,
}

/// Solves the DARE `P = AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA + Q` for its stabilizing solution with the
/// structure-preserving doubling algorithm.
///
/// With `G₀ = B R⁻¹ Bᵀ`, `H₀ = Q`, `A₀ = A` and `W_k = I + G_k H_k`:
///
/// ```text
/// A_{k+1} = A_k W_k⁻¹ A_k
/// G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ
/// H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k
/// ```
///
/// `H_k` increases monotonically to `P`, with error `O(ρ(A − BK)^{2^{k+1}})`: quadratic convergence, so
/// closed-loop poles close to the unit circle (a 1 kHz loop: `Φ ≈ I`) cost only a few extra steps, unlike
/// the Riccati recursion whose error decreases by `ρ²` per step. `G` and `H` are symmetrized every step
/// and `P` on return.
///
/// SDA is fast but not always accurate to rounding level: on badly conditioned problems (few inputs
/// stabilizing several unstable modes, `‖A − BK‖ ≫ 1`) its residual can sit orders of magnitude above
/// what `f64` allows. The SDA result is therefore polished by up to
/// [`DareOptions::max_refinement_steps`] Newton (Hewer) steps: with `A_c = A − BK(P)` and the residual
/// `F(P) = Q + AᵀPA − P − AᵀPB (R + BᵀPB)⁻¹ BᵀPA`, solve the Stein equation `E = A_cᵀ E A_c + F(P)`
/// (Smith doubling) and set `P ← P + E`; a step is kept only if it lowers the residual. On the TAU-like
/// LQI problem SDA alone is already at `1e-16` and no step is kept.
///
/// Before iterating, the inputs are validated: `Q` symmetric positive semidefinite, `R` symmetric positive
/// definite, `(A, B)` stabilizable and `(A, Q^{1/2})` detectable (both with
/// [`DareOptions::unit_circle_margin`]); together these guarantee that the stabilizing solution exists,
/// is unique and is the limit of SDA.
///
/// # Errors
/// Shape/finiteness errors (`A` n×n, `B` n×m, `Q` n×n, `R` m×m); [`ControlError::NotSymmetric`],
/// [`ControlError::NotPositiveSemidefinite`] (`Q`), [`ControlError::NotPositiveDefinite`] or
/// [`ControlError::IllConditioned`] (`R`); [`ControlError::NotStabilizable`] /
/// [`ControlError::NotDetectable`] with the eigenvalue; [`ControlError::InvalidOption`];
/// [`ControlError::SingularSolve`] if `I + G_k H_k` cannot be factored;
/// [`ControlError::DidNotConverge`] with the iteration count and last change;
/// [`ControlError::ResidualTooLarge`] if the result misses [`DareOptions::residual_rel_max`].
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    opts: &DareOptions,
) -> Result<DareSolution, ControlError> {
    check_options(opts)?;
    let problem = Problem::validate(a, b, q, r)?;
    pbh_checks(&problem, opts.unit_circle_margin)?;
    let (p, iterations, last_change_rel) = sda(&problem, opts)?;
    let (p, refinement_steps, residual_rel) = refine(&problem, p, opts.max_refinement_steps)?;
    if residual_rel > opts.residual_rel_max {
        return Err(ControlError::ResidualTooLarge { residual_rel, limit: opts.residual_rel_max });
    }
    Ok(DareSolution { p, iterations, last_change_rel, refinement_steps, residual_rel })
}

/// Relative residual of a candidate DARE solution `P`:
///
/// ```text
/// ‖AᵀPA − P − AᵀPB (R + BᵀPB)⁻¹ BᵀPA + Q‖_F / max(‖Q‖_F, ‖P‖_F)
/// ```
///
/// (the norm is taken of the symmetric part; 0 when numerator and denominator are both 0). Scale invariant: multiplying `Q`, `R` and `P` by the
/// same factor leaves it unchanged.
///
/// # Errors
/// Shape/finiteness errors; [`ControlError::SingularSolve`] if `R + BᵀPB` is not positive definite.
pub fn dare_residual_rel(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<f64, ControlError> {
    let n = check::square(a, "A")?;
    check::non_empty(b, "B")?;
    check::shape(b, "B", n, b.ncols(), "one row per state of A")?;
    check::shape(q, "Q", n, n, "one row and column per state of A")?;
    check::shape(r, "R", b.ncols(), b.ncols(), "one row and column per input (column of B)")?;
    check::shape(p, "P", n, n, "one row and column per state of A")?;
    for (m, name) in [(a, "A"), (b, "B"), (q, "Q"), (r, "R"), (p, "P")] {
        check::finite(m, name)?;
    }
    residual_rel(a, b, q, r, p)
}

/// Validated and symmetrized DARE data.
struct Problem {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
}

impl Problem {
    fn validate(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> Result<Self, ControlError> {
        let n = check::square(a, "A")?;
        check::non_empty(b, "B")?;
        check::shape(b, "B", n, b.ncols(), "one row per state of A")?;
        let m = b.ncols();
        check::shape(q, "Q", n, n, "one row and column per state of A")?;
        check::shape(r, "R", m, m, "one row and column per input (column of B)")?;
        for (mat, name) in [(a, "A"), (b, "B"), (q, "Q"), (r, "R")] {
            check::finite(mat, name)?;
        }
        let q = check::symmetric(q, "Q")?;
        let r = check::symmetric(r, "R")?;
        check::positive_semidefinite(&q, "Q")?;
        check::positive_definite(&r, "R")?;
        Ok(Self { a: a.clone(), b: b.clone(), q, r })
    }
}

fn check_options(opts: &DareOptions) -> Result<(), ControlError> {
    if opts.max_iterations == 0 {
        return Err(ControlError::InvalidOption {
            option: "max_iterations",
            value: 0.0,
            rule: "at least one iteration is needed",
        });
    }
    if !(opts.tolerance.is_finite() && opts.tolerance > 0.0) {
        return Err(ControlError::InvalidOption {
            option: "tolerance",
            value: opts.tolerance,
            rule: "the convergence tolerance must be positive and finite",
        });
    }
    if opts.residual_rel_max.is_nan() || opts.residual_rel_max <= 0.0 {
        return Err(ControlError::InvalidOption {
            option: "residual_rel_max",
            value: opts.residual_rel_max,
            rule: "the residual bound must be positive (f64::INFINITY disables it)",
        });
    }
    if !(0.0..1.0).contains(&opts.unit_circle_margin) {
        return Err(ControlError::InvalidOption {
            option: "unit_circle_margin",
            value: opts.unit_circle_margin,
            rule: "the unit-circle margin must satisfy 0 ≤ margin < 1",
        });
    }
    Ok(())
}

fn pbh_checks(problem: &Problem, margin: f64) -> Result<(), ControlError> {
    if let Some((eigenvalue, sigma_ratio)) = pbh::first_unreachable_mode(&problem.a, &problem.b, margin)? {
        return Err(ControlError::NotStabilizable { eigenvalue, sigma_ratio });
    }
    let q_sqrt = check::psd_sqrt(&problem.q)?;
    if let Some((eigenvalue, sigma_ratio)) = pbh::first_unreachable_mode(&problem.a.transpose(), &q_sqrt, margin)? {
        return Err(ControlError::NotDetectable { eigenvalue, sigma_ratio });
    }
    Ok(())
}

/// The doubling iteration on validated data; returns `(P, iterations, last relative change)`.
fn sda(problem: &Problem, opts: &DareOptions) -> Result<(DMatrix<f64>, usize, f64), ControlError> {
    let Problem { a, b, q, r } = problem;
    let n = a.nrows();
    let identity = DMatrix::<f64>::identity(n, n);

    let r_chol = Cholesky::new(r.clone()).ok_or(ControlError::SingularSolve { what: "R" })?;
    let r_inv_bt = r_chol.solve(&b.transpose());
    let mut g = check::symmetrize(&(b * r_inv_bt));
    let mut h = q.clone();
    let mut ak = a.clone();

    let mut last_change_rel = f64::INFINITY;
    for iteration in 1..=opts.max_iterations {
        let w = &identity + &g * &h;
        let lu = w.lu();
        let w_inv_a = lu.solve(&ak).ok_or(ControlError::SingularSolve { what: "I + G_k H_k in SDA" })?;
        let w_inv_g = lu.solve(&g).ok_or(ControlError::SingularSolve { what: "I + G_k H_k in SDA" })?;

        let h_next = check::symmetrize(&(&h + ak.transpose() * &h * &w_inv_a));
        let g_next = check::symmetrize(&(&g + &ak * w_inv_g * ak.transpose()));
        let a_next = &ak * &w_inv_a;
        check::finite_result(&h_next, "SDA iterate H_k became NaN or infinite")?;
        check::finite_result(&g_next, "SDA iterate G_k became NaN or infinite")?;
        check::finite_result(&a_next, "SDA iterate A_k became NaN or infinite")?;

        let h_norm = h_next.norm();
        let change = (&h_next - &h).norm();
        last_change_rel = if h_norm > 0.0 { change / h_norm } else { change };
        h = h_next;
        g = g_next;
        ak = a_next;

        if last_change_rel <= opts.tolerance {
            return Ok((h, iteration, last_change_rel));
        }
    }
    Err(ControlError::DidNotConverge {
        what: "SDA for the DARE",
        iterations: opts.max_iterations,
        last_change_rel,
        tolerance: opts.tolerance,
    })
}

/// Smith doubling steps allowed for one Stein equation (step `j` sums `2^j` terms).
const SMITH_ITERATIONS: usize = 64;

/// Newton refinement of a DARE solution; returns `(P, steps kept, relative residual)`.
///
/// Stops at the first step that does not lower the residual, and whenever the Stein solve is not
/// usable (closed loop not contractive, non-finite values): refinement can only improve on `p`.
fn refine(
    problem: &Problem,
    mut p: DMatrix<f64>,
    max_steps: usize,
) -> Result<(DMatrix<f64>, usize, f64), ControlError> {
    let Problem { a, b, q, r } = problem;
    let (mut residual, mut relative) = residual_matrix(a, b, q, r, &p)?;
    let mut kept = 0;
    for _ in 0..max_steps {
        if relative <= f64::EPSILON {
            break;
        }
        let (k, _) = riccati_gain(a, b, r, &p)?;
        let closed_loop = a - b * k;
        let Some(correction) = solve_stein(&closed_loop, &residual) else {
            break;
        };
        let candidate = check::symmetrize(&(&p + correction));
        let Ok((candidate_residual, candidate_relative)) = residual_matrix(a, b, q, r, &candidate) else {
            break;
        };
        if candidate_relative.is_nan() || candidate_relative >= relative {
            break;
        }
        p = candidate;
        residual = candidate_residual;
        relative = candidate_relative;
        kept += 1;
    }
    Ok((p, kept, relative))
}

/// Solves the Stein equation `X = Sᵀ X S + C` by Smith doubling,
/// `X_{j+1} = X_j + S_jᵀ X_j S_j`, `S_{j+1} = S_j²` (so `X_j` sums `2^j` terms of `Σ (Sᵀ)^k C S^k`).
/// `None` if it does not converge (`ρ(S)` not below 1) or overflows.
fn solve_stein(s: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let mut x = c.clone();
    let mut power = s.clone();
    for _ in 0..SMITH_ITERATIONS {
        let increment = power.transpose() * &x * &power;
        x += &increment;
        power = &power * &power;
        if !(x.iter().all(|v| v.is_finite()) && power.iter().all(|v| v.is_finite())) {
            return None;
        }
        if increment.norm() <= f64::EPSILON * x.norm() && power.norm() <= f64::EPSILON {
            return Some(check::symmetrize(&x));
        }
    }
    None
}

/// The Riccati gain `K = (R + BᵀPB)⁻¹ BᵀPA` (Cholesky solve), together with `BᵀPA`.
pub(crate) fn riccati_gain(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), ControlError> {
    let pb = p * b;
    let s = check::symmetrize(&(r + b.transpose() * &pb));
    let bt_p_a = pb.transpose() * a;
    let chol = Cholesky::new(s).ok_or(ControlError::SingularSolve { what: "R + BᵀPB" })?;
    let k = chol.solve(&bt_p_a);
    Ok((k, bt_p_a))
}

fn residual_rel(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<f64, ControlError> {
    residual_matrix(a, b, q, r, p).map(|(_, relative)| relative)
}

/// `F(P) = Q + AᵀPA − P − AᵀPB (R + BᵀPB)⁻¹ BᵀPA` (symmetrized) and its relative norm.
fn residual_matrix(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, f64), ControlError> {
    let (k, bt_p_a) = riccati_gain(a, b, r, p)?;
    let residual = check::symmetrize(&(a.transpose() * p * a - p - bt_p_a.transpose() * k + q));
    let numerator = residual.norm();
    let denominator = q.norm().max(p.norm());
    let relative = if denominator > 0.0 { numerator / denominator } else { numerator };
    Ok((residual, relative))
}
