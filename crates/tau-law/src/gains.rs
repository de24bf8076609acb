//! The gain description a [`crate::ControlLaw`] is built from: plain data, validated once at start-up.
//!
//! Not here: loading gains from JSON or TOML (configuration code does that), designing them (`tau-control`).

use nalgebra::DMatrix;

/// Number of actuated joints (the one definition is the kinematics').
pub use tau_kinematics::JOINTS;
/// Number of states of the joint-coordinate model, `x̃ = [q̇1 … q̇6, q1 … q6]`.
pub const STATES: usize = 2 * JOINTS;

/// LQR-with-integral-action gains and torque limits, as designed by `tau_control::design_lqi` for the
/// state `x̃ = [q̇; q]` and the law `u = −L x̃ − l_i i`, `i_{t+1} = i_t + h (r_t − q_t)`, or by
/// `tau_control::design_lqi_delayed` for a torque acting one period late: `u = −L x̃ − l_u u_prev − l_i i`.
#[derive(Clone, Debug, PartialEq)]
pub struct Gains {
    /// State-feedback gain `L`, row-major: `l[j]` is joint `j`'s torque row over `[q̇1 … q̇6, q1 … q6]`
    /// (N·m·s/rad in the first six columns, N·m/rad in the last six).
    pub l: [[f64; STATES]; JOINTS],
    /// Integral gain `l_i`, row-major (N·m per rad·s). Negative on the diagonal for the TAU.
    pub l_i: [[f64; JOINTS]; JOINTS],
    /// Gain `l_u` on the previous cycle's command (its deviation from the feed-forward), row-major,
    /// dimensionless: the delay-aware design's (`tau_control::design_lqi_delayed`); all zero for a plant
    /// without transport delay.
    pub l_u: [[f64; JOINTS]; JOINTS],
    /// Sampling period `h` the gains were designed for (s).
    pub period_s: f64,
    /// Largest torque magnitude each motor may be commanded (N·m), before the soft-start scale.
    pub torque_nm_max: [f64; JOINTS],
}

/// Why a gain description was rejected.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum GainsError {
    /// A gain matrix has the wrong shape.
    #[error("gain matrix {matrix} is {rows}×{cols} but must be {expected_rows}×{expected_cols}")]
    Shape {
        /// `L`, `l_i` or `l_u`.
        matrix: &'static str,
        /// Rows found.
        rows: usize,
        /// Columns found.
        cols: usize,
        /// Rows required.
        expected_rows: usize,
        /// Columns required.
        expected_cols: usize,
    },
    /// A gain is NaN or infinite.
    #[error("gain {matrix}[{row}][{col}] is not finite; every gain must be a finite number")]
    NonFinite {
        /// `L`, `l_i` or `l_u`.
        matrix: &'static str,
        /// Row (joint, 0-based).
        row: usize,
        /// Column (0-based).
        col: usize,
    },
    /// The period is not a positive finite number of seconds.
    #[error("period_s must be a positive, finite number of seconds, got {period_s}")]
    InvalidPeriod {
        /// The period given (s).
        period_s: f64,
    },
    /// A delay other than 0 or 1 period.
    #[error("delay_periods must be 0 or 1, got {delay_periods}")]
    InvalidDelay {
        /// The delay given (periods).
        delay_periods: u32,
    },
    /// A torque limit is not a positive finite number.
    #[error("torque_nm_max[{joint}] must be a positive, finite torque in N·m, got {value}")]
    InvalidTorqueLimit {
        /// Joint (0-based).
        joint: usize,
        /// The limit given (N·m).
        value: f64,
    },
}

impl Gains {
    /// Gains from the dynamically sized matrices of a design (`LqiDesign::l` is 6×12, `LqiDesign::l_i` and
    /// `LqiDesign::l_u` 6×6).
    ///
    /// # Errors
    /// [`GainsError::Shape`] for wrong shapes; the checks of [`Gains::validate`].
    pub fn from_matrices(
        l: &DMatrix<f64>,
        l_i: &DMatrix<f64>,
        l_u: &DMatrix<f64>,
        period_s: f64,
        torque_nm_max: [f64; JOINTS],
    ) -> Result<Gains, GainsError> {
        for (matrix, m, cols) in [("L", l, STATES), ("l_i", l_i, JOINTS), ("l_u", l_u, JOINTS)] {
            if m.nrows() != JOINTS || m.ncols() != cols {
                return Err(GainsError::Shape {
                    matrix,
                    rows: m.nrows(),
                    cols: m.ncols(),
                    expected_rows: JOINTS,
                    expected_cols: cols,
                });
            }
        }
        let gains = Gains {
            l: std::array::from_fn(|r| std::array::from_fn(|c| l[(r, c)])),
            l_i: std::array::from_fn(|r| std::array::from_fn(|c| l_i[(r, c)])),
            l_u: std::array::from_fn(|r| std::array::from_fn(|c| l_u[(r, c)])),
            period_s,
            torque_nm_max,
        };
        gains.validate()?;
        Ok(gains)
    }

    /// Checks that every gain is finite, the period positive and every torque limit positive.
    ///
    /// # Errors
    /// The first offending value, as a [`GainsError`].
    pub fn validate(&self) -> Result<(), GainsError> {
        for (row, r) in self.l.iter().enumerate() {
            if let Some(col) = r.iter().position(|v| !v.is_finite()) {
                return Err(GainsError::NonFinite { matrix: "L", row, col });
            }
        }
        for (matrix, m) in [("l_i", &self.l_i), ("l_u", &self.l_u)] {
            for (row, r) in m.iter().enumerate() {
                if let Some(col) = r.iter().position(|v| !v.is_finite()) {
                    return Err(GainsError::NonFinite { matrix, row, col });
                }
            }
        }
        if !(self.period_s.is_finite() && self.period_s > 0.0) {
            return Err(GainsError::InvalidPeriod { period_s: self.period_s });
        }
        for (joint, &value) in self.torque_nm_max.iter().enumerate() {
            if !(value.is_finite() && value > 0.0) {
                return Err(GainsError::InvalidTorqueLimit { joint, value });
            }
        }
        Ok(())
    }
}
