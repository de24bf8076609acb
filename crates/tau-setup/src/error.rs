//! [`SetupError`]: why a configuration could not be turned into what runs; each variant keeps its source error
//! and says what to fix.
//!
//! Not here: the configuration's own errors (`tau_config::ConfigError`, with file, line and key), a scenario's
//! (`ScenarioError`).

use std::path::PathBuf;

/// Why the gains, the model, the scenario, the walls or the cycle could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The configuration or its gain file was rejected.
    #[error("{0}")]
    Config(#[from] tau_config::ConfigError),
    /// The nonlinear model could not be built from the configuration.
    #[error("{0}")]
    Model(tau_design::DesignError),
    /// The gain file's matrices are refused by the law or the observer.
    #[error("{}: {source}", path.display())]
    Gains {
        /// The gain file.
        path: PathBuf,
        /// Why.
        source: tau_law::GainsError,
    },
    /// The loaded gains' closed loop on the model's linearization is not stable enough.
    #[error(
        "{}: `L`, `l_i`, `l_u`: the loop these gains close on the model's linearization at the operating point has \
         spectral radius {}, above {} (1 − margin: every mode must decay by e within {} s; the file claims {}): \
         the gains were edited or designed for another model; regenerate them with `tau design --config {} --out {}`",
        path.display(),
        tau_config::num(*.radius),
        tau_config::num(*.max),
        tau_config::num(tau_design::CLOSED_LOOP_DECAY_S_MAX),
        tau_config::num(*.claimed),
        config.display(),
        path.display()
    )]
    Unstable {
        /// The gain file.
        path: PathBuf,
        /// The configuration.
        config: PathBuf,
        /// The recomputed spectral radius.
        radius: f64,
        /// The largest accepted ([`tau_design::spectral_radius_max`]).
        max: f64,
        /// The file's `spectral_radius`.
        claimed: f64,
    },
    /// A design of the gain file's schedule is refused: its closed loop on the model's own linearization at its
    /// node is not stable enough, the node cannot be linearized, or its matrices are refused.
    #[error(
        "{}: schedule node {node}: {reason}; regenerate the file with `tau design --config {} --out {}`",
        path.display(),
        config.display(),
        path.display()
    )]
    Schedule {
        /// The gain file.
        path: PathBuf,
        /// The configuration.
        config: PathBuf,
        /// The node (x fastest).
        node: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A redesign of the gain schedule (for another period or other weights) failed.
    #[error("redesigning the gain schedule at h = {period_s} s: {reason}")]
    ScheduleDesign {
        /// The period designed for (s).
        period_s: f64,
        /// Why.
        reason: String,
    },
    /// The loaded gains' closed loop could not be analysed.
    #[error("{}: `L`, `l_i`, `l_u`: cannot compute the closed loop's spectral radius: {source}", path.display())]
    Check {
        /// The gain file.
        path: PathBuf,
        /// Why.
        source: tau_design::DesignError,
    },
    /// The linearization at the operating point failed.
    #[error("linearization: {0}")]
    Linearize(tau_dynamics::DynamicsError),
    /// The LQR or observer design failed (for a redesign).
    #[error("design at h = {period_s} s, q_angle = {q_angle}: {source}")]
    Design {
        /// The period designed for (s).
        period_s: f64,
        /// The joint-angle weight.
        q_angle: f64,
        /// Why.
        source: tau_design::DesignError,
    },
    /// A redesign's matrices are refused by the law or the observer.
    #[error("{0}")]
    DesignedGains(tau_law::GainsError),
    /// The simulated device's scenario was rejected.
    #[error("[device.sim] scenario: {0}")]
    Scenario(#[from] crate::ScenarioError),
    /// A wall is unusable.
    #[error("{}: wall: {source}", file.display())]
    Wall {
        /// The configuration file.
        file: PathBuf,
        /// Why.
        source: tau_haptics::WallError,
    },
    /// The simulated device's start pose has no joint angles.
    #[error("the simulated device's start pose: {0}")]
    StartPose(tau_dynamics::DynamicsError),
    /// The control cycle refused its parts.
    #[error("the control cycle: {0}")]
    Cycle(tau_cycle::BuildError),
}
