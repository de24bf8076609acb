//! The TAU's real-time cycle as pure logic: the safety state machine ([`Mode`], [`Event`], [`transition`]),
//! the fault detectors ([`detect`]), the soft-started torque clamp ([`torque`]), the deadline and overrun
//! policy ([`Scheduler`]), timing histograms ([`Timing`]), the lock-free SPSC ring that carries each
//! [`CycleRecord`] to the non-real-time side ([`ring`]), the shared heartbeat and requests ([`Link`]), and
//! their composition into one cycle ([`LoopCore`]) and a deadline loop ([`Driver`]).
//!
//! **Where the full cycle plugs in:** [`CycleFn`] (FK → collide → IK → control law) and the *(cycle function)*
//! fields of [`CycleRecord`]. Everything around it — detectors, modes, clamp, write, timing — is here.
//!
//! Nothing here allocates, locks, logs or blocks after construction; every loop has a fixed bound.
//!
//! Not here: threads, clocks, signals, sockets, logging (`taud`); kinematics, walls, the control law
//! (`tau-kinematics`, `tau-haptics`, `tau-law`).

mod cycle;
pub mod detect;
mod driver;
mod hist;
mod link;
mod mode;
mod record;
pub mod ring;
mod schedule;
pub mod torque;

pub use cycle::{Commands, CycleFn, CycleInput, Lap, LoopCore, LoopSettings};
pub use detect::{SafetyLimits, WorkspaceBox};
pub use driver::{CycleHooks, Driver, StepEnd};
pub use hist::{BUCKETS, Histogram, Phase, Summary, Timing};
pub use link::{Link, LinkSnapshot};
pub use mode::{Event, FaultCause, Mode, transition};
pub use record::{CYCLE_RECORD_BYTES, CycleRecord, FkStatus};
pub use schedule::{Clock, ManualClock, Scheduler, Tick};
