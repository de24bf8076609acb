//! The daemon's SocketCAN device (`[device] kind = "can"`): `tau_can::CanDevice` on the configured interface,
//! with the same control cycle as the simulated device (`sim::control`: the model, the gains for the loop period,
//! the `[[wall]]` walls). The drives' pose is unknown until they answer, so the cycle starts at the operating
//! point; arming resets it bumplessly at the measured pose (`HapticCycle`'s `rearm`). Device errors (bus-off,
//! error passive, interface down, writes failing past `write_failures_max`) come out of the device's `read` and
//! `sync` and the loop's safety chain turns them into Fault. Everything here runs before the first cycle.
//!
//! Not here: frames and bus load (`tau-protocol`), the socket (`tau-can`), the cycle function (`haptic.rs`).

use tau_can::{CanDevice, SocketBus};
use tau_cycle::Cycle;
use tau_haptics::Wall;
use tau_protocol::CanSettings;

use crate::config::DaemonConfig;
use crate::haptic::HapticCycle;
use crate::sim::{self, SimError};

/// The SocketCAN device and the cycle that drives it.
pub struct CanRig {
    /// The drives on the bus behind the `Device` boundary.
    pub device: CanDevice<SocketBus>,
    /// The control cycle.
    pub cycle: HapticCycle,
    /// The walls rendered (world frame).
    pub walls: Vec<Wall>,
}

/// The control cycle of a CAN device, and its walls (no socket: `tau replay` builds it offline too).
pub fn cycle(cfg: &DaemonConfig) -> Result<(HapticCycle, Vec<Wall>), SimError> {
    let sim::Control { setup, gains, walls, origin, sim } = sim::control(cfg, None)?;
    let q0 = cfg.tau.kinematics.home_joints();
    let cycle =
        Cycle::build(setup.model.clone(), &walls, Default::default(), &gains, sim.estimator_kind(), &q0, &origin)
            .map_err(|e| SimError(format!("the control cycle: {e}")))?;
    Ok((HapticCycle::new(cycle, origin), walls))
}

/// Opens the configured interface and builds the cycle.
pub fn build(cfg: &DaemonConfig, settings: &CanSettings) -> Result<CanRig, SimError> {
    let (cycle, walls) = cycle(cfg)?;
    let device = tau_can::open(settings).map_err(|e| {
        SimError(format!(
            "{}: [device.can] interface `{}`: cannot open it: {e} (is the interface up? `ip link set {} up type can \
             bitrate {}`; in a VM without CAN hardware: `ip link add dev vcan0 type vcan`)",
            cfg.tau.source.display(),
            settings.interface,
            settings.interface,
            settings.plan.spec().nominal_bitrate_bps
        ))
    })?;
    Ok(CanRig { device, cycle, walls })
}
