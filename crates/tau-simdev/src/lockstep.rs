//! Serving the bus in lockstep (`tau-simdev --lockstep`, for an emulated machine whose CPU runs the plant slower
//! than real time): every SYNC advances the plant by exactly one period, and its answer goes on the bus *before*
//! that period is integrated, so that the daemon's next read finds it however long the integration takes (in a
//! TCG guest, tens of milliseconds). A burst of SYNCs (the daemon ran ahead) is taken in order: one answer and
//! one period each, torque frames applied between them as they came.
//!
//! [`flush`] sends what is due, [`lockstep_frame`] handles one received frame, [`StepTimes`] keeps the wall time
//! of the plant's periods for the operator.
//!
//! Not here: the drives' frame logic ([`crate::SimDrive`]), the socket and the real-time mode (the binary).

use std::time::Instant;

use tau_can::{CanBus, RxData};
use tau_protocol::Frame;

use crate::{DriveEvent, SimDrive};

/// Frames sent and sends refused.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SendCounts {
    /// Frames the bus took.
    pub sent: u64,
    /// Sends that failed (buffer full, interface down).
    pub failures: u64,
}

/// Sends every frame of `out` in order and empties it.
pub fn flush<B: CanBus>(bus: &mut B, out: &mut Vec<Frame>, counts: &mut SendCounts) {
    for f in out.drain(..) {
        match bus.send(&f) {
            Ok(()) => counts.sent += 1,
            Err(_) => counts.failures += 1,
        }
    }
}

/// One received frame in lockstep, at `now_s`: the drives handle it; if it was a SYNC, its answer (and anything
/// else due in `out`) goes on `bus`, then the plant takes one period. Returns the drives' event, if any, and the
/// wall time of the plant's period (s) if one ran.
pub fn lockstep_frame<B: CanBus>(
    drive: &mut SimDrive,
    bus: &mut B,
    rx: &RxData,
    out: &mut Vec<Frame>,
    now_s: f64,
    counts: &mut SendCounts,
) -> (Option<DriveEvent>, Option<f64>) {
    let syncs = drive.stats().syncs;
    let event = drive.on_frame(now_s, rx, out);
    if drive.stats().syncs == syncs {
        return (event, None);
    }
    flush(bus, out, counts);
    let started = Instant::now();
    let plant = drive.advance();
    (event.or(plant), Some(started.elapsed().as_secs_f64()))
}

/// Wall time of the plant's periods (s), for the summary.
#[derive(Clone, Debug, Default)]
pub struct StepTimes {
    times_s: Vec<f64>,
}

/// [`StepTimes`] summarised.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepSummary {
    /// Periods timed.
    pub count: usize,
    /// Mean (s).
    pub mean_s: f64,
    /// 99th percentile (s).
    pub p99_s: f64,
    /// Longest (s).
    pub max_s: f64,
}

impl StepTimes {
    /// Records one period's wall time (s).
    pub fn record(&mut self, s: f64) {
        self.times_s.push(s);
    }

    /// Periods recorded.
    pub fn len(&self) -> usize {
        self.times_s.len()
    }

    /// Whether none was recorded.
    pub fn is_empty(&self) -> bool {
        self.times_s.is_empty()
    }

    /// Mean, p99 and maximum so far (zeros when empty).
    pub fn summary(&self) -> StepSummary {
        if self.times_s.is_empty() {
            return StepSummary::default();
        }
        let mut sorted = self.times_s.clone();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        let p99 = sorted[((n as f64 * 0.99).ceil() as usize).clamp(1, n) - 1];
        StepSummary { count: n, mean_s: sorted.iter().sum::<f64>() / n as f64, p99_s: p99, max_s: sorted[n - 1] }
    }
}

impl std::fmt::Display for StepSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "steps={} step_ms_mean={:.3} step_ms_p99={:.3} step_ms_max={:.3}",
            self.count,
            self.mean_s * 1e3,
            self.p99_s * 1e3,
            self.max_s * 1e3
        )
    }
}
