//! The TAU's real-time loop as pure logic, one cycle per period: the safety state machine ([`Mode`], [`Event`], [`transition`]),
//! the fault detectors ([`detect`]), the soft-started torque clamp ([`torque`]), the deadline and overrun
//! policy ([`Scheduler`]), timing histograms ([`Timing`]), the lock-free SPSC ring that carries each
//! [`Telemetry`] to the non-real-time side ([`ring`]), the shared heartbeat and requests ([`Link`]), and
//! their composition into one cycle of the loop ([`LoopCore`]) and a deadline loop ([`Driver`]).
//!
//! **Where the control cycle plugs in:** [`CycleFn`] (FK → collide → IK → control law: `tau-cycle`, adapted by
//! `tau_setup::HapticCycle`) and the *(cycle function)* fields of [`Telemetry`]. Everything around it —
//! detectors, modes, clamp, write, timing — is here.
//!
//! Nothing here allocates, locks, logs or blocks after construction; every loop has a fixed bound.
//!
//! Not here: threads, clocks, signals, sockets, logging (`taud`); kinematics, walls, the control law
//! (`tau-kinematics`, `tau-haptics`, `tau-law`).

pub mod detect;
mod driver;
mod hist;
mod link;
mod loop_core;
mod mode;
pub mod ring;
mod schedule;
mod telemetry;
pub mod torque;

pub use detect::{SafetyLimits, WorkspaceBox};
pub use driver::{CycleHooks, Driver, StepEnd};
pub use hist::{BUCKETS, Histogram, Phase, Summary, Timing};
pub use link::{Link, LinkSnapshot};
pub use loop_core::{Commands, CycleFn, CycleInput, Lap, LoopCore, LoopSettings};
pub use mode::{Event, FaultCause, Mode, transition};
pub use schedule::{Clock, ManualClock, Scheduler, Tick};
pub use telemetry::{FkStatus, TELEMETRY_BYTES, Telemetry};
