//! `taud`, the TAU's real-time daemon, as a library for its binary and its tests: the real-time thread
//! ([`rt`]), the clock ([`clock`]), signals ([`shutdown`]), logging ([`logging`]), systemd notification
//! ([`notify`]) and supervision ([`supervisor`]), the run ([`daemon`]) over the device and the cycle that
//! `tau_setup::build` makes from the configuration, the IPC ([`ipc`], [`gateway`], joined to the loop by
//! [`bridge`]; one daemon per instance: [`lock`]), the recording ([`record`]), the benchmark ([`mod@bench`]), the
//! runtime directory ([`runtime_dir`]) and the latched fault kept in it across restarts ([`fault`]).
//!
//! Threads: `taud-rt` (SCHED_FIFO, the loop, never logs, never allocates after set-up), `taud-supervisor`
//! (drains the loop's telemetry, logs, notifies systemd), `taud-gateway` (feeds and supervises the gateway
//! process, which publishes over iceoryx2: [`gateway`]), `taud-ipc-cmd` (the command socket: [`ipc`]),
//! `taud-record` (`--record`: writes the recording), ctrlc's `ctrl-c` (signals), and `main` (waits).
//!
//! Not here: building the cycle and the device from the configuration (`tau-setup`), the loop's logic
//! (`tau-loop`), the hardware (`tau-device`, `tau-can`), iceoryx2 (`tau-ipc`).

pub mod bench;
pub mod bridge;
pub mod clock;
pub mod daemon;
pub mod fault;
pub mod gateway;
pub mod ipc;
pub mod lock;
pub mod logging;
pub mod notify;
pub mod record;
pub mod rt;
pub mod runtime_dir;
pub mod shutdown;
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
