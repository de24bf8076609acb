//! [`SimDevice`]: the simulated TAU behind the daemon's [`Device`] boundary, in-process. Each `sync` latches the
//! written torques and advances the nonlinear plant by one control period (ZOH, fine steps, the hand pushing);
//! the next `read` returns the encoder angles at the end of that period. What the drives do with the command —
//! transport delay and saturation — is the plant's [`crate::Realism`].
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
        }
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
