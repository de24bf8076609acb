//! [`Tuning`]: the runtime gains of one controller (law and observer) from the rows of a gain file ([`GainRows`],
//! as `tau design` writes them) or from a fresh design's matrices, checked once at start-up. The co-simulator and
//! the daemon build their cycle from this one place.
//!
//! Not here: designing (`tau-design`), reading the file and its hash check (`tau_config::GainFile::load`,
//! `tau_setup::Setup`).

use std::sync::Arc;

use nalgebra::DMatrix;
use tau_law::{Gains, GainsError, JOINTS, OBSERVER_STATES, ObserverGains, Schedule};

/// The law's gains and the observer's, as one value, and the gain schedule when there is one.
#[derive(Clone, Debug, PartialEq)]
pub struct Tuning {
    /// LQR with integral action (and the previous-command gain with a transport delay), at the operating point.
    pub law: Gains,
    /// The joint-state observer, at the operating point.
    pub observer: ObserverGains,
    /// Designs over the workspace, blended at the measured TCP position every cycle (`None`: `law` and
    /// `observer` everywhere). Shared: every cycle built from this tuning reads the same tables.
    pub schedule: Option<Arc<Schedule>>,
}

/// The matrices of a design, dynamically sized as `tau-design` produces them.
#[derive(Clone, Copy, Debug)]
pub struct DesignMatrices<'a> {
    /// `L` (6 × 12).
    pub l: &'a DMatrix<f64>,
    /// `l_i` (6 × 6).
    pub l_i: &'a DMatrix<f64>,
    /// `l_u` (6 × 6).
    pub l_u: &'a DMatrix<f64>,
    /// Observer `Φ` (18 × 18).
    pub observer_phi: &'a DMatrix<f64>,
    /// Observer `Γ` (18 × 6).
    pub observer_gamma: &'a DMatrix<f64>,
    /// Observer `K` (18 × 6).
    pub observer_k: &'a DMatrix<f64>,
    /// Control period (s).
    pub period_s: f64,
    /// Transport delay designed for (periods).
    pub delay_periods: u32,
}

fn fixed<const R: usize, const C: usize>(matrix: &'static str, m: &DMatrix<f64>) -> Result<[[f64; C]; R], GainsError> {
    if m.nrows() != R || m.ncols() != C {
        return Err(GainsError::Shape { matrix, rows: m.nrows(), cols: m.ncols(), expected_rows: R, expected_cols: C });
    }
    Ok(std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)])))
}

/// The gain matrices as rows, borrowed from a gain file (`tau_config::GainFile`), with the period and delay they
/// were designed for.
#[derive(Clone, Copy, Debug)]
pub struct GainRows<'a> {
    /// `L` (6 rows of 12).
    pub l: &'a [Vec<f64>],
    /// `l_i` (6 × 6).
    pub l_i: &'a [Vec<f64>],
    /// `l_u` (6 × 6).
    pub l_u: &'a [Vec<f64>],
    /// Observer `Φ` (18 × 18).
    pub observer_phi: &'a [Vec<f64>],
    /// Observer `Γ` (18 × 6).
    pub observer_gamma: &'a [Vec<f64>],
    /// Observer `K` (18 × 6).
    pub observer_k: &'a [Vec<f64>],
    /// Control period (s).
    pub period_s: f64,
    /// Transport delay designed for (periods).
    pub delay_periods: u32,
}

/// Rows (as in the gain file) to a matrix; ragged rows become NaN entries that validation then names.
fn from_rows(rows: &[Vec<f64>]) -> DMatrix<f64> {
    let (r, c) = (rows.len(), rows.first().map_or(0, Vec::len));
    DMatrix::from_fn(r, c, |i, j| rows[i].get(j).copied().unwrap_or(f64::NAN))
}

impl Tuning {
    /// The same tuning without its schedule: the operating point's design everywhere (for comparisons).
    pub fn one_point(&self) -> Tuning {
        Tuning { schedule: None, ..self.clone() }
    }

    /// From a design's matrices and the torque limits.
    ///
    /// # Errors
    /// [`GainsError`] for a wrong shape or a non-finite entry, naming the matrix.
    pub fn from_matrices(m: &DesignMatrices<'_>, torque_nm_max: [f64; JOINTS]) -> Result<Tuning, GainsError> {
        let law = Gains::from_matrices(m.l, m.l_i, m.l_u, m.period_s, torque_nm_max)?;
        let observer = ObserverGains {
            phi: fixed::<OBSERVER_STATES, OBSERVER_STATES>("observer Phi", m.observer_phi)?,
            gamma: fixed::<OBSERVER_STATES, JOINTS>("observer Gamma", m.observer_gamma)?,
            k: fixed::<OBSERVER_STATES, JOINTS>("observer K", m.observer_k)?,
            delay_periods: m.delay_periods,
        };
        observer.validate()?;
        Ok(Tuning { law, observer, schedule: None })
    }

    /// From the rows of a gain file and the configuration's torque limits.
    ///
    /// # Errors
    /// As [`Tuning::from_matrices`].
    pub fn from_rows(rows: &GainRows<'_>, torque_nm_max: [f64; JOINTS]) -> Result<Tuning, GainsError> {
        let (l, l_i, l_u) = (from_rows(rows.l), from_rows(rows.l_i), from_rows(rows.l_u));
        let (phi, gamma, k) =
            (from_rows(rows.observer_phi), from_rows(rows.observer_gamma), from_rows(rows.observer_k));
        Tuning::from_matrices(
            &DesignMatrices {
                l: &l,
                l_i: &l_i,
                l_u: &l_u,
                observer_phi: &phi,
                observer_gamma: &gamma,
                observer_k: &k,
                period_s: rows.period_s,
                delay_periods: rows.delay_periods,
            },
            torque_nm_max,
        )
    }
}
