//! The TAU daemon's inter-process interface over iceoryx2 shared memory: the state published every cycle,
//! statistics at a lower rate, fault events, and a validated command channel. The only crate that links
//! iceoryx2; `docs/ipc.md` documents the services, the payload layouts and the permissions model.
//!
//! - [`State`], [`Stats`]: `#[repr(C)]` fixed-size versioned payloads ([`state`]).
//! - [`CommandRequest`] → [`Validator`] → [`Command`] / [`CommandResponse`] ([`command`]).
//! - Daemon side (non-real-time threads): [`publisher::spawn`] drains a [`StateSource`];
//!   [`server::spawn`] answers commands into a [`CommandSink`].
//! - Client side: [`Reader`], [`FaultListener`], [`CommandClient`] ([`client`]).
//!
//! Not here: the loop, its telemetry and its queues (`tau-loop`; joined in `taud`'s `bridge.rs`). Nothing here runs on
//! the real-time thread.

pub mod client;
pub mod command;
pub mod publisher;
pub mod root;
pub mod server;
pub mod services;
pub mod state;
pub mod wire;

pub use client::{CommandClient, CommandClientError, FaultListener, Reader};
pub use command::{Command, CommandError, CommandLimits, CommandRequest, CommandResponse, Validator, WallSpec};
pub use publisher::{PublisherHandle, PublisherReport, PublisherSettings, StateSource};
pub use root::IpcRoot;
pub use server::{CommandAccess, CommandSink, ServerHandle, ServerReport, ServerSettings};
pub use services::{IpcError, ServiceNames};
pub use state::{PhaseSummary, State, Stats};
