//! The joint-state observer: a steady-state Kalman filter in current-estimator form on the gravity-compensated
//! joint model, so that the law's velocity (and angle) comes from the encoders AND the torques it commanded,
//! with neither the half-period lag of a finite difference nor its quantization noise.
//!
//! Model (designed offline by `tau-design`, ZOH of `q̈ = M⁻¹ (u − u_ff) − M⁻¹ D q̇` at the operating point; gravity is
//! compensated at the measured pose by the cycle, so the model has no position stiffness and holds in absolute
//! joint angles), with a constant torque disturbance `d` (the hand, a wall pushing back, model error) as a state so
//! that a sustained push leaves no bias: `x = [q̇; q; d]`, `x_{k+1} = Φ x_k + Γ w_k`, `w_k` the torque deviation
//! acting over `[k, k+1)`.
//! Per cycle: predict `x̄_k = Φ x̂_{k−1} + Γ w_{k−1}`, correct `x̂_k = x̄_k + K (q_k − C x̄_k)`.
//! With a transport delay of one period the torque acting over `[k−1, k)` is the one commanded at `k − 2`:
//! the observer keeps that history itself ([`Observer::commanded`]).
//!
//! Not here: the design of `Φ, Γ, K` (`tau-design`, `tau_control::kalman_gain`), files.

use nalgebra::{SMatrix, SVector, Vector6};

use crate::{GainsError, JOINTS};

/// Observer states: `[q̇ (6), q (6), d (6)]`, `d` the torque disturbance (N·m).
pub const OBSERVER_STATES: usize = 3 * JOINTS;

/// Observer matrices as plain data (row-major), validated once at start-up.
#[derive(Clone, Debug, PartialEq)]
pub struct ObserverGains {
    /// `Φ` (18 × 18) over `x = [q̇; q; d]`.
    pub phi: [[f64; OBSERVER_STATES]; OBSERVER_STATES],
    /// `Γ` (18 × 6), per N·m of torque deviation.
    pub gamma: [[f64; JOINTS]; OBSERVER_STATES],
    /// Kalman gain `K` (18 × 6), per rad of innovation.
    pub k: [[f64; JOINTS]; OBSERVER_STATES],
    /// Periods between a command and its torque acting (0 or 1).
    pub delay_periods: u32,
}

impl ObserverGains {
    /// Checks that every entry is finite and the delay is 0 or 1.
    ///
    /// # Errors
    /// [`GainsError::NonFinite`] naming the matrix and entry; [`GainsError::InvalidDelay`].
    pub fn validate(&self) -> Result<(), GainsError> {
        let check = |matrix: &'static str, rows: &[&[f64]]| {
            for (row, r) in rows.iter().enumerate() {
                if let Some(col) = r.iter().position(|v| !v.is_finite()) {
                    return Err(GainsError::NonFinite { matrix, row, col });
                }
            }
            Ok(())
        };
        check("observer Phi", &self.phi.iter().map(|r| &r[..]).collect::<Vec<_>>())?;
        check("observer Gamma", &self.gamma.iter().map(|r| &r[..]).collect::<Vec<_>>())?;
        check("observer K", &self.k.iter().map(|r| &r[..]).collect::<Vec<_>>())?;
        if self.delay_periods > 1 {
            return Err(GainsError::InvalidDelay { delay_periods: self.delay_periods });
        }
        Ok(())
    }
}

/// The runtime observer. Allocation-free; every operation is a fixed-size matrix product.
#[derive(Clone, Debug)]
pub struct Observer {
    phi: SMatrix<f64, OBSERVER_STATES, OBSERVER_STATES>,
    gamma: SMatrix<f64, OBSERVER_STATES, JOINTS>,
    k: SMatrix<f64, OBSERVER_STATES, JOINTS>,
    delay_periods: u32,
    x_hat: SVector<f64, OBSERVER_STATES>,
    /// Torque deviations commanded one and two cycles ago (N·m).
    commanded_1_nm: Vector6<f64>,
    commanded_2_nm: Vector6<f64>,
    primed: bool,
}

impl Observer {
    /// An observer from validated gains, unprimed (the first measurement starts it at rest).
    ///
    /// # Errors
    /// As [`ObserverGains::validate`].
    pub fn new(gains: &ObserverGains) -> Result<Observer, GainsError> {
        gains.validate()?;
        Ok(Observer {
            phi: SMatrix::from_fn(|r, c| gains.phi[r][c]),
            gamma: SMatrix::from_fn(|r, c| gains.gamma[r][c]),
            k: SMatrix::from_fn(|r, c| gains.k[r][c]),
            delay_periods: gains.delay_periods,
            x_hat: SVector::zeros(),
            commanded_1_nm: Vector6::zeros(),
            commanded_2_nm: Vector6::zeros(),
            primed: false,
        })
    }

    /// Starts again from `q` at rest with no torque in flight (start-up, re-enable after a fault).
    pub fn reset(&mut self, q_rad: &Vector6<f64>) {
        self.x_hat = SVector::zeros();
        self.x_hat.fixed_rows_mut::<JOINTS>(JOINTS).copy_from(q_rad);
        self.commanded_1_nm = Vector6::zeros();
        self.commanded_2_nm = Vector6::zeros();
        self.primed = true;
    }

    /// Feeds the cycle's measured angles; returns the estimated `(q, q̇)`. A non-finite measurement leaves the
    /// estimate unchanged (the caller's fault path handles it).
    pub fn update(&mut self, q_rad: &Vector6<f64>) -> (Vector6<f64>, Vector6<f64>) {
        const _: () = assert!(OBSERVER_STATES >= 2 * JOINTS);
        if !self.primed {
            self.reset(q_rad);
        }
        if q_rad.iter().all(|v| v.is_finite()) {
            let acting = if self.delay_periods == 0 { self.commanded_1_nm } else { self.commanded_2_nm };
            let predicted = self.phi * self.x_hat + self.gamma * acting;
            let innovation = q_rad - predicted.fixed_rows::<JOINTS>(JOINTS);
            let corrected = predicted + self.k * innovation;
            if corrected.iter().all(|v| v.is_finite()) {
                self.x_hat = corrected;
            } else {
                self.reset(q_rad);
            }
        }
        (self.x_hat.fixed_rows::<JOINTS>(JOINTS).into_owned(), self.x_hat.fixed_rows::<JOINTS>(0).into_owned())
    }

    /// Replaces `Φ`, `Γ`, `K` (a gain schedule's blend, `crate::Schedule::apply`), keeping the estimate and the
    /// torque history. A non-finite matrix is not taken. No allocation.
    pub fn set_matrices(
        &mut self,
        phi: &SMatrix<f64, OBSERVER_STATES, OBSERVER_STATES>,
        gamma: &SMatrix<f64, OBSERVER_STATES, JOINTS>,
        k: &SMatrix<f64, OBSERVER_STATES, JOINTS>,
    ) {
        if phi.iter().chain(gamma.iter()).chain(k.iter()).all(|v| v.is_finite()) {
            (self.phi, self.gamma, self.k) = (*phi, *gamma, *k);
        }
    }

    /// Tells the observer the torque deviation (command − feed-forward, N·m) this cycle sent.
    pub fn commanded(&mut self, deviation_nm: &Vector6<f64>) {
        self.commanded_2_nm = self.commanded_1_nm;
        self.commanded_1_nm = if deviation_nm.iter().all(|v| v.is_finite()) { *deviation_nm } else { Vector6::zeros() };
    }
}

impl Observer {
    /// The estimated torque disturbance `d` (N·m): what the hand and the walls add to the commanded torque.
    pub fn disturbance_nm(&self) -> Vector6<f64> {
        self.x_hat.fixed_rows::<JOINTS>(2 * JOINTS).into_owned()
    }
}
