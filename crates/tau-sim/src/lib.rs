//! The simulated TAU device: the nonlinear plant of `tau-dynamics` integrated by RK4 ([`substeps_for`] steps per period) with the motor
//! torques held constant over each control period (zero-order hold, as the thesis's ADAMS–Simulink
//! co-simulation did), and the imperfections of a real rig, each switchable: encoders that quantize the joint
//! angles, drives that saturate the torque, and one control period of transport delay. A scripted hand pushes on
//! the tool centre point.
//!
//! Deterministic: no clock, no randomness; the same inputs give the same numbers, bit for bit.
//!
//! [`SimDevice`] puts the plant behind the daemon's `Device` boundary, in-process.
//!
//! Not here: the controller (the co-simulator closes the loop with the daemon's own cycle code), sockets and real
//! time (the vcan device wraps this plant in `tau-simdev`).

mod device;
mod hand;
mod plant;

pub use device::SimDevice;
pub use hand::{ForceProfile, Hand, SpringHand, Trajectory};
pub use plant::{
    HAND_REFERENCE_N_PER_M, HAND_REFERENCE_N_S_PER_M, Plant, PlantSettings, Realism, STEP_S_MAX, substeps_for,
};
