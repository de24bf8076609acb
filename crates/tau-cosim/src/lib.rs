//! Co-simulation of the TAU haptic device rendering stiff walls by position control: the daemon's own control
//! cycle (`tau-cycle`) at the control rate against the nonlinear plant (`tau-sim`) integrated by RK4 (one step per period
//! of 1 ms or less, finer for a stiff hand: `tau_sim::substeps_for`) with zero-order-hold torques, with the realism the thesis's model lacks (encoder quantization, estimated velocity,
//! transport delay, torque saturation; each switchable), scripted hands, metrics, plots and the stiffness sweep
//! against a classic spring–damper wall.
//!
//! - [`run()`]: one deterministic run of a scenario (`tau_setup::Scenario`, `config/scenarios/*.toml`) on a
//!   configuration's [`tau_setup::Setup`], every cycle recorded; [`metrics::evaluate`]: its metrics.
//! - [`output`]: CSV, `metrics.json`, SVG plots. [`sweep`]: the largest stable stiffness over period and Q.
//! - [`loop_analysis`]: the spectral radius of the sampled loop with the delay and the estimator.
//! - [`matrix`]: the push scenario over the workspace (places, directions, orientations, hands), in parallel.
//!
//! Not here: the scenario file and the configuration's model and gains (`tau-setup`), the control cycle
//! (`tau-cycle`), the plant (`tau-sim`), the command line (`tau cosim`).

pub mod loop_analysis;
pub mod matrix;
pub mod metrics;
pub mod output;
mod run;
mod spring_damper;
pub mod sweep;

pub use run::{ContactLimits, Run, RunError, Sample, ScenarioProblem, run};
pub use spring_damper::{SpringDamper, SpringDamperOutput};
