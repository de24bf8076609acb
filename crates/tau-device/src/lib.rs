//! The hardware boundary of the TAU: the [`Device`] trait the real-time loop drives (read six encoder angles,
//! write six motor torques, enable, disable), its small `Copy` error type [`DeviceError`], a physical loopback
//! device ([`LoopbackDevice`]: six independent second-order joints integrating the torques written) and a
//! [`conformance`] suite that every implementation runs.
//!
//! Not here: sockets, CAN frames, threads or clocks (`tau-can`, `tau-protocol`, `taud`); the nonlinear plant of
//! the parallel mechanism (`tau-sim` / `tau-dynamics`).

pub mod conformance;
mod error;
mod guard;
mod loopback;

pub use error::DeviceError;
pub use guard::DisableOnPanic;
pub use loopback::{LoopbackDevice, LoopbackParams};

/// Number of actuated joints (and encoders, and motors) of the TAU: the one definition is the kinematics'.
pub use tau_kinematics::JOINTS;

/// One encoder sample: the six actuated joint angles and the device's rolling sample counter.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EncoderSample {
    /// Joint angles (rad), thesis order (chain k has joints 2k−1 and 2k).
    pub q_rad: [f64; JOINTS],
    /// Rolling sample counter: advances by one per new sample and wraps at `u32::MAX`. A device whose wire
    /// counter is narrower extends it. A counter that does not advance means no new data (stale encoders).
    pub counter: u32,
    /// When the sample was taken, on the device's clock (ns); informative only, the loop does not trust it.
    pub t_ns: u64,
}

/// The contract's rule for [`Device::write_torques`], shared by the implementations: a non-finite torque is
/// [`DeviceError::InvalidCommand`]; while disabled all-zero torques are accepted with nothing to store
/// (`Ok(false)`) and anything else is [`DeviceError::NotEnabled`]; while enabled the command is to be stored
/// (`Ok(true)`).
pub fn check_torque_write(enabled: bool, torques_nm: &[f64; JOINTS]) -> Result<bool, DeviceError> {
    if !torques_nm.iter().all(|t| t.is_finite()) {
        return Err(DeviceError::InvalidCommand);
    }
    if !enabled {
        return if torques_nm.iter().all(|&t| t == 0.0) { Ok(false) } else { Err(DeviceError::NotEnabled) };
    }
    Ok(true)
}

/// What [`Device::read`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadStatus {
    /// A new sample arrived since the previous read; the output was overwritten and its counter advanced.
    Fresh,
    /// No new sample since the previous read; the output was left untouched.
    Stale,
}

/// The hardware boundary: what the real-time loop needs from a TAU (real drives over CAN, or a simulation).
///
/// The contract, checked by [`conformance`]:
/// - Every method returns within a small bounded time, does not allocate after construction and does not block
///   on a lock held by another thread: all of them may be called from the real-time cycle.
/// - One cycle is `read` → compute → `write_torques` → `sync`. A torque written is latched at the next `sync`;
///   a `sync` produces exactly one new sample (counter + 1) for the next `read`, unless data is lost.
/// - `read` never waits for data: it reports [`ReadStatus::Stale`] and leaves `out` unchanged when nothing new
///   arrived.
/// - A device starts disabled. While disabled its commanded torque is zero; writing all-zero torques is
///   accepted and sends nothing, writing any non-zero torque is refused with [`DeviceError::NotEnabled`].
/// - `disable` zeroes the torque and switches the drives off; it succeeds in any state, any number of times
///   (best effort on a broken bus: the drives' own timeouts take over).
/// - A non-finite torque is refused with [`DeviceError::InvalidCommand`] and the previous command stays.
pub trait Device {
    /// Asks the drives to accept torque commands. Returns without waiting for a confirmation longer than a
    /// bounded time; readiness shows in the following reads.
    fn enable(&mut self) -> Result<(), DeviceError>;

    /// Zero torque, drives off. Idempotent; valid in every state.
    fn disable(&mut self) -> Result<(), DeviceError>;

    /// Whether the drives currently accept torque commands.
    fn is_enabled(&self) -> bool;

    /// Takes the newest encoder sample if one arrived since the last call (see [`ReadStatus`]).
    fn read(&mut self, out: &mut EncoderSample) -> Result<ReadStatus, DeviceError>;

    /// Sets the six motor torques (N·m) to apply from the next [`Device::sync`] on.
    fn write_torques(&mut self, torques_nm: &[f64; JOINTS]) -> Result<(), DeviceError>;

    /// Ends the cycle: commands are latched, and the next sample is triggered.
    fn sync(&mut self) -> Result<(), DeviceError>;

    /// The torques (N·m) the device is currently commanding its drives, after its own limits; all zero while
    /// disabled. This is the device's own record of what it sent, used by tests and the conformance suite.
    fn commanded_torques_nm(&self) -> [f64; JOINTS];
}
