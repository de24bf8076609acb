//! The error type of the design functions: every numeric or input failure as a value with its reason.
//!
//! Not here: the small `Copy` error enums of the real-time path; those belong to the loop-facing code.

use std::fmt;

use nalgebra::Complex;

/// Why a controller design step failed, with what to fix.
///
/// Every variant carries the data needed to act on it (which matrix, which shapes, which eigenvalue,
/// how many iterations); the `Display` text is meant for a person running the design tool.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// A matrix has no rows or no columns.
    #[error("matrix {matrix} is empty ({rows}×{cols}); give it at least one row and one column")]
    Empty {
        /// Name of the matrix as used in the documentation (`A`, `B`, `Q`, ...).
        matrix: &'static str,
        /// Number of rows found.
        rows: usize,
        /// Number of columns found.
        cols: usize,
    },

    /// A matrix that must be square is not.
    #[error("matrix {matrix} is {rows}×{cols} but must be square")]
    NotSquare {
        /// Name of the matrix.
        matrix: &'static str,
        /// Number of rows found.
        rows: usize,
        /// Number of columns found.
        cols: usize,
    },

    /// A matrix does not have the shape its role requires.
    #[error(
        "matrix {matrix} is {found_rows}×{found_cols} but must be {expected_rows}×{expected_cols} \
         ({rule})"
    )]
    ShapeMismatch {
        /// Name of the matrix.
        matrix: &'static str,
        /// Number of rows found.
        found_rows: usize,
        /// Number of columns found.
        found_cols: usize,
        /// Number of rows required.
        expected_rows: usize,
        /// Number of columns required.
        expected_cols: usize,
        /// Where the required shape comes from, e.g. "one row per state of A".
        rule: &'static str,
    },

    /// A matrix contains NaN or an infinity.
    #[error("matrix {matrix} has a NaN or infinite entry at row {row}, column {col}; all entries must be finite")]
    NonFinite {
        /// Name of the matrix.
        matrix: &'static str,
        /// Row of the first offending entry (0-based).
        row: usize,
        /// Column of the first offending entry (0-based).
        col: usize,
    },

    /// The sampling period is not a positive finite number of seconds.
    #[error("sampling period must be a positive, finite number of seconds, got {period_s} s")]
    InvalidPeriod {
        /// The period that was given, in seconds.
        period_s: f64,
    },

    /// A matrix that must be symmetric is not (beyond rounding).
    #[error(
        "matrix {matrix} is not symmetric: ‖{matrix} − {matrix}ᵀ‖_F / ‖{matrix}‖_F = {asymmetry_rel:.3e} \
         exceeds {limit:.1e}; weight matrices must equal their transpose"
    )]
    NotSymmetric {
        /// Name of the matrix.
        matrix: &'static str,
        /// Relative asymmetry found.
        asymmetry_rel: f64,
        /// Largest relative asymmetry accepted.
        limit: f64,
    },

    /// A matrix that must be positive semidefinite has a negative eigenvalue.
    #[error(
        "matrix {matrix} must be positive semidefinite but has eigenvalue {min_eigenvalue:.6e}; \
         state weights must not reward any deviation"
    )]
    NotPositiveSemidefinite {
        /// Name of the matrix.
        matrix: &'static str,
        /// Its most negative eigenvalue.
        min_eigenvalue: f64,
    },

    /// A matrix that must be positive definite is not.
    #[error(
        "matrix {matrix} must be positive definite but its smallest eigenvalue is {min_eigenvalue:.6e}; \
         every input must carry a strictly positive cost"
    )]
    NotPositiveDefinite {
        /// Name of the matrix.
        matrix: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },

    /// A matrix that must be inverted is too close to singular.
    #[error(
        "matrix {matrix} is ill-conditioned: condition number {condition:.3e} exceeds {limit:.1e}; \
         rescale it or choose a better-conditioned basis"
    )]
    IllConditioned {
        /// Name of the matrix.
        matrix: &'static str,
        /// Its 2-norm condition number (`f64::INFINITY` if singular).
        condition: f64,
        /// Largest condition number accepted.
        limit: f64,
    },

    /// `(A, B)` is not stabilizable: an eigenvalue on or outside the unit circle cannot be moved by the input.
    #[error(
        "(A, B) is not stabilizable: eigenvalue {} (|λ| = {:.6}) is not reachable from the inputs \
         (σ_min/σ_max of [λI − A, B] = {sigma_ratio:.3e}); add or reroute an actuator, or remove the mode",
        ComplexDisplay(*.eigenvalue),
        .eigenvalue.norm()
    )]
    NotStabilizable {
        /// The offending eigenvalue of the discrete `A`.
        eigenvalue: Complex<f64>,
        /// Smallest over largest singular value of `[λI − A, B]`.
        sigma_ratio: f64,
    },

    /// `(A, C)` is not detectable: an eigenvalue on or outside the unit circle is invisible in `C`
    /// (for the DARE, `C = Q^{1/2}`: the mode carries no cost).
    #[error(
        "(A, Q^1/2) is not detectable: eigenvalue {} (|λ| = {:.6}) is not penalised by the state weight \
         (σ_min/σ_max of [λI − A; C] = {sigma_ratio:.3e}); give that mode a positive weight in Q",
        ComplexDisplay(*.eigenvalue),
        .eigenvalue.norm()
    )]
    NotDetectable {
        /// The offending eigenvalue of the discrete `A`.
        eigenvalue: Complex<f64>,
        /// Smallest over largest singular value of `[λI − A; C]`.
        sigma_ratio: f64,
    },

    /// An iteration did not reach its tolerance within its bound.
    #[error(
        "{what} did not converge in {iterations} iterations: last relative change {last_change_rel:.3e} \
         > tolerance {tolerance:.1e}; raise max_iterations or loosen the tolerance"
    )]
    DidNotConverge {
        /// Which iteration.
        what: &'static str,
        /// Iterations performed.
        iterations: usize,
        /// Relative change of the iterate in the last iteration.
        last_change_rel: f64,
        /// Tolerance on the relative change.
        tolerance: f64,
    },

    /// The DARE solution does not satisfy the equation to the required accuracy.
    #[error(
        "DARE solution is inaccurate: relative residual {residual_rel:.3e} exceeds {limit:.1e}; \
         the problem is ill-conditioned (unstable modes barely reachable, huge gains) or badly scaled: \
         rescale states and inputs, strengthen the actuation or raise residual_rel_max"
    )]
    ResidualTooLarge {
        /// The relative residual found (see [`crate::dare_residual_rel`]).
        residual_rel: f64,
        /// Largest relative residual accepted.
        limit: f64,
    },

    /// A linear solve failed because the matrix was singular or not positive definite.
    #[error("linear solve failed: {what} is singular (or not positive definite)")]
    SingularSolve {
        /// Which matrix could not be factored.
        what: &'static str,
    },

    /// A decomposition did not converge, or an intermediate result became NaN or infinite.
    #[error("numerical breakdown: {what}")]
    NumericalBreakdown {
        /// What broke down.
        what: &'static str,
    },

    /// The designed closed loop is not asymptotically stable.
    #[error("closed loop is not stable: spectral radius {spectral_radius:.9} ≥ 1; check the plant and weights")]
    ClosedLoopUnstable {
        /// Largest closed-loop eigenvalue magnitude.
        spectral_radius: f64,
    },

    /// A Bryson bound is not a positive finite number.
    #[error("Bryson bound #{index} is {value}; each maximum allowed magnitude must be positive and finite")]
    InvalidWeight {
        /// Position of the bad entry.
        index: usize,
        /// Its value.
        value: f64,
    },

    /// A solver option is out of range.
    #[error("option {option} = {value} is invalid: {rule}")]
    InvalidOption {
        /// Name of the option.
        option: &'static str,
        /// Value given.
        value: f64,
        /// What it must satisfy.
        rule: &'static str,
    },
}

/// Formats a complex number as `a+bi` with 9 significant digits.
struct ComplexDisplay(Complex<f64>);

impl fmt::Display for ComplexDisplay {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Complex { re, im } = self.0;
        if im == 0.0 {
            write!(f, "{re:.9}")
        } else {
            let sign = if im < 0.0 { '-' } else { '+' };
            write!(f, "{re:.9}{sign}{:.9}i", im.abs())
        }
    }
}
