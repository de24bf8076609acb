//! The device's side of a recorded cycle: [`RecordingDevice`] wraps the daemon's device and notes what each
//! call returned; [`ReplayDevice`] answers the same calls from a recorded [`Frame`]. What the loop decides from
//! depends only on these answers (the sample, the read status, each call's error, each `is_enabled`), so a
//! replay through the same loop and cycle code reproduces the run bit for bit.
//!
//! Not here: the frame's bytes (`lib.rs`).

use std::cell::Cell;

use tau_device::{Device, DeviceError, EncoderSample, JOINTS, ReadStatus};

use crate::{Frame, ReadOutcome};

/// Most `is_enabled` answers recorded per cycle (the loop asks at most three times; later answers replay as the
/// replay device's own state).
pub const ENABLED_ANSWERS_MAX: u8 = 8;

/// What the device calls of one cycle returned, besides the sample. Error codes are `DeviceError::code` (never
/// 0), 0 for no error.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeviceCalls {
    /// The first `enable` that failed.
    pub enable_error: u8,
    /// The first `write_torques` that failed.
    pub write_error: u8,
    /// The first `sync` that failed.
    pub sync_error: u8,
    /// How many `is_enabled` answers `enabled_answers` holds (≤ [`ENABLED_ANSWERS_MAX`]).
    pub enabled_calls: u8,
    /// Bit k: the k-th `is_enabled` of the cycle answered true.
    pub enabled_answers: u8,
}

fn code_of(r: Result<(), DeviceError>) -> u8 {
    r.err().map_or(0, DeviceError::code)
}

/// Wraps a device and notes, per cycle (from one `read` to the next), what its calls returned. Costs a few
/// byte stores per call; no allocation, no lock.
pub struct RecordingDevice<D> {
    inner: D,
    read: ReadOutcome,
    sample_t_ns: u64,
    calls: DeviceCalls,
    enabled_calls: Cell<u8>,
    enabled_answers: Cell<u8>,
}

impl<D: Device> RecordingDevice<D> {
    /// Wraps `inner`.
    pub fn new(inner: D) -> RecordingDevice<D> {
        RecordingDevice {
            inner,
            read: ReadOutcome::Stale,
            sample_t_ns: 0,
            calls: DeviceCalls::default(),
            enabled_calls: Cell::new(0),
            enabled_answers: Cell::new(0),
        }
    }

    /// The wrapped device.
    pub fn inner(&self) -> &D {
        &self.inner
    }

    /// The wrapped device, mutable (e.g. for fault injection in tests).
    pub fn inner_mut(&mut self) -> &mut D {
        &mut self.inner
    }

    /// The wrapped device, unwrapped.
    pub fn into_inner(self) -> D {
        self.inner
    }

    /// Fills `frame`'s device fields (read outcome, sample time, call results) with this cycle's.
    pub fn fill(&self, frame: &mut Frame) {
        frame.read = self.read;
        frame.sample_t_ns = self.sample_t_ns;
        frame.calls = DeviceCalls {
            enabled_calls: self.enabled_calls.get(),
            enabled_answers: self.enabled_answers.get(),
            ..self.calls
        };
    }
}

impl<D: Device> Device for RecordingDevice<D> {
    fn enable(&mut self) -> Result<(), DeviceError> {
        let r = self.inner.enable();
        if self.calls.enable_error == 0 {
            self.calls.enable_error = code_of(r);
        }
        r
    }

    fn disable(&mut self) -> Result<(), DeviceError> {
        self.inner.disable()
    }

    fn is_enabled(&self) -> bool {
        let answer = self.inner.is_enabled();
        let k = self.enabled_calls.get();
        if k < ENABLED_ANSWERS_MAX {
            self.enabled_answers.set(self.enabled_answers.get() | (u8::from(answer) << k));
            self.enabled_calls.set(k + 1);
        }
        answer
    }

    fn read(&mut self, out: &mut EncoderSample) -> Result<ReadStatus, DeviceError> {
        // A cycle starts with its read.
        self.calls = DeviceCalls::default();
        self.enabled_calls.set(0);
        self.enabled_answers.set(0);
        let r = self.inner.read(out);
        self.read = match r {
            Ok(ReadStatus::Fresh) => ReadOutcome::Fresh,
            Ok(ReadStatus::Stale) => ReadOutcome::Stale,
            Err(e) => ReadOutcome::Error(e.code()),
        };
        self.sample_t_ns = out.t_ns;
        r
    }

    fn write_torques(&mut self, torques_nm: &[f64; JOINTS]) -> Result<(), DeviceError> {
        let r = self.inner.write_torques(torques_nm);
        if self.calls.write_error == 0 {
            self.calls.write_error = code_of(r);
        }
        r
    }

    fn sync(&mut self) -> Result<(), DeviceError> {
        let r = self.inner.sync();
        if self.calls.sync_error == 0 {
            self.calls.sync_error = code_of(r);
        }
        r
    }

    fn commanded_torques_nm(&self) -> [f64; JOINTS] {
        self.inner.commanded_torques_nm()
    }
}

/// Answers a cycle's device calls from its recorded [`Frame`] (set with [`ReplayDevice::play`] before the cycle).
#[derive(Debug, Default)]
pub struct ReplayDevice {
    sample: EncoderSample,
    read: ReadOutcome,
    calls: DeviceCalls,
    enabled: bool,
    enabled_asked: Cell<u8>,
    failed: [bool; 3],
    torques_nm: [f64; JOINTS],
}

/// An error code the recording holds as a `DeviceError` (an unknown code replays as `Protocol`).
fn error_of(code: u8) -> DeviceError {
    DeviceError::from_code(code).unwrap_or(DeviceError::Protocol)
}

impl ReplayDevice {
    /// A disabled device without a sample.
    pub fn new() -> ReplayDevice {
        ReplayDevice::default()
    }

    /// The next cycle's answers.
    pub fn play(&mut self, frame: &Frame) {
        self.sample = EncoderSample { q_rad: frame.q_rad, counter: frame.encoder_counter, t_ns: frame.sample_t_ns };
        self.read = frame.read;
        self.calls = frame.calls;
        self.enabled_asked.set(0);
        self.failed = [false; 3];
    }

    /// Returns the recorded error of call `slot` (0 enable, 1 write, 2 sync) the first time in a cycle.
    fn fail_once(&mut self, slot: usize, code: u8) -> Result<(), DeviceError> {
        if code != 0 && !self.failed[slot] {
            self.failed[slot] = true;
            return Err(error_of(code));
        }
        Ok(())
    }
}

impl Device for ReplayDevice {
    fn enable(&mut self) -> Result<(), DeviceError> {
        self.fail_once(0, self.calls.enable_error)?;
        self.enabled = true;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), DeviceError> {
        self.enabled = false;
        self.torques_nm = [0.0; JOINTS];
        Ok(())
    }

    fn is_enabled(&self) -> bool {
        let k = self.enabled_asked.get();
        self.enabled_asked.set(k.saturating_add(1));
        if k < self.calls.enabled_calls { self.calls.enabled_answers >> k & 1 != 0 } else { self.enabled }
    }

    fn read(&mut self, out: &mut EncoderSample) -> Result<ReadStatus, DeviceError> {
        match self.read {
            ReadOutcome::Fresh => {
                *out = self.sample;
                Ok(ReadStatus::Fresh)
            }
            ReadOutcome::Stale => Ok(ReadStatus::Stale),
            ReadOutcome::Error(code) => Err(error_of(code)),
        }
    }

    fn write_torques(&mut self, torques_nm: &[f64; JOINTS]) -> Result<(), DeviceError> {
        self.fail_once(1, self.calls.write_error)?;
        self.torques_nm = *torques_nm;
        Ok(())
    }

    fn sync(&mut self) -> Result<(), DeviceError> {
        self.fail_once(2, self.calls.sync_error)
    }

    fn commanded_torques_nm(&self) -> [f64; JOINTS] {
        self.torques_nm
    }
}

#[cfg(test)]
mod tests {
    use tau_device::{LoopbackDevice, LoopbackParams};

    use super::*;

    /// A device whose calls fail on demand.
    #[derive(Default)]
    struct Flaky {
        enabled: bool,
        fail_enable: bool,
        fail_write: bool,
        fail_read: bool,
    }

    impl Device for Flaky {
        fn enable(&mut self) -> Result<(), DeviceError> {
            if self.fail_enable {
                return Err(DeviceError::Timeout);
            }
            self.enabled = true;
            Ok(())
        }
        fn disable(&mut self) -> Result<(), DeviceError> {
            self.enabled = false;
            Ok(())
        }
        fn is_enabled(&self) -> bool {
            self.enabled
        }
        fn read(&mut self, out: &mut EncoderSample) -> Result<ReadStatus, DeviceError> {
            if self.fail_read {
                return Err(DeviceError::BusOff);
            }
            out.t_ns = 77;
            Ok(ReadStatus::Fresh)
        }
        fn write_torques(&mut self, _: &[f64; JOINTS]) -> Result<(), DeviceError> {
            if self.fail_write { Err(DeviceError::WriteFailed) } else { Ok(()) }
        }
        fn sync(&mut self) -> Result<(), DeviceError> {
            Ok(())
        }
        fn commanded_torques_nm(&self) -> [f64; JOINTS] {
            [0.0; JOINTS]
        }
    }

    #[test]
    fn a_cycle_s_calls_are_captured_and_replayed_alike() {
        let mut live = RecordingDevice::new(Flaky { fail_enable: true, fail_write: true, ..Flaky::default() });
        let mut s = EncoderSample::default();
        let mut seen = Vec::new();
        seen.push(format!("{:?}", live.read(&mut s)));
        seen.push(format!("{}", live.is_enabled()));
        seen.push(format!("{:?}", live.enable()));
        live.inner.fail_enable = false;
        seen.push(format!("{:?}", live.enable()));
        seen.push(format!("{}", live.is_enabled()));
        seen.push(format!("{:?}", live.write_torques(&[0.0; JOINTS])));
        seen.push(format!("{:?}", live.sync()));
        let mut frame = Frame::default();
        live.fill(&mut frame);
        assert_eq!(frame.sample_t_ns, 77);
        assert_eq!(
            frame.calls,
            DeviceCalls {
                enable_error: DeviceError::Timeout.code(),
                write_error: DeviceError::WriteFailed.code(),
                sync_error: 0,
                enabled_calls: 2,
                enabled_answers: 0b10,
            }
        );
        let back = Frame::decode(&frame.encode(), 0, 0).unwrap();
        let mut replay = ReplayDevice::new();
        replay.play(&back);
        let mut s2 = EncoderSample::default();
        let replayed = [
            format!("{:?}", replay.read(&mut s2)),
            format!("{}", replay.is_enabled()),
            format!("{:?}", replay.enable()),
            format!("{:?}", replay.enable()),
            format!("{}", replay.is_enabled()),
            format!("{:?}", replay.write_torques(&[0.0; JOINTS])),
            format!("{:?}", replay.sync()),
        ];
        assert_eq!(seen, replayed);
        assert_eq!(s2.t_ns, 77);

        // The next cycle starts clean: a read error, nothing else failing.
        live.inner.fail_read = true;
        assert_eq!(live.read(&mut s), Err(DeviceError::BusOff));
        live.fill(&mut frame);
        assert_eq!((frame.read, frame.calls), (ReadOutcome::Error(DeviceError::BusOff.code()), DeviceCalls::default()));
        replay.play(&frame);
        assert_eq!(replay.read(&mut s2), Err(DeviceError::BusOff));
        assert_eq!(replay.write_torques(&[0.0; JOINTS]), Ok(()));
    }

    #[test]
    fn recording_does_not_change_the_device_s_answers() {
        let mut plain = LoopbackDevice::new(LoopbackParams::default());
        let mut wrapped = RecordingDevice::new(LoopbackDevice::new(LoopbackParams::default()));
        let (mut a, mut b) = (EncoderSample::default(), EncoderSample::default());
        for k in 0..50 {
            let t = [0.01 * f64::from(k); JOINTS];
            assert_eq!(plain.read(&mut a), wrapped.read(&mut b));
            assert_eq!(a, b);
            if k == 3 {
                assert_eq!(plain.enable(), wrapped.enable());
            }
            assert_eq!(plain.is_enabled(), wrapped.is_enabled());
            assert_eq!(plain.write_torques(&t), wrapped.write_torques(&t));
            assert_eq!(plain.sync(), wrapped.sync());
            assert_eq!(plain.commanded_torques_nm(), wrapped.commanded_torques_nm());
        }
    }
}
