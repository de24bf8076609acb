//! [`CanDevice`]: the [`Device`] contract over any [`CanBus`], frame by frame.
//!
//! - `sync` sends the torque frames `write_torques` stored (only while enabled) and then the SYNC, both carrying
//!   the cycle's rolling counter; the drives apply the torques on receipt (not at the SYNC) and answer the SYNC
//!   with their encoder frames.
//! - `read` takes at most `frames_per_read_max` frames without blocking; encoder frames carrying the last
//!   SYNC's counter make up the sample, the rest is counted in [`CanStats`] and ignored: unknown ids, wrong
//!   lengths or formats, stale (earlier cycle), repeated, ahead. A kernel error frame that is fatal (bus-off,
//!   error-passive, lost frames, no acknowledgement) is returned as the [`DeviceError`].
//! - A send that fails (buffer full) is counted; more than `write_failures_max` consecutive cycles with a
//!   failed send is [`DeviceError::WriteFailed`].
//! - `disable` sends zero torques once (best effort) and stops sending torque frames: the drives' watchdog
//!   holds zero after that.
//!
//! No allocation and no unbounded loop after [`CanDevice::new`].
//!
//! Not here: sockets (`socket.rs`), frame layouts (`tau-protocol`).

use tau_device::{Device, DeviceError, EncoderSample, JOINTS, ReadStatus};
use tau_protocol::{AXES, Assembly, CanSettings, DecodeError, FRAMES_MAX, Frame, Message, Plan, SampleAssembler};

use crate::bus::{CanBus, Received, RxError, TxError};
use crate::error_frame::{ErrorFrameVerdict, classify_error_frame};

/// Counters of everything the device ignored or could not do; monotonic, for telemetry and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CanStats {
    /// Complete encoder samples assembled.
    pub samples: u64,
    /// SYNCs sent.
    pub syncs_sent: u64,
    /// Torque frames sent.
    pub torque_frames_sent: u64,
    /// Frames whose id is not in the plan (or extended, or remote).
    pub unknown_id: u64,
    /// Frames with a plan id but the wrong length or format (classic/FD).
    pub wrong_length: u64,
    /// Encoder frames of an earlier cycle.
    pub stale_frames: u64,
    /// Encoder frames that repeat one already taken this cycle.
    pub repeated_frames: u64,
    /// Encoder frames with a counter no SYNC asked for yet.
    pub ahead_frames: u64,
    /// SYNC or torque frames from someone else on the bus.
    pub foreign_frames: u64,
    /// Samples lost between two delivered ones (the counter advanced by more than one).
    pub skipped_samples: u64,
    /// Sends that failed.
    pub write_failures: u64,
    /// Reads that stopped at `frames_per_read_max` with frames possibly still waiting.
    pub read_bound_hits: u64,
    /// Kernel error frames received (fatal or not).
    pub error_frames: u64,
}

/// The TAU over CAN.
pub struct CanDevice<B: CanBus> {
    bus: B,
    plan: Plan,
    frames_per_read_max: u32,
    write_failures_max: u32,
    enabled: bool,
    command_nm: [f64; JOINTS],
    sync_counter: u8,
    syncs: u64,
    assembler: SampleAssembler,
    last_sample_sync: Option<u8>,
    sample_counter: u32,
    failed_write_cycles: u32,
    stats: CanStats,
    tx: [Frame; FRAMES_MAX],
}

impl<B: CanBus> CanDevice<B> {
    /// A disabled device on `bus` with the validated settings.
    pub fn new(bus: B, settings: &CanSettings) -> CanDevice<B> {
        let plan = settings.plan.clone();
        let full_mask =
            plan.encoder_frames().iter().fold(0u8, |m, l| m | l.axis_range().fold(0u8, |a, j| a | (1 << j)));
        CanDevice {
            bus,
            plan,
            frames_per_read_max: settings.frames_per_read_max,
            write_failures_max: settings.write_failures_max,
            enabled: false,
            command_nm: [0.0; JOINTS],
            sync_counter: 0,
            syncs: 0,
            assembler: SampleAssembler::new(full_mask),
            last_sample_sync: None,
            sample_counter: 0,
            failed_write_cycles: 0,
            stats: CanStats::default(),
            tx: [Frame::empty(0, 0, false); FRAMES_MAX],
        }
    }

    /// What was counted so far.
    pub fn stats(&self) -> CanStats {
        self.stats
    }

    /// The bus (tests inspect a [`crate::MemoryBus`] through it).
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.bus
    }

    /// The plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The counter of the last SYNC sent.
    pub fn sync_counter(&self) -> u8 {
        self.sync_counter
    }

    fn send(&mut self, frame: Frame) -> Result<(), TxError> {
        let r = self.bus.send(&frame);
        if r.is_err() {
            self.stats.write_failures += 1;
        }
        r
    }

    fn send_torques(&mut self, torques_nm: &[f64; JOINTS], counter: u8) -> Result<(), TxError> {
        self.plan.encode_torques(torques_nm, counter, &mut self.tx);
        let mut result = Ok(());
        for i in 0..self.plan.torque_frames().len() {
            match self.send(self.tx[i]) {
                Ok(()) => self.stats.torque_frames_sent += 1,
                Err(e) => result = result.and(Err(e)),
            }
        }
        result
    }

    fn take_sample(&mut self, out: &mut EncoderSample) {
        let sync = self.assembler.expected();
        let advance = match self.last_sample_sync {
            Some(previous) => u32::from(sync.wrapping_sub(previous)).max(1),
            None => 1,
        };
        self.stats.skipped_samples += u64::from(advance - 1);
        self.last_sample_sync = Some(sync);
        self.sample_counter = self.sample_counter.wrapping_add(advance);
        let raw = self.assembler.raw();
        let axes = self.plan.axes();
        for j in 0..AXES {
            out.q_rad[j] = axes[j].counts_to_rad(raw[j]);
        }
        out.counter = self.sample_counter;
        // The drives have no clock on the wire: the sample's time is its SYNC's, in periods.
        out.t_ns = (self.syncs as f64 * self.plan.spec().period_s * 1e9) as u64;
        self.stats.samples += 1;
    }
}

impl<B: CanBus> Device for CanDevice<B> {
    fn enable(&mut self) -> Result<(), DeviceError> {
        self.enabled = true;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), DeviceError> {
        let was_enabled = self.enabled;
        self.enabled = false;
        self.command_nm = [0.0; JOINTS];
        if was_enabled {
            // Best effort: the drives' watchdog zeroes the torque anyway once torque frames stop.
            let _ = self.send_torques(&[0.0; JOINTS], self.sync_counter);
        }
        Ok(())
    }

    fn is_enabled(&self) -> bool {
        self.enabled
    }

    fn read(&mut self, out: &mut EncoderSample) -> Result<ReadStatus, DeviceError> {
        let mut fresh = false;
        for taken in 0..self.frames_per_read_max {
            let received = match self.bus.try_recv() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(RxError::Down) => return Err(DeviceError::Disconnected),
                Err(RxError::Other(_)) => return Err(DeviceError::Protocol),
            };
            if taken + 1 == self.frames_per_read_max {
                self.stats.read_bound_hits += 1;
            }
            let data = match received {
                Received::Data(d) => d,
                Received::Remote { .. } => {
                    self.stats.unknown_id += 1;
                    continue;
                }
                Received::Error { class, data } => {
                    self.stats.error_frames += 1;
                    match classify_error_frame(class, &data) {
                        ErrorFrameVerdict::Fatal(e) => return Err(e),
                        ErrorFrameVerdict::Counted => continue,
                    }
                }
            };
            match self.plan.decode(data.id, data.extended, data.fd, data.data()) {
                Ok(Message::Encoder(fields)) => match self.assembler.accept(&fields) {
                    Assembly::Complete => {
                        self.take_sample(out);
                        fresh = true;
                    }
                    Assembly::Partial => {}
                    Assembly::Repeated => self.stats.repeated_frames += 1,
                    Assembly::Stale { .. } => self.stats.stale_frames += 1,
                    Assembly::Ahead { .. } => self.stats.ahead_frames += 1,
                },
                Ok(Message::Sync { .. } | Message::Torque(_)) => self.stats.foreign_frames += 1,
                Err(DecodeError::UnknownId { .. }) => self.stats.unknown_id += 1,
                Err(DecodeError::WrongLength { .. } | DecodeError::WrongFormat { .. }) => self.stats.wrong_length += 1,
            }
        }
        Ok(if fresh { ReadStatus::Fresh } else { ReadStatus::Stale })
    }

    fn write_torques(&mut self, torques_nm: &[f64; JOINTS]) -> Result<(), DeviceError> {
        if tau_device::check_torque_write(self.enabled, torques_nm)? {
            self.command_nm = *torques_nm;
        }
        Ok(())
    }

    fn sync(&mut self) -> Result<(), DeviceError> {
        let counter = self.sync_counter.wrapping_add(1);
        let mut failure = None;
        if self.enabled {
            let command = self.command_nm;
            if let Err(e) = self.send_torques(&command, counter) {
                failure = Some(e);
            }
        }
        let sync = self.plan.sync_frame(counter);
        match self.send(sync) {
            Ok(()) => self.stats.syncs_sent += 1,
            Err(e) => failure = failure.or(Some(e)),
        }
        // The cycle moves on whether or not the SYNC went out: a late answer to an unsent SYNC cannot exist.
        self.sync_counter = counter;
        self.syncs += 1;
        self.assembler.start(counter);
        match failure {
            None => {
                self.failed_write_cycles = 0;
                Ok(())
            }
            Some(TxError::Down) => Err(DeviceError::Disconnected),
            Some(_) => {
                self.failed_write_cycles += 1;
                if self.failed_write_cycles > self.write_failures_max { Err(DeviceError::WriteFailed) } else { Ok(()) }
            }
        }
    }

    fn commanded_torques_nm(&self) -> [f64; JOINTS] {
        if self.enabled { self.plan.wire_torques_nm(&self.command_nm) } else { [0.0; JOINTS] }
    }
}
