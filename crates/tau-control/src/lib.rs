//! Offline controller design for the TAU haptic device (thesis §3.4): change to joint coordinates, ZOH
//! discretization, the discrete algebraic Riccati equation (structure-preserving doubling), LQR and LQR
//! with integral action, Bryson weights.
//!
//! Pure math on `nalgebra::DMatrix<f64>` (sizes vary between the TAU and the tests): no I/O, no time, no
//! global state. Every failure, bad input or numeric, is a [`ControlError`] value that says what to fix.
//!
//! The TAU pipeline:
//!
//! 1. [`to_output_coordinates`]: `Ã = C A C⁻¹`, `B̃ = C B`, so the state is `x̃ = [q̇; q]` (eq. 9-10);
//! 2. [`zoh`]: `Φ = e^{Ãh}`, `Γ = ∫₀ʰ e^{Ãs} ds B̃` at `h = 1 ms` (eq. 11-13);
//! 3. [`design_lqi`]: `u = −L x̃ − l_i i` with `i_{t+1} = i_t + h (r_t − q_t)` (eq. 14-17).
//!
//! One joint (`J = 5e-3 kg·m²`, light damping) at 1 kHz, with the thesis weights:
//!
//! ```
//! use nalgebra::DMatrix;
//! use tau_control::{design_lqi, zoh};
//!
//! # fn main() -> Result<(), tau_control::ControlError> {
//! let (inertia, damping) = (5e-3, 1e-3);
//! // x = [q̇, q]
//! let a = DMatrix::from_row_slice(2, 2, &[-damping / inertia, 0.0, 1.0, 0.0]);
//! let b = DMatrix::from_row_slice(2, 1, &[1.0 / inertia, 0.0]);
//! let plant = zoh(&a, &b, 1e-3)?;
//! let c_q = DMatrix::from_row_slice(1, 2, &[0.0, 1.0]);
//! let q = DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(&[1.0, 1e6, 1e8]));
//! let r = DMatrix::identity(1, 1);
//! let design = design_lqi(&plant.phi, &plant.gamma, &c_q, plant.period_s, &q, &r)?;
//! assert!(design.spectral_radius < 1.0 && design.residual_rel < 1e-9);
//! // u = −L x − l_i i, with i accumulating h (r − q).
//! assert!(design.l_i[(0, 0)] < 0.0);
//! # Ok(())
//! # }
//! ```
//!
//! Not here: the runtime control law (allocation-free, fixed size) — it lives in the loop-facing code
//! and only consumes the gains designed here; the linearized model — that comes from the dynamics crate.

mod check;
mod dare;
mod discretize;
mod eigen;
mod error;
mod lqr;
mod pbh;
mod weights;

pub use dare::{DareOptions, DareSolution, dare_residual_rel, solve_dare};
pub use discretize::{Discrete, OUTPUT_MAP_CONDITION_MAX, OutputCoordinates, to_output_coordinates, zoh};
pub use error::ControlError;
pub use lqr::{
    InputCost, LqiDesign, Lqr, design_lqi, design_lqi_delayed, design_lqi_with, dlqr, dlqr_with, kalman_gain,
    lqi_spectral_radius,
};
pub use pbh::{PBH_RANK_RTOL, check_detectable, check_stabilizable};
pub use weights::bryson_weights;
