//! [`SimDevice`]: the simulated TAU behind the daemon's [`Device`] boundary, in-process. Each `sync` latches the
//! written torques and advances the nonlinear plant by one control period (ZOH, RK4 steps, the hand pushing);
//! the next `read` returns the encoder angles at the end of that period. What the drives do with the command —
//! transport delay and saturation — is the plant's [`crate::Realism`].
//!
//! **Until the loop has taken the tool, the simulated user holds it still where it started** (as a user holds a
//! real TAU's handle, or it rests, while the daemon starts and waits to be armed, and keeps holding it while the
//! soft start brings the motors up to its weight): the plant does not move and its clock, which times the
//! scenario's hand, does not run; the encoders keep answering with fresh, unchanged samples, so the stillness
//! check that automatic arming and a clear need passes. The user lets go after [`SimDevice::release_after`]
//! periods of non-zero torque (0: at the first; `tau-setup` gives the soft start's length); from then on the
//! plant runs under the torques, gravity and the hand (and a disabled device lets it fall).
//!
//! Not here: real time (the daemon's loop paces the calls), sockets (the vcan device wraps the same plant).

use nalgebra::Vector6;
use tau_device::{Device, DeviceError, EncoderSample, JOINTS, ReadStatus};

use crate::Plant;

/// The plant as a [`Device`].
#[derive(Clone, Debug)]
pub struct SimDevice {
    plant: Plant,
    enabled: bool,
    command_nm: [f64; JOINTS],
    latched_nm: [f64; JOINTS],
    counter: u32,
    pending: bool,
    failed: bool,
    taken: bool,
    torque_periods: u32,
    release_after: u32,
}

impl SimDevice {
    /// A disabled device around `plant`.
    pub fn new(plant: Plant) -> SimDevice {
        SimDevice {
            plant,
            enabled: false,
            command_nm: [0.0; JOINTS],
            latched_nm: [0.0; JOINTS],
            counter: 0,
            pending: false,
            failed: false,
            taken: false,
            torque_periods: 0,
            release_after: 0,
        }
    }

    /// The simulated user lets go of the tool only after `periods` periods of non-zero torque (the soft start:
    /// the motors have taken its weight), instead of at the first.
    pub fn release_after(mut self, periods: u32) -> SimDevice {
        self.release_after = periods;
        self
    }

    /// Whether the simulated user still holds the tool at its start (no torque applied yet; the plant stands).
    pub fn held(&self) -> bool {
        !self.taken
    }

    /// The simulated plant (true state, hand force, time).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }
}

impl Device for SimDevice {
    fn enable(&mut self) -> Result<(), DeviceError> {
        self.enabled = true;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), DeviceError> {
        self.enabled = false;
        self.command_nm = [0.0; JOINTS];
        self.latched_nm = [0.0; JOINTS];
        Ok(())
    }

    fn is_enabled(&self) -> bool {
        self.enabled
    }

    fn read(&mut self, out: &mut EncoderSample) -> Result<ReadStatus, DeviceError> {
        if self.failed {
            return Err(DeviceError::Disconnected);
        }
        if !self.pending {
            return Ok(ReadStatus::Stale);
        }
        let q = self.plant.encoders().map_err(|_| DeviceError::Disconnected)?;
        self.pending = false;
        self.counter = self.counter.wrapping_add(1);
        out.q_rad.copy_from_slice(q.as_slice());
        out.counter = self.counter;
        out.t_ns = (self.plant.time_s() * 1e9) as u64;
        Ok(ReadStatus::Fresh)
    }

    fn write_torques(&mut self, torques_nm: &[f64; JOINTS]) -> Result<(), DeviceError> {
        if tau_device::check_torque_write(self.enabled, torques_nm)? {
            self.command_nm = *torques_nm;
        }
        Ok(())
    }

    fn sync(&mut self) -> Result<(), DeviceError> {
        if self.failed {
            return Err(DeviceError::Disconnected);
        }
        self.latched_nm = if self.enabled { self.command_nm } else { [0.0; JOINTS] };
        if !self.taken {
            if self.latched_nm.iter().any(|t| *t != 0.0) {
                self.torque_periods = self.torque_periods.saturating_add(1);
            }
            if self.torque_periods == 0 || self.torque_periods <= self.release_after {
                // Held by the simulated user: a fresh, unchanged sample, no time passes for the plant.
                self.pending = true;
                return Ok(());
            }
            self.taken = true;
        }
        // A plant that left its workspace (the model has no pose there) is a device that stopped answering.
        if self.plant.advance(&Vector6::from_column_slice(&self.latched_nm)).is_err() {
            self.failed = true;
            return Err(DeviceError::Disconnected);
        }
        self.pending = true;
        Ok(())
    }

    fn commanded_torques_nm(&self) -> [f64; JOINTS] {
        if self.enabled { self.command_nm } else { [0.0; JOINTS] }
    }
}
