//! [`SimDrive`]: the six simulated drives as a frame-level state machine with the time passed in, so that tests
//! drive it without a bus or a clock.
//!
//! - A SYNC is answered at once with the encoder frames of the plant's current (quantized) angles, carrying the
//!   SYNC's counter.
//! - A torque frame is applied on receipt (zero-order hold until the next one) when its counter is the last
//!   SYNC's or the next; others are counted as stale and ignored.
//! - The watchdog: no torque frame for `watchdog_s` → zero torque (like a CiA 402 drive's heartbeat consumer),
//!   until the next torque frame.
//! - [`SimDrive::tick`] advances the plant by one period under the held torque; with
//!   [`SimDrive::held_until_torque`] (the `tau-simdev` binary) not before the first non-zero torque: until then
//!   the simulated user holds the tool still where it started, as `tau_sim::SimDevice` does (docs/realtime.md,
//!   "The simulated device before it is armed").
//! - The faults of [`crate::fault`] change what is sent.
//!
//! Not here: the socket and the real-time pacing (`bin/tau-simdev.rs`).

use std::collections::VecDeque;

use nalgebra::Vector6;
use tau_can::RxData;
use tau_protocol::{AXES, CounterStep, Frame, Message, Plan, classify};
use tau_sim::Plant;

use crate::fault::{Fault, FaultKind};

/// Identifier of the flood's junk frames (the lowest priority, so a real bus still carries the cycle).
pub const FLOOD_ID: u16 = 0x7FF;
/// Most answers a delay fault holds back.
const DELAYED_MAX: usize = 4096;

/// Something the operator should see.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DriveEvent {
    /// The watchdog zeroed the torque.
    WatchdogTripped {
        /// Time since the last torque frame (s).
        since_torque_s: f64,
        /// The torques held until then (N·m).
        held_nm: [f64; AXES],
    },
    /// A torque frame arrived after a trip: the drives follow commands again.
    WatchdogReleased,
    /// The plant left the region its model covers; the encoders keep their last reading.
    PlantStopped,
}

/// Counters, for the run's summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DriveStats {
    /// SYNCs received.
    pub syncs: u64,
    /// SYNCs answered (encoder frame sets sent or scheduled).
    pub answers: u64,
    /// Torque frames applied.
    pub torque_frames: u64,
    /// Torque frames ignored for their counter.
    pub stale_torque_frames: u64,
    /// Frames that were not for the drives (unknown ids, wrong lengths, other encoder frames).
    pub other_frames: u64,
    /// Watchdog trips.
    pub watchdog_trips: u64,
    /// Periods simulated.
    pub ticks: u64,
}

/// The simulated drives.
pub struct SimDrive {
    plan: Plan,
    plant: Plant,
    watchdog_s: f64,
    faults: Vec<Fault>,
    held_nm: [f64; AXES],
    last_torque_s: Option<f64>,
    tripped: bool,
    last_sync: Option<u8>,
    stuck_q: Option<[f64; AXES]>,
    last_q: [f64; AXES],
    previous: [Frame; 6],
    has_previous: bool,
    delayed: VecDeque<(f64, Frame)>,
    plant_stopped: bool,
    stats: DriveStats,
    scratch: [Frame; 6],
    held_by_user: bool,
}

impl SimDrive {
    /// Drives on `plan` around `plant`, with the watchdog and the faults to inject.
    pub fn new(plan: Plan, plant: Plant, watchdog_s: f64, faults: Vec<Fault>) -> SimDrive {
        let last_q = plant.encoders().map(|q| std::array::from_fn(|j| q[j])).unwrap_or([0.0; AXES]);
        SimDrive {
            plan,
            plant,
            watchdog_s,
            faults,
            held_nm: [0.0; AXES],
            last_torque_s: None,
            tripped: false,
            last_sync: None,
            stuck_q: None,
            last_q,
            previous: [Frame::empty(0, 0, false); 6],
            has_previous: false,
            delayed: VecDeque::with_capacity(64),
            plant_stopped: false,
            stats: DriveStats::default(),
            scratch: [Frame::empty(0, 0, false); 6],
            held_by_user: false,
        }
    }

    /// The simulated user holds the tool still until the first non-zero torque arrives: the plant does not move
    /// and its clock stands, the answers carry the unchanged angles (so the daemon's stillness check passes and
    /// `auto_arm` can arm), as with the in-process `tau_sim::SimDevice`.
    pub fn held_until_torque(mut self) -> SimDrive {
        self.held_by_user = true;
        self
    }

    /// Counters so far.
    pub fn stats(&self) -> DriveStats {
        self.stats
    }

    /// The torques the drives apply now (N·m).
    pub fn held_nm(&self) -> [f64; AXES] {
        self.held_nm
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    fn active(&self, cycle: u64, pred: impl Fn(&FaultKind) -> bool) -> Option<FaultKind> {
        self.faults.iter().find(|f| f.active(cycle) && pred(&f.kind)).map(|f| f.kind)
    }

    /// Whether the drives send nothing at all now.
    pub fn silent(&self) -> bool {
        self.active(self.stats.syncs, |k| matches!(k, FaultKind::Silent)).is_some()
    }

    /// Handles one received frame at `now_s`; frames to send go to `out`.
    pub fn on_frame(&mut self, now_s: f64, rx: &RxData, out: &mut Vec<Frame>) -> Option<DriveEvent> {
        match self.plan.decode(rx.id, rx.extended, rx.fd, rx.data()) {
            Ok(Message::Sync { counter }) => {
                self.stats.syncs += 1;
                self.last_sync = Some(counter);
                self.answer(now_s, counter, out);
                None
            }
            Ok(Message::Torque(f)) => {
                let fresh = match self.last_sync {
                    None => true,
                    Some(s) => {
                        matches!(
                            classify(s, f.counter, f.counter_bits),
                            CounterStep::Expected | CounterStep::Ahead { ahead: 1 }
                        )
                    }
                };
                if !fresh {
                    self.stats.stale_torque_frames += 1;
                    return None;
                }
                self.stats.torque_frames += 1;
                for j in 0..AXES {
                    if f.axis_mask & (1 << j) != 0 {
                        self.held_nm[j] = self.plan.axes()[j].units_to_nm(f.raw[j]);
                    }
                }
                self.last_torque_s = Some(now_s);
                if std::mem::take(&mut self.tripped) { Some(DriveEvent::WatchdogReleased) } else { None }
            }
            Ok(Message::Encoder(_)) | Err(_) => {
                self.stats.other_frames += 1;
                None
            }
        }
    }

    fn current_q(&mut self, cycle: u64) -> [f64; AXES] {
        if let Ok(q) = self.plant.encoders() {
            self.last_q = std::array::from_fn(|j| q[j]);
        }
        let mut q = if self.active(cycle, |k| matches!(k, FaultKind::Stuck)).is_some() {
            *self.stuck_q.get_or_insert(self.last_q)
        } else {
            self.stuck_q = None;
            self.last_q
        };
        if let Some(FaultKind::Jump { counts }) = self.active(cycle, |k| matches!(k, FaultKind::Jump { .. })) {
            let a = &self.plan.axes()[0];
            q[0] += a.counts_to_rad(a.offset_counts + counts) - a.counts_to_rad(a.offset_counts);
        }
        q
    }

    fn answer(&mut self, now_s: f64, counter: u8, out: &mut Vec<Frame>) {
        let cycle = self.stats.syncs;
        if self.active(cycle, |k| matches!(k, FaultKind::Silent | FaultKind::Drop)).is_some() {
            return;
        }
        let q = self.current_q(cycle);
        let frames = self.plan.encoder_frames().len();
        self.plan.encode_encoders(&q, counter, &mut self.scratch);
        let repeat = self.active(cycle, |k| matches!(k, FaultKind::Repeat)).is_some() && self.has_previous;
        let answer = if repeat { self.previous } else { self.scratch };
        if !repeat {
            self.previous = self.scratch;
            self.has_previous = true;
        }
        self.stats.answers += 1;
        match self.active(cycle, |k| matches!(k, FaultKind::Delay { .. })) {
            Some(FaultKind::Delay { delay_s }) => {
                for f in &answer[..frames] {
                    if self.delayed.len() < DELAYED_MAX {
                        self.delayed.push_back((now_s + delay_s, *f));
                    }
                }
            }
            _ => out.extend_from_slice(&answer[..frames]),
        }
        if let Some(FaultKind::Flood { frames }) = self.active(cycle, |k| matches!(k, FaultKind::Flood { .. })) {
            for i in 0..frames {
                let mut f = Frame::empty(FLOOD_ID, 8, false);
                f.bytes[..4].copy_from_slice(&i.to_le_bytes());
                out.push(f);
            }
        }
    }

    /// Moves delayed answers that are due by `now_s` to `out`.
    pub fn release_delayed(&mut self, now_s: f64, out: &mut Vec<Frame>) {
        while let Some(&(due, f)) = self.delayed.front() {
            if due > now_s {
                break;
            }
            self.delayed.pop_front();
            out.push(f);
        }
    }

    /// One period at `now_s`: the watchdog, then the plant under the held torques.
    pub fn tick(&mut self, now_s: f64) -> Option<DriveEvent> {
        let watchdog = self.watchdog(now_s);
        let plant = self.advance();
        watchdog.or(plant)
    }

    /// The watchdog alone: zero torque when the last torque frame is older than the watchdog time.
    pub fn watchdog(&mut self, now_s: f64) -> Option<DriveEvent> {
        let mut event = None;
        if let Some(t) = self.last_torque_s
            && !self.tripped
            && now_s - t > self.watchdog_s
        {
            event = Some(DriveEvent::WatchdogTripped { since_torque_s: now_s - t, held_nm: self.held_nm });
            self.held_nm = [0.0; AXES];
            self.tripped = true;
            self.stats.watchdog_trips += 1;
        }
        event
    }

    /// The plant alone: one period under the held torques.
    pub fn advance(&mut self) -> Option<DriveEvent> {
        let mut event = None;
        if self.held_by_user {
            if self.held_nm.iter().all(|t| *t == 0.0) {
                return None;
            }
            self.held_by_user = false;
        }
        if !self.plant_stopped {
            self.stats.ticks += 1;
            if self.plant.advance(&Vector6::from_column_slice(&self.held_nm)).is_err() {
                self.plant_stopped = true;
                event = event.or(Some(DriveEvent::PlantStopped));
            }
        }
        event
    }
}
