//! `taud`, the TAU's real-time daemon, as a library for its binary and its tests: the real-time thread
//! ([`rt`]), the clock ([`clock`]), signals ([`shutdown`]), logging ([`logging`]), systemd notification
//! ([`notify`]) and supervision ([`supervisor`]), the daemon's own settings ([`settings`], [`config`]), the run
//! ([`daemon`]) over the configured device ([`sim`] or [`can`]), time dilation for an emulated host ([`dilation`]), the benchmark ([`mod@bench`]) and a stand-in
//! cycle function ([`demo`]).
//!
//! Threads: `taud-rt` (SCHED_FIFO, the loop, never logs, never allocates after set-up), `taud-supervisor`
//! (drains records, logs, notifies systemd), `taud-ipc-pub` / `taud-ipc-cmd` (iceoryx2: [`ipc`]), ctrlc's
//! `ctrl-c` (signals), and `main` (waits).
//!
//! Not here: the cycle's logic (`tau-loop`), the hardware (`tau-device`, `tau-can`), IPC (`tau-ipc`).

pub mod bench;
pub mod can;
pub mod clock;
pub mod config;
pub mod daemon;
pub mod dilation;
pub mod haptic;
pub mod ipc;
pub mod logging;
pub mod notify;
pub mod record;
pub mod replay;
pub mod rt;
pub mod shutdown;
pub mod sim;
pub mod supervisor;
mod sys;

/// Exit codes of the `taud` binary.
pub mod exit {
    /// Normal stop (including after SIGINT/SIGTERM).
    pub const OK: i32 = 0;
    /// A runtime failure, or a forced exit after a second signal.
    pub const FAILURE: i32 = 1;
    /// Bad arguments or configuration.
    pub const CONFIG: i32 = 2;
    /// The real-time set-up was not permitted and `rt.required = true`.
    pub const RT_REFUSED: i32 = 3;
}
