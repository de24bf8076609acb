//! [`Link`]: the few words the real-time loop and the non-real-time threads share, as atomics. The loop
//! publishes its heartbeat (cycle counter), mode and overrun count each cycle and takes requests (arm, clear,
//! shutdown, force); the supervisor, the signal handler and (later) the IPC command server read and write them.
//! Lock-free, allocation-free, wait-free on the loop's side.
//!
//! Not here: bulk telemetry (the SPSC ring of `Telemetry`s), who sends requests (`taud`, `tau-ipc`).

use std::sync::atomic::{AtomicBool, AtomicU16, AtomicU64, Ordering};

use crate::{Commands, Mode, Telemetry};

/// Shared between the loop and everything else; put it in an `Arc`.
#[derive(Debug, Default)]
pub struct Link {
    cycle: AtomicU64,
    /// Mode (bits 0..3), fault cause (3..7), fault detail (7..15), published flag (15): see `pack`.
    mode: AtomicU16,
    overruns: AtomicU64,
    arm: AtomicBool,
    clear: AtomicBool,
    shutdown: AtomicBool,
    force: AtomicBool,
    zeroed: AtomicBool,
}

/// A consistent-enough view of the loop for supervision (each field read atomically).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LinkSnapshot {
    /// Cycles run (the heartbeat).
    pub cycle: u64,
    /// The mode at the end of the last cycle (`None` before the first).
    pub mode: Option<Mode>,
    /// Deadline overruns since start.
    pub overruns: u64,
    /// The loop has zeroed the torque and disabled the device for good.
    pub zeroed: bool,
}

fn pack(rec: &Telemetry) -> u16 {
    // mode 0..=5 (3 bits), cause 0..=11 (4 bits), detail (8 bits); bit 15 marks "published".
    0x8000 | u16::from(rec.mode & 0x7) | (u16::from(rec.fault & 0xf) << 3) | (u16::from(rec.fault_detail) << 7)
}

fn unpack(v: u16) -> Option<Mode> {
    if v & 0x8000 == 0 {
        return None;
    }
    Mode::from_codes((v & 0x7) as u8, (((v >> 3) & 0xf) as u8, ((v >> 7) & 0xff) as u8))
}

impl Link {
    /// Nothing published, nothing requested.
    pub fn new() -> Link {
        Link::default()
    }

    /// Loop side: publishes the end of a cycle.
    pub fn publish(&self, rec: &Telemetry, overruns: u64) {
        self.mode.store(pack(rec), Ordering::Relaxed);
        self.overruns.store(overruns, Ordering::Relaxed);
        self.cycle.store(rec.cycle, Ordering::Release);
    }

    /// Loop side: takes the pending requests (arm and clear are consumed, shutdown and force stay set).
    pub fn take_commands(&self) -> Commands {
        Commands {
            arm: self.arm.swap(false, Ordering::AcqRel),
            clear: self.clear.swap(false, Ordering::AcqRel),
            shutdown: self.shutdown.load(Ordering::Acquire),
            force: self.force.load(Ordering::Acquire),
            disarm: false,
        }
    }

    /// Loop side: the torque is zero and the device disabled; the loop is leaving.
    pub fn mark_zeroed(&self) {
        self.zeroed.store(true, Ordering::Release);
    }

    /// Asks the loop to arm (Ready → Free).
    pub fn request_arm(&self) {
        self.arm.store(true, Ordering::Release);
    }

    /// Asks the loop to clear a fault (it checks that the device is still).
    pub fn request_clear(&self) {
        self.clear.store(true, Ordering::Release);
    }

    /// Asks the loop to finish its cycle, zero the torque, disable the device and stop.
    pub fn request_shutdown(&self) {
        self.shutdown.store(true, Ordering::Release);
    }

    /// Asks the loop to zero and disable at its next wake-up, without another cycle.
    pub fn request_force(&self) {
        self.force.store(true, Ordering::Release);
    }

    /// Whether a shutdown was requested.
    pub fn shutdown_requested(&self) -> bool {
        self.shutdown.load(Ordering::Acquire)
    }

    /// Reads the loop's state.
    pub fn snapshot(&self) -> LinkSnapshot {
        let cycle = self.cycle.load(Ordering::Acquire);
        LinkSnapshot {
            cycle,
            mode: unpack(self.mode.load(Ordering::Relaxed)),
            overruns: self.overruns.load(Ordering::Relaxed),
            zeroed: self.zeroed.load(Ordering::Acquire),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FaultCause;
    use tau_device::DeviceError;

    #[test]
    fn publish_and_snapshot_round_trip_every_mode() {
        let link = Link::new();
        assert_eq!(link.snapshot().mode, None);
        let mut modes = vec![Mode::Init, Mode::Ready, Mode::Free, Mode::Contact, Mode::SafeStop];
        modes.extend(FaultCause::ALL.map(Mode::Fault));
        modes.push(Mode::Fault(FaultCause::Device(DeviceError::DriveFault { joint: 5 })));
        for (i, mode) in modes.into_iter().enumerate() {
            let (fault, fault_detail) = match mode {
                Mode::Fault(c) => c.code(),
                _ => (0, 0),
            };
            let rec = Telemetry { cycle: i as u64 + 1, mode: mode.code(), fault, fault_detail, ..Default::default() };
            link.publish(&rec, 3);
            let s = link.snapshot();
            assert_eq!((s.cycle, s.mode, s.overruns), (i as u64 + 1, Some(mode), 3));
        }
    }

    #[test]
    fn requests_are_taken_once_but_stop_requests_stay() {
        let link = Link::new();
        assert_eq!(link.take_commands(), Commands::default());
        link.request_arm();
        link.request_clear();
        link.request_shutdown();
        assert_eq!(
            link.take_commands(),
            Commands { arm: true, clear: true, shutdown: true, force: false, disarm: false }
        );
        assert_eq!(
            link.take_commands(),
            Commands { arm: false, clear: false, shutdown: true, force: false, disarm: false }
        );
        link.request_force();
        assert!(link.take_commands().force);
        assert!(!link.snapshot().zeroed);
        link.mark_zeroed();
        assert!(link.snapshot().zeroed);
    }
}
