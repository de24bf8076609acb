//! Discrete LQR gains from the DARE, plain (`u = −K x`) and with integral action on chosen outputs
//! (thesis eq. 14-17).
//!
//! Not here: the runtime control law that applies the gains each cycle (allocation-free, fixed size);
//! it lives in the loop-facing code and consumes [`LqiDesign::l`] and [`LqiDesign::l_i`].

use nalgebra::{Complex, DMatrix};

use crate::ControlError;
use crate::check;
use crate::dare::{self, DareOptions};

/// A discrete LQR design for `x_{t+1} = A x_t + B u_t` with the law `u_t = −K x_t`.
#[derive(Debug, Clone, PartialEq)]
pub struct Lqr {
    /// Gain `K = (R + BᵀPB)⁻¹ BᵀPA` (m×n); the law is `u = −K x`.
    pub k: DMatrix<f64>,
    /// Stabilizing DARE solution (n×n, symmetric positive semidefinite).
    pub p: DMatrix<f64>,
    /// Relative DARE residual of `p`, see [`dare_residual_rel`](crate::dare_residual_rel).
    pub residual_rel: f64,
    /// Eigenvalues of `A − BK`, by decreasing magnitude.
    pub closed_loop_eigenvalues: Vec<Complex<f64>>,
    /// `max |λ(A − BK)|`, strictly below 1.
    pub spectral_radius: f64,
    /// SDA doubling steps used.
    pub iterations: usize,
    /// Newton refinement steps kept after SDA (see [`solve_dare`](crate::solve_dare)).
    pub refinement_steps: usize,
}

/// Discrete LQR with [`DareOptions::default`]: minimizes `Σ xᵀQx + uᵀRu` over `u = −K x`.
///
/// # Errors
/// As [`dlqr_with`].
pub fn dlqr(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> Result<Lqr, ControlError> {
    dlqr_with(a, b, q, r, &DareOptions::default())
}

/// Discrete LQR with explicit DARE options.
///
/// Solves the DARE with [`solve_dare`](crate::solve_dare), then `K = (R + BᵀPB)⁻¹ BᵀPA` by a Cholesky
/// solve, and checks the closed loop `A − BK`.
///
/// # Errors
/// Every error of [`solve_dare`](crate::solve_dare); [`ControlError::SingularSolve`] if `R + BᵀPB` is not
/// positive definite; [`ControlError::ClosedLoopUnstable`] if rounding left `ρ(A − BK) ≥ 1`.
pub fn dlqr_with(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    opts: &DareOptions,
) -> Result<Lqr, ControlError> {
    let solution = dare::solve_dare(a, b, q, r, opts)?;
    let (k, _) = dare::riccati_gain(a, b, &check::symmetrize(r), &solution.p)?;
    let closed_loop = a - b * &k;
    let closed_loop_eigenvalues =
        check::eigenvalues(&closed_loop, "QR eigenvalue iteration on A − BK did not converge")?;
    let spectral_radius = closed_loop_eigenvalues.iter().map(|z| z.norm()).fold(0.0, f64::max);
    if spectral_radius >= 1.0 {
        return Err(ControlError::ClosedLoopUnstable { spectral_radius });
    }
    Ok(Lqr {
        k,
        p: solution.p,
        residual_rel: solution.residual_rel,
        closed_loop_eigenvalues,
        spectral_radius,
        iterations: solution.iterations,
        refinement_steps: solution.refinement_steps,
    })
}

/// A discrete LQR design with integral action (thesis eq. 14-17).
///
/// Plant `x_{t+1} = Φ x_t + Γ u_t`, integral state `i_{t+1} = i_t + h (r_t − C_q x_t)`, law
/// `u_t = −L x_t − l_i i_t`. See [`design_lqi`] for the sign convention.
#[derive(Debug, Clone, PartialEq)]
pub struct LqiDesign {
    /// State-feedback gain `L` (m×n).
    pub l: DMatrix<f64>,
    /// Integral gain `l_i` (m×p).
    pub l_i: DMatrix<f64>,
    /// Gain on the previous command `u_{t−1}` (m×m): zero unless designed for a transport delay by
    /// [`design_lqi_delayed`]; then the law is `u_t = −L x_t − l_u u_{t−1} − l_i i_t`.
    pub l_u: DMatrix<f64>,
    /// Stabilizing DARE solution of the augmented problem ((n+p)×(n+p)).
    pub p_riccati: DMatrix<f64>,
    /// Eigenvalues of `A_aug − B_aug [L, l_i]`, by decreasing magnitude.
    pub closed_loop_eigenvalues: Vec<Complex<f64>>,
    /// `max |λ|` of the closed loop, strictly below 1.
    pub spectral_radius: f64,
    /// Relative DARE residual of `p_riccati`, see [`dare_residual_rel`](crate::dare_residual_rel).
    pub residual_rel: f64,
    /// SDA doubling steps used.
    pub iterations: usize,
    /// Newton refinement steps kept after SDA (see [`solve_dare`](crate::solve_dare)).
    pub refinement_steps: usize,
    /// Augmented transition `A_aug = [[Φ, 0], [−h C_q, I]]` ((n+p)×(n+p)).
    pub phi_aug: DMatrix<f64>,
    /// Augmented input matrix `B_aug = [[Γ], [0]]` ((n+p)×m).
    pub gamma_aug: DMatrix<f64>,
    /// Sampling period `h` in seconds used for the integrator.
    pub period_s: f64,
}

/// LQR with integral action with [`DareOptions::default`]; see [`design_lqi_with`].
///
/// # Errors
/// As [`design_lqi_with`].
pub fn design_lqi(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    c_q: &DMatrix<f64>,
    period_s: f64,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<LqiDesign, ControlError> {
    design_lqi_with(phi, gamma, c_q, period_s, q, r, &DareOptions::default())
}

/// Designs `u = −L x − l_i i` for the sampled plant `x_{t+1} = Φ x_t + Γ u_t` with integral action on
/// the outputs `C_q x` (thesis eq. 14-17).
///
/// * `phi` (n×n), `gamma` (n×m): the ZOH plant, e.g. from [`zoh`](crate::zoh).
/// * `c_q` (p×n): selects the tracked outputs; for the TAU, `[0₆ I₆]` picks the joint angles out of
///   `x = [q̇1..q̇6, q1..q6]`.
/// * `period_s`: the sampling period `h` of the integrator.
/// * `q` ((n+p)×(n+p)): weight of the augmented state `[x; i]`; the thesis uses
///   `blockdiag(I₆, 10⁶·I₆, 10⁸·I₆)`. `r` (m×m): input weight, the thesis uses `I₆`.
///
/// **Sign convention.** The integral state accumulates the tracking error,
/// `i_{t+1} = i_t + h (r_t − C_q x_t)` (rad·s for joint angles), and the law is
/// `u_t = −L x_t − l_i i_t`. The design is the DARE/LQR of the augmented regulator
///
/// ```text
/// [x; i]_{t+1} = A_aug [x; i]_t + B_aug u_t,   A_aug = [[Φ, 0], [−h C_q, I]],   B_aug = [[Γ], [0]]
/// ```
///
/// (the reference enters as the disturbance `[0; h r_t]`), with `[L, l_i] = K_aug`. Because `i` grows
/// when the output lags the reference, `l_i` acts with the opposite sign to the position part of `L`:
/// for the TAU its diagonal is negative, so a positive error pushes the torque positive. With any
/// constant reference the closed loop settles where `C_q x = r` (zero steady-state error).
///
/// # Errors
/// [`ControlError::InvalidPeriod`]; shape/finiteness errors (`Φ` n×n, `Γ` n×m, `C_q` p×n, `Q`
/// (n+p)×(n+p), `R` m×m); every error of [`dlqr_with`] for the augmented system, e.g.
/// [`ControlError::NotStabilizable`] if the tracked outputs cannot be held (more outputs than inputs,
/// or a transmission zero at 1).
pub fn design_lqi_with(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    c_q: &DMatrix<f64>,
    period_s: f64,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    opts: &DareOptions,
) -> Result<LqiDesign, ControlError> {
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(ControlError::InvalidPeriod { period_s });
    }
    let (n, m, p) = plant_dimensions(phi, gamma, c_q)?;
    check::shape(q, "Q", n + p, n + p, "one row and column per augmented state [x; i] (n + p)")?;
    check::shape(r, "R", m, m, "one row and column per input (column of Γ)")?;
    for (mat, name) in [(phi, "Φ"), (gamma, "Γ"), (c_q, "C_q")] {
        check::finite(mat, name)?;
    }

    let mut phi_aug = DMatrix::<f64>::zeros(n + p, n + p);
    phi_aug.view_mut((0, 0), (n, n)).copy_from(phi);
    phi_aug.view_mut((n, 0), (p, n)).copy_from(&(c_q * -period_s));
    phi_aug.view_mut((n, n), (p, p)).fill_with_identity();
    let mut gamma_aug = DMatrix::<f64>::zeros(n + p, m);
    gamma_aug.view_mut((0, 0), (n, m)).copy_from(gamma);

    let lqr = dlqr_with(&phi_aug, &gamma_aug, q, r, opts)?;
    Ok(LqiDesign {
        l: lqr.k.view((0, 0), (m, n)).into_owned(),
        l_i: lqr.k.view((0, n), (m, p)).into_owned(),
        l_u: DMatrix::zeros(m, m),
        p_riccati: lqr.p,
        closed_loop_eigenvalues: lqr.closed_loop_eigenvalues,
        spectral_radius: lqr.spectral_radius,
        residual_rel: lqr.residual_rel,
        iterations: lqr.iterations,
        refinement_steps: lqr.refinement_steps,
        phi_aug,
        gamma_aug,
        period_s,
    })
}

/// `(n, m, p)` of a plant `Φ` (n×n), `Γ` (n×m), `C_q` (p×n), or the first shape error.
fn plant_dimensions(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    c_q: &DMatrix<f64>,
) -> Result<(usize, usize, usize), ControlError> {
    let n = check::square(phi, "Φ")?;
    check::non_empty(gamma, "Γ")?;
    check::shape(gamma, "Γ", n, gamma.ncols(), "one row per state of Φ")?;
    check::non_empty(c_q, "C_q")?;
    check::shape(c_q, "C_q", c_q.nrows(), n, "one column per state of Φ")?;
    Ok((n, gamma.ncols(), c_q.nrows()))
}

/// What the delayed design's input weight `r` weighs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputCost {
    /// The torque `u_t` (the thesis's R).
    Torque,
    /// The torque's change per period `Δu_t = u_t − u_{t−1}`; the `u_{t−1}` block of `q` then weighs the torque.
    /// Shrinks `l_u` where a torque-size cost makes it large: with `|l_u| > 1` a saturated drive turns
    /// `u_t = −l_u u_{t−1}` into a full-scale period-2 oscillation.
    TorqueRate,
}

/// LQR with integral action for a plant whose input acts one sampling period late (the command computed from
/// the sample at `t` is applied over `[t + h, t + 2h)`: the TAU's CAN drives, which answer the SYNC at `t` with
/// that sample and apply the torque computed from it on receipt, in the next cycle, just before its SYNC):
///
/// ```text
/// [x; w; i]_{t+1} = [[Φ, Γ, 0], [0, 0, 0], [−h C_q, 0, I]] [x; w; i]_t + [[0], [I], [0]] u_t,   w_t = u_{t−1}
/// ```
///
/// The law is `u_t = −L x_t − l_u u_{t−1} − l_i i_t`; `q` is ((n+m+p)×(n+m+p)) over `[x; u_{t−1}; i]` (with
/// [`InputCost::Torque`] a zero block on `u_{t−1}` is fine: those modes sit at 0). With
/// [`InputCost::TorqueRate`] the design input is `Δu` (`w⁺ = w + Δu`) weighted by `r`, and `l_u = K_w − I`.
/// `phi_aug`, `gamma_aug`, `p_riccati` and the eigenvalues are those of this (n+m+p)-state system. With the delay
/// in the design the LQR's guarantees hold for the delayed loop; a delay-free design run behind a delay loses
/// them (for the TAU the thesis's weights go from a spectral radius of 0.99 to 1.15).
///
/// # Errors
/// As [`design_lqi_with`], with `Q` checked against n + m + p.
#[allow(clippy::too_many_arguments)]
pub fn design_lqi_delayed(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    c_q: &DMatrix<f64>,
    period_s: f64,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    cost: InputCost,
    opts: &DareOptions,
) -> Result<LqiDesign, ControlError> {
    let rate = cost == InputCost::TorqueRate;
    let (n, m, _) = plant_dimensions(phi, gamma, c_q)?;
    let mut phi_d = DMatrix::<f64>::zeros(n + m, n + m);
    phi_d.view_mut((0, 0), (n, n)).copy_from(phi);
    phi_d.view_mut((0, n), (n, m)).copy_from(gamma);
    if rate {
        phi_d.view_mut((n, n), (m, m)).fill_with_identity();
    }
    let mut gamma_d = DMatrix::<f64>::zeros(n + m, m);
    gamma_d.view_mut((n, 0), (m, m)).fill_with_identity();
    let mut c_d = DMatrix::<f64>::zeros(c_q.nrows(), n + m);
    c_d.view_mut((0, 0), (c_q.nrows(), n)).copy_from(c_q);
    let mut design = design_lqi_with(&phi_d, &gamma_d, &c_d, period_s, q, r, opts)?;
    design.l_u = design.l.columns(n, m).into_owned();
    if rate {
        design.l_u -= DMatrix::<f64>::identity(m, m);
    }
    design.l = design.l.columns(0, n).into_owned();
    Ok(design)
}

/// The spectral radius of the loop closed by given LQR-with-integral-action gains (e.g. a loaded gain file) on
/// the sampled plant `Φ` (n×n), `Γ` (n×m), tracking `C_q x` (p×n), as [`design_lqi_with`] and
/// [`design_lqi_delayed`] close it: without delay the state `[x; i]` with `u = −L x − l_i i`,
///
/// ```text
/// [[Φ − Γ L, −Γ l_i], [−h C_q, I]]
/// ```
///
/// and with one period of transport delay (`delayed`) the state `[x; u_{t−1}; i]` with
/// `u_t = −L x_t − l_u u_{t−1} − l_i i_t`,
///
/// ```text
/// [[Φ, Γ, 0], [−L, −l_u, −l_i], [−h C_q, 0, I]]
/// ```
///
/// (the same for either [`InputCost`]: the rate design's `l_u` is already `K_w − I`). For the gains a design
/// produced this is its `spectral_radius`.
///
/// # Errors
/// [`ControlError::InvalidPeriod`]; a shape or finiteness error naming the matrix (`L` m×n, `l_i` m×p, `l_u`
/// m×m); [`ControlError::NumericalBreakdown`] if the eigenvalue iteration does not converge.
#[allow(clippy::too_many_arguments)]
pub fn lqi_spectral_radius(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    c_q: &DMatrix<f64>,
    period_s: f64,
    l: &DMatrix<f64>,
    l_i: &DMatrix<f64>,
    l_u: &DMatrix<f64>,
    delayed: bool,
) -> Result<f64, ControlError> {
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(ControlError::InvalidPeriod { period_s });
    }
    let (n, m, p) = plant_dimensions(phi, gamma, c_q)?;
    check::shape(l, "L", m, n, "one row per input, one column per state")?;
    check::shape(l_i, "l_i", m, p, "one row per input, one column per tracked output")?;
    check::shape(l_u, "l_u", m, m, "one row and column per input")?;
    for (mat, name) in [(phi, "Φ"), (gamma, "Γ"), (c_q, "C_q"), (l, "L"), (l_i, "l_i"), (l_u, "l_u")] {
        check::finite(mat, name)?;
    }
    let d = if delayed { m } else { 0 };
    let mut a = DMatrix::<f64>::zeros(n + d + p, n + d + p);
    if delayed {
        a.view_mut((0, 0), (n, n)).copy_from(phi);
        a.view_mut((0, n), (n, m)).copy_from(gamma);
        a.view_mut((n, 0), (m, n)).copy_from(&-l);
        a.view_mut((n, n), (m, m)).copy_from(&-l_u);
        a.view_mut((n, n + m), (m, p)).copy_from(&-l_i);
    } else {
        a.view_mut((0, 0), (n, n)).copy_from(&(phi - gamma * l));
        a.view_mut((0, n), (n, p)).copy_from(&-(gamma * l_i));
    }
    a.view_mut((n + d, 0), (p, n)).copy_from(&(c_q * -period_s));
    a.view_mut((n + d, n + d), (p, p)).fill_with_identity();
    let values =
        check::eigenvalues(&a, "QR eigenvalue iteration on the closed loop of the given gains did not converge")?;
    Ok(values.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// The steady-state Kalman gain of the current estimator `x̂_k = x̄_k + K (y_k − C x̄_k)`,
/// `x̄_{k+1} = Φ x̂_k + Γ u_k`, for process noise covariance `w` (n×n, on the state) and measurement noise
/// covariance `v` (p×p): `K = P Cᵀ (C P Cᵀ + V)⁻¹` with `P` the a-priori covariance, the stabilizing solution of
/// the dual DARE `P = Φ P Φᵀ − Φ P Cᵀ (C P Cᵀ + V)⁻¹ C P Φᵀ + W`.
///
/// # Errors
/// Every error of [`solve_dare`](crate::solve_dare) for `(Φᵀ, Cᵀ, W, V)` (e.g. an undetectable `(C, Φ)`), and
/// [`ControlError::Singular`] if `C P Cᵀ + V` cannot be inverted.
pub fn kalman_gain(
    phi: &DMatrix<f64>,
    c: &DMatrix<f64>,
    w: &DMatrix<f64>,
    v: &DMatrix<f64>,
    opts: &DareOptions,
) -> Result<DMatrix<f64>, ControlError> {
    let solution = crate::solve_dare(&phi.transpose(), &c.transpose(), w, v, opts)?;
    let p = solution.p;
    let innovation = c * &p * c.transpose() + v;
    let inverse = innovation.try_inverse().ok_or(ControlError::SingularSolve { what: "C P Cᵀ + V" })?;
    Ok(&p * c.transpose() * inverse)
}
