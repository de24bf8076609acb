//! The runtime control law of the TAU's position-control haptic rendering (thesis §2.1.3, §3.4.3): the discrete
//! LQR with integral action designed offline by `tau-control`, applied once per cycle with fixed-size matrices.
//!
//! Per cycle, [`ControlLaw::update`] takes the measured joint state, the joint reference (`None` in free space)
//! and the gravity-compensation feed-forward, and returns the six motor torques:
//!
//! - free space (no reference): `u = u_ff`; the integrator is held at zero;
//! - contact: `u = u_ff − L (x̃ − x̃_ref) − l_i i`, `i ← i + h (q_ref − q)`, with `x̃ = [q̇; q]`. This is exactly
//!   the sign convention of `tau_control::design_lqi` (`u = −L x̃ − l_i i`, `i_{t+1} = i_t + h (r_t − q_t)`),
//!   written about the reference instead of the operating point;
//! - every torque of the law leaves through its one clamp: per-joint limits from the [`Gains`] times a soft-start
//!   factor `limit_scale ∈ [0, 1]`.
//!
//! The integrator is stored as the torque it contributes, `z = −l_i i` (N·m), a change of variables that is
//! exact for the linear law and makes the anti-windup exact per joint: when joint `j` saturates, `z_j` stops
//! moving further into the saturation (conditional integration), and `z` is kept where `u_ff + z` is within the
//! limit. At contact entry `z` starts at zero (bumpless transfer); it is reset at exit. Non-finite inputs give
//! zero torque and a [`LawFault`], never a panic. Nothing here allocates; every loop has six or twelve turns.
//!
//! ```
//! use nalgebra::Vector6;
//! use tau_law::{ControlLaw, Gains, JointReference, JointState};
//!
//! # fn main() -> Result<(), tau_law::GainsError> {
//! // Diagonal gains for the example; in use they come from `tau_control::design_lqi` via `Gains::from_matrices`.
//! let mut gains = Gains { l: [[0.0; 12]; 6], l_i: [[0.0; 6]; 6], l_u: [[0.0; 6]; 6], period_s: 1e-3, torque_nm_max: [1.5; 6] };
//! for j in 0..6 {
//!     (gains.l[j][j], gains.l[j][6 + j], gains.l_i[j][j]) = (2.0, 800.0, -2e4);
//! }
//! let mut law = ControlLaw::new(&gains)?;
//! let gravity_nm = Vector6::repeat(0.1);
//! let measured = JointState { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::zeros() };
//! // Free space: gravity compensation only.
//! assert_eq!(law.update(&measured, None, &gravity_nm, 1.0).command_nm, gravity_nm);
//! // Contact: the reference is 1 mrad above on every joint, so the torque rises (clamped at 1.5 N·m).
//! let reference = JointReference { q_rad: Vector6::repeat(1e-3), qd_rad_per_s: Vector6::zeros() };
//! let torques = law.update(&measured, Some(&reference), &gravity_nm, 1.0);
//! assert!((torques.command_nm - Vector6::repeat(0.9)).amax() < 1e-12);
//! // Soft start: half the limits.
//! let torques = law.update(&measured, Some(&reference), &gravity_nm, 0.5);
//! assert!(torques.command_nm.iter().all(|t| t.abs() <= 0.75));
//! # Ok(())
//! # }
//! ```
//!
//! [`Observer`] estimates the joint state for the law from the encoders and the commanded torques (a steady-state
//! Kalman filter on the gravity-compensated joint model, aware of the transport delay).
//!
//! Not here: the design of the gains (`tau-control`), the contact reference (`tau-haptics`), the gravity model
//! (the feed-forward is an input), reading gains from files, time.

mod gains;
mod law;
mod observer;
mod prefilter;
mod schedule;

pub use gains::{Gains, GainsError, JOINTS, STATES};
pub use law::{ControlLaw, JointReference, JointState, LawFault, Saturation, Signal, Torques};
pub use observer::{OBSERVER_STATES, Observer, ObserverGains};
pub use prefilter::{Prefilter, PrefilterError};
pub use schedule::{Blend, NodeGains, SCHEDULE_AXIS_MAX, Schedule, ScheduleError};
