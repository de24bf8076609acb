//! The daemon's inter-process interface, started and stopped around the loop (`[ipc]`, docs/ipc.md):
//!
//! - the **gateway** (`gateway.rs`): a child process that publishes all telemetry of the loop's ring as
//!   `<instance>/state`, statistics every second on `<instance>/stats` and fault transitions on
//!   `<instance>/faults` over iceoryx2; this process maps no shared memory. The `taud-gateway` thread copies all
//!   telemetry into a second ring (the tap) for the supervisor, which thus sees the same telemetry as without
//!   IPC, and restarts the gateway when it dies.
//! - the **command server** (`taud-ipc-cmd`, `tau_ipc::server`): the Unix socket `<instance>.commands` in the
//!   runtime folder; the peer's user is checked (the daemon's user, root, `[ipc] command_group`), requests are
//!   validated and go into a lock-free queue the loop empties at a cycle boundary.
//!
//! Both are outside the real-time thread; the loop thread never calls iceoryx2 or a socket.
//!
//! Not here: the root folder and its check (`tau_ipc::root`, called from `daemon.rs` with the lock), the
//! services (`tau-ipc`), the telemetry → state mapping and the queues (`bridge.rs`), applying the commands
//! (`tau_setup::HapticCycle`, the loop's `Commands`).

use crate::bridge::CommandReceiver;
use crate::gateway::{GatewayHandle, GatewayReport, GatewaySettings};
use tau_ipc::{CommandAccess, CommandLimits, IpcError, ServerHandle, ServerReport, ServerSettings, ServiceNames};
use tau_loop::Telemetry;
use tau_loop::ring::Consumer;

use tau_setup::DaemonConfig;

/// Capacity of the command queue towards the loop.
pub const COMMAND_QUEUE: usize = 64;

/// The running gateway and server.
pub struct Ipc {
    gateway: GatewayHandle,
    server: ServerHandle,
}

/// What the interface did over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IpcReport {
    /// The gateway's counts (states published, lost, starts and deaths of the gateway process).
    pub gateway: GatewayReport,
    /// Records the loop dropped because the ring was full.
    pub ring_dropped: u64,
    /// The server's counts (accepted, rejected, busy, refused peers).
    pub server: ServerReport,
}

/// What the loop and the supervisor get from a started interface.
pub struct Started {
    /// The handles, to stop after the loop thread returned.
    pub ipc: Ipc,
    /// The tap: the supervisor's copy of all telemetry.
    pub records: Consumer<Telemetry>,
    /// The loop's end of the command queue.
    pub commands: CommandReceiver,
}

/// The limits requests are validated against: the wall point inside the `[workspace]` box, at most
/// `tau_haptics::MAX_WALLS` walls, the stiffness scale within `[ipc]`'s range.
pub fn limits(cfg: &DaemonConfig) -> CommandLimits {
    let ws = &cfg.tau.kinematics.geometry().workspace;
    let ipc = &cfg.tau.daemon.ipc;
    CommandLimits {
        walls_max: tau_haptics::MAX_WALLS,
        wall_point_m_min: (ws.center_m - ws.half_extent_m).into(),
        wall_point_m_max: (ws.center_m + ws.half_extent_m).into(),
        stiffness_scale_min: ipc.stiffness_scale_min,
        stiffness_scale_max: ipc.stiffness_scale_max,
    }
}

/// Who may command, from `[ipc] command_group`.
///
/// # Errors
/// The configured group does not exist on this machine.
pub fn access(cfg: &DaemonConfig) -> Result<CommandAccess, String> {
    match &cfg.tau.daemon.ipc.command_group {
        Some(g) => CommandAccess::with_group(g).map_err(|e| format!("{}: [ipc] {e}", cfg.tau.source.display())),
        None => Ok(CommandAccess::own_user()),
    }
}

/// Starts the command server and the gateway on `rx` (the loop's ring); returns once the command socket accepts
/// connections (the gateway's services follow within its start-up).
///
/// # Errors
/// [`IpcError`] if the socket cannot be bound, the group does not exist, or a thread cannot start.
pub fn start(
    cfg: &DaemonConfig,
    rx: Consumer<Telemetry>,
    tap_capacity: usize,
    initial_walls: usize,
) -> Result<Started, IpcError> {
    let instance = &cfg.tau.daemon.ipc.instance;
    let names = ServiceNames::new(instance)?;
    let (cmd_tx, commands) = crate::bridge::command_queue(COMMAND_QUEUE);
    let mut settings = ServerSettings::new(names, limits(cfg), initial_walls);
    settings.access = access(cfg).map_err(|e| IpcError::ice("command access", e))?;
    let server = tau_ipc::server::spawn(cmd_tx, settings)?;
    let (tap_tx, records) = tau_loop::ring::ring(tap_capacity);
    let gateway = crate::gateway::spawn(rx, tap_tx, GatewaySettings::new(instance))
        .map_err(|e| IpcError::ice("spawning thread taud-gateway", e))?;
    Ok(Started { ipc: Ipc { gateway, server }, records, commands })
}

impl Ipc {
    /// Stops the server, then the gateway after a final drain (call after the loop thread returned).
    pub fn stop(self) -> IpcReport {
        let server = self.server.stop().unwrap_or_else(|e| {
            tracing::warn!("command server: {e}");
            ServerReport::default()
        });
        let gateway = self.gateway.stop();
        IpcReport { ring_dropped: gateway.ring_dropped, gateway, server }
    }
}
