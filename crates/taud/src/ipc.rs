//! The daemon's inter-process interface, started and stopped around the loop (`[ipc]`, docs/ipc.md): the
//! state publisher (`taud-ipc-pub`: all telemetry of the loop's ring as `<instance>/state`, statistics every
//! second on `<instance>/stats`, fault transitions on `<instance>/faults`) and the command server
//! (`taud-ipc-cmd`: validated requests on `<instance>/commands` into a lock-free queue the loop empties at a
//! cycle boundary). Both are non-real-time threads; the loop thread never calls iceoryx2.
//!
//! The publisher copies all telemetry into a second ring (the tap) for the supervisor, which thus sees the
//! same telemetry as without IPC.
//!
//! Not here: the services (`tau-ipc`), the telemetry → state mapping and the queues (`bridge.rs`), applying the
//! commands (`tau_setup::HapticCycle`, the loop's `Commands`).

use crate::bridge::{CommandReceiver, RingSource};
use tau_ipc::{
    CommandLimits, IpcError, PublisherHandle, PublisherReport, PublisherSettings, ServerHandle, ServerReport,
    ServerSettings, ServiceNames,
};
use tau_loop::Telemetry;
use tau_loop::ring::Consumer;

use tau_setup::DaemonConfig;

/// Capacity of the command queue towards the loop.
pub const COMMAND_QUEUE: usize = 64;

/// The running publisher and server.
pub struct Ipc {
    publisher: PublisherHandle,
    server: ServerHandle,
}

/// What the interface did over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IpcReport {
    /// The publisher's counts (states published, lost, the loop's ring drops).
    pub publisher: PublisherReport,
    /// The server's counts (accepted, rejected, busy).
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

/// Starts the publisher on `rx` (the loop's ring) and the command server; returns once the services exist.
///
/// # Errors
/// [`IpcError`] if a service cannot be created (e.g. one of the same name with other QoS).
pub fn start(
    cfg: &DaemonConfig,
    rx: Consumer<Telemetry>,
    tap_capacity: usize,
    initial_walls: usize,
) -> Result<Started, IpcError> {
    let names = ServiceNames::new(&cfg.tau.daemon.ipc.instance)?;
    let (tap_tx, records) = tau_loop::ring::ring(tap_capacity);
    let publisher =
        tau_ipc::publisher::spawn(RingSource::new(rx).with_tap(tap_tx), PublisherSettings::new(names.clone()))?;
    let (cmd_tx, commands) = crate::bridge::command_queue(COMMAND_QUEUE);
    let server = tau_ipc::server::spawn(cmd_tx, ServerSettings::new(names, limits(cfg), initial_walls))?;
    Ok(Started { ipc: Ipc { publisher, server }, records, commands })
}

impl Ipc {
    /// Stops the server, then the publisher after a final drain (call after the loop thread returned).
    pub fn stop(self) -> IpcReport {
        let server = self.server.stop().unwrap_or_else(|e| {
            tracing::warn!("command server: {e}");
            ServerReport::default()
        });
        let publisher = self.publisher.stop().unwrap_or_else(|e| {
            tracing::warn!("state publisher: {e}");
            PublisherReport::default()
        });
        IpcReport { publisher, server }
    }
}
