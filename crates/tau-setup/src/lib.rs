//! Start-up: the one place that turns a validated configuration into what runs. The daemon (`taud` and
//! `taud --check`), the simulated drives (`tau-simdev`), the co-simulator (`tau cosim`) and `tau replay` all build
//! through here, so they build the same thing.
//!
//! - [`DaemonConfig`] (`config.rs`): the configuration file, read once, with the loop's period check.
//! - [`Setup`] (`setup.rs`): the model and the gain file, hash-checked against the configuration and turned into
//!   the runtime gains; a redesign for another period or other weights.
//! - [`Scenario`] (`scenario/`): a scenario file (the simulated device's hand, start pose, walls; the
//!   co-simulator's analysis and expected metrics), read like the configuration: raw schema, then validated.
//! - [`HapticCycle`] (`cycle.rs`): the control cycle (`tau-cycle`) as the loop's cycle function, and the
//!   [`CycleCommand`]s it applies at a cycle boundary.
//! - [`build`] (`rig.rs`): configuration → [`Rig`]: the cycle, its walls and the device `[device] kind` chose.
//! - [`schedule`]: a gain schedule's check between its nodes (cell centres: stability, blend vs direct design).
//! - [`replay`] (`replay.rs`): a recording of `taud --record` through the same loop and cycle, bit for bit;
//!   [`hash`]: the configuration hash a recording carries. [`TimeDilation`] (`dilation.rs`): `taud
//!   --time-dilation` as loop settings.
//!
//! Not here: the file formats (`tau-config`, `tau-record`), the loop (`tau-loop`), threads, sockets and shared
//! memory (`taud`, `tau-can`, `tau-ipc`), the co-simulation loop and its metrics (`tau-cosim`).

pub mod config;
pub mod cycle;
pub mod dilation;
mod error;
pub mod hash;
pub mod replay;
pub mod rig;
pub mod scenario;
pub mod schedule;
mod setup;

pub use config::DaemonConfig;
pub use cycle::{CommandRamp, CycleCommand, HapticCycle};
pub use dilation::TimeDilation;
pub use error::SetupError;
pub use rig::{DevicePlan, Rig, SimPlan, build};
pub use scenario::{Scenario, ScenarioError};
pub use setup::{Setup, WeightOverrides, tuning_from_file};
