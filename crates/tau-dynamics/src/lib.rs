//! Rigid-body dynamics of the TAU haptic device (thesis §2.3, §3.3, §4.1): the equations of motion in platform
//! coordinates, a fourth-order Lie-group integrator for zero-order-hold torques, static equilibrium, numerical
//! linearization to (A, B, C, D) with the change to joint coordinates (thesis eq. 9–10), and the validation of a
//! linear model against the nonlinear one (thesis §4.1.2).
//!
//! Bodies: three revolving platforms, three upper arms, three lower arms (lumped at their two ends), the moving
//! platform with the tool, the motor rotors reflected to the joints; viscous and optional (smoothed) Coulomb
//! friction at the joints; gravity along −z. Coordinates: the platform pose with the world-frame twist
//! (v, ω); the active joints follow from the closed-form inverse kinematics of `tau-kinematics`. Units are SI
//! throughout (m, kg, s, rad, N, N·m). The equations are written out in `model.rs`.
//!
//! ```
//! use nalgebra::{Vector3, Vector6};
//! use tau_dynamics::{Dynamics, DynamicsParams, State};
//! use tau_kinematics::{Geometry, Kinematics};
//!
//! let model = Dynamics::new(Kinematics::new(Geometry::g0())?, DynamicsParams::default())?;
//! let home = model.home();
//! let hold = model.equilibrium_torques(&home)?; // N·m
//! let next = model.step(&State::at_rest(home), &hold, &Vector3::zeros(), 1e-4)?;
//! assert!(next.twist.amax() < 1e-9); // held still
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Not here: controllers and discretization (`tau-control`), I/O and configuration files (`tau-config`), the
//! co-simulation loop (`tau-sim`). This crate knows nothing of time beyond the step it is given.

mod equilibrium;
mod integrate;
mod linalg;
mod linearize;
mod model;
mod params;
mod so3;
mod validate;

use nalgebra::Vector6;
use tau_kinematics::{FkError, IkError, Pose};

pub use equilibrium::{TABLE4_NMM, Table4Row};
pub use linearize::{
    INPUT_NAMES, LinearModel, LinearizeOptions, Matrix12, Matrix12x6, OUTPUT_NAMES, STATE_NAMES, StepAgreement,
    linearize, to_joint_coordinates,
};
pub use model::{Dynamics, Energy, EquationsOfMotion, Statics};
pub use params::{BodyParams, ChainParams, DynamicsParams, JointParams, ParamsError};
pub use validate::{Pulse, ValidationReport, validate_linear};

/// The state of the device: the platform-origin pose and the platform twist.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// Pose of the platform frame (origin position in the world frame, m; orientation). With a TCP offset this
    /// differs from the TCP pose the kinematics crate works with: see [`Dynamics::tcp_pose`].
    pub platform: Pose,
    /// Twist (v, ω): velocity of the platform origin (m/s) and angular velocity (rad/s), both in the world frame.
    pub twist: Vector6<f64>,
}

impl State {
    /// The platform at rest at `platform`.
    pub fn at_rest(platform: Pose) -> State {
        State { platform, twist: Vector6::zeros() }
    }
}

/// Why the model could not be evaluated, integrated or linearized. Small and `Copy`: safe for the simulation
/// loop.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// The platform pose has no inverse kinematics (it left the reachable set).
    #[error("{0}; the state left the reachable set: start inside the workspace, or reduce the torques or the step")]
    OutOfReach(IkError),
    /// Forward kinematics failed (when a state is built from joint angles).
    #[error("{0}")]
    Forward(FkError),
    /// A chain is at a serial singularity (det B_k = 0): its joint rates are undefined.
    #[error(
        "chain {chain} is at a serial singularity (det B = 0): move the platform away from the stretched or folded arm"
    )]
    SerialSingular {
        /// Chain number, 1-based.
        chain: usize,
    },
    /// The inverse Jacobian is singular: the platform twist is not determined by the joint rates.
    #[error("parallel singularity: the joint rates do not determine the platform twist; move away from it")]
    ParallelSingular,
    /// The mass matrix is not positive definite (a parameter set with massless, inertia-free directions).
    #[error("the mass matrix is not positive definite: give the rotors or the links some inertia")]
    MassMatrixNotPositiveDefinite,
    /// A state, input or result was NaN or infinite.
    #[error("non-finite {what}: check the inputs (state, torques, force) for NaN or infinity")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
    },
    /// An argument is out of its range (step size, pulse, option).
    #[error("invalid {what}: {requirement}")]
    InvalidArgument {
        /// Which argument.
        what: &'static str,
        /// What it must be.
        requirement: &'static str,
    },
}
