//! The supervisor thread (non-real-time): drains the loop's [`Telemetry`]s from the SPSC ring, logs mode
//! changes as they happen, once per second the main job's line (info: mode, penetration, force, loop rate —
//! until a monitor attaches, this is how the user sees the haptic loop) and the loop's statistics (debug), tells systemd `READY=1` once the
//! loop runs, keeps `STATUS=` current (at once when a fault latches: its cause and cycle) and feeds the watchdog
//! through the [`WatchdogGate`] while the loop's heartbeat advances, in a fault too. It keeps the latched fault's
//! file in step with the mode changes (`fault::Keeper`: written when a fault latches, removed by the clear). It
//! stops when the loop has zeroed the torque and the ring is empty, and returns what it saw.
//!
//! Not here: the loop's own histograms (exact, returned by the loop thread), signals (`shutdown.rs`).

use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tau_loop::ring::Consumer;
use tau_loop::{Histogram, Link, Mode, Phase, Telemetry, Timing};

use crate::fault::Keeper;
use crate::notify::{self, WatchdogGate};

/// How the supervisor runs.
#[derive(Clone, Debug)]
pub struct SupervisorConfig {
    /// Sleep between ring drains.
    pub poll: Duration,
    /// Statistics period.
    pub stats_every: Duration,
    /// Watchdog feeding interval (`None`: systemd's watchdog is off).
    pub watchdog_every: Option<Duration>,
    /// Where the latched fault is kept across restarts (default: not kept).
    pub faults: Keeper,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig {
            poll: Duration::from_millis(10),
            stats_every: Duration::from_secs(1),
            watchdog_every: notify::watchdog_interval(),
            faults: Keeper::default(),
        }
    }
}

/// What the supervisor saw over the whole run.
#[derive(Debug)]
pub struct SupervisorReport {
    /// Records received.
    pub records: u64,
    /// Records the loop dropped because the ring was full.
    pub dropped: u64,
    /// Mode changes seen (cycle, new mode), in order.
    pub transitions: Vec<(u64, Mode)>,
    /// Watchdog notifications sent.
    pub watchdog_feeds: u64,
    /// Per-phase histograms of the telemetry received.
    pub timing: Timing,
    /// The loop's own computation per cycle (ns): the whole cycle less the device's write + sync (which, for
    /// the simulated device, integrates the plant).
    pub compute: Histogram,
    /// The last telemetry in which torque was applied (`Free`/`Contact`).
    pub last_applying: Option<Telemetry>,
    /// Mean penetration (m) and mean force magnitude (N) of the contact cycles of the last full second that
    /// had any; `None` if no second had contact.
    pub contact_window: Option<ContactWindow>,
    /// The largest |torque| written per joint over the whole run (N·m).
    pub torque_nm_abs_max: [f64; tau_device::JOINTS],
}

/// Penetration and force averaged over the contact cycles of one statistics window.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactWindow {
    /// Contact cycles in the window.
    pub cycles: u64,
    /// Mean penetration (m).
    pub penetration_m: f64,
    /// Mean magnitude of the rendered force (N).
    pub force_n: f64,
}

impl ContactWindow {
    fn add(&mut self, r: &Telemetry) {
        let f = r.force_n;
        self.cycles += 1;
        self.penetration_m += r.penetration_m;
        self.force_n += (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    }

    fn mean(&self) -> Option<ContactWindow> {
        (self.cycles > 0).then(|| ContactWindow {
            cycles: self.cycles,
            penetration_m: self.penetration_m / self.cycles as f64,
            force_n: self.force_n / self.cycles as f64,
        })
    }
}

/// Formats ns as µs with one decimal.
pub fn us(ns: u64) -> String {
    format!("{:.1} µs", ns as f64 / 1e3)
}

fn log_transition(cycle: u64, from: Option<Mode>, to: Mode) {
    let from = from.map_or("start".to_string(), |m| m.to_string());
    match to {
        Mode::Fault(_) => tracing::error!("cycle {cycle}: {from} → {to}: torque zero, device disabled"),
        Mode::Free | Mode::Contact if matches!(from.as_str(), "free" | "contact") => {
            tracing::debug!("cycle {cycle}: {from} → {to}")
        }
        _ => tracing::info!("cycle {cycle}: {from} → {to}"),
    }
}

/// Starts the supervisor thread.
pub fn spawn(
    mut rx: Consumer<Telemetry>,
    link: Arc<Link>,
    mut cfg: SupervisorConfig,
) -> std::io::Result<JoinHandle<SupervisorReport>> {
    std::thread::Builder::new().name("taud-supervisor".into()).spawn(move || {
        let mut report = SupervisorReport {
            records: 0,
            dropped: 0,
            transitions: Vec::new(),
            watchdog_feeds: 0,
            timing: Timing::new(),
            compute: Histogram::new(),
            last_applying: None,
            contact_window: None,
            torque_nm_abs_max: [0.0; tau_device::JOINTS],
        };
        let mut contact = ContactWindow::default();
        let mut window = Timing::new();
        let mut gate = WatchdogGate::new();
        let mut mode: Option<Mode> = None;
        let mut ready_sent = false;
        let (mut last_stats, mut last_feed) = (Instant::now(), Instant::now());
        let mut cycles_at_stats = 0;
        let mut overruns_at_stats = 0;
        let mut rate_hz = 0.0;
        let started = Instant::now();
        loop {
            std::thread::sleep(cfg.poll);
            let snap = link.snapshot();
            let mut latched = false;
            while let Some(r) = rx.pop() {
                report.records += 1;
                for (m, t) in report.torque_nm_abs_max.iter_mut().zip(r.torque_nm) {
                    *m = m.max(t.abs());
                }
                window.record_cycle(&r.phase_ns, r.cycle_fn_ran);
                let ns = |p: Phase| u64::from(r.phase_ns[p.index()]);
                report.compute.record(ns(Phase::Cycle).saturating_sub(ns(Phase::Write)));
                let m = Mode::from_codes(r.mode, (r.fault, r.fault_detail));
                if m.is_some_and(Mode::applies_torque) {
                    report.last_applying = Some(r);
                }
                if m == Some(Mode::Contact) {
                    contact.add(&r);
                }
                let m = Mode::from_codes(r.mode, (r.fault, r.fault_detail));
                if m.is_some() && m != mode {
                    if let Some(m) = m {
                        if !cfg.faults.transition(r.cycle, mode, m) {
                            log_transition(r.cycle, mode, m);
                        }
                        latched |= matches!(m, Mode::Fault(_));
                        report.transitions.push((r.cycle, m));
                    }
                    mode = m;
                }
            }
            if !ready_sent && snap.cycle > 0 {
                ready_sent = true;
                let status = notify::status_text(&snap, 0.0, cfg.faults.current());
                notify::ready(&status);
                tracing::info!("loop running: {status}");
            } else if latched {
                // Before the first per-second rate: the mean since the start.
                let rate = if rate_hz > 0.0 { rate_hz } else { snap.cycle as f64 / started.elapsed().as_secs_f64() };
                notify::status(&notify::status_text(&snap, rate, cfg.faults.current()));
            }
            if let Some(every) = cfg.watchdog_every
                && last_feed.elapsed() >= every
            {
                last_feed = Instant::now();
                if gate.should_feed(&snap) {
                    notify::watchdog();
                    report.watchdog_feeds += 1;
                }
            }
            let elapsed = last_stats.elapsed();
            if elapsed >= cfg.stats_every {
                rate_hz = (snap.cycle - cycles_at_stats) as f64 / elapsed.as_secs_f64();
                let (c, w) = (window.phase(Phase::Cycle).summary(), window.phase(Phase::Wakeup).summary());
                let seen = contact.mean();
                let (pen_mm, force_n) = seen.map_or_else(
                    || report.last_applying.map_or((0.0, 0.0), |r| (r.penetration_m * 1e3, 0.0)),
                    |c| (c.penetration_m * 1e3, c.force_n),
                );
                tracing::info!(
                    "{}: penetration {pen_mm:.4} mm, force {force_n:.2} N, {rate_hz:.1} Hz, contact {:.0} % of the second",
                    snap.mode.map_or("starting", Mode::name),
                    100.0 * contact.cycles as f64 / ((snap.cycle - cycles_at_stats).max(1)) as f64,
                );
                if seen.is_some() {
                    report.contact_window = seen;
                }
                contact = ContactWindow::default();
                tracing::debug!(
                    "loop: {rate_hz:.1} Hz, {}, cycle p50 {} p99 {} max {}, wake-up p50 {} p99 {} max {}, overruns {} (+{}), ring drops {}",
                    snap.mode.map_or("starting", Mode::name),
                    us(c.p50_ns), us(c.p99_ns), us(c.max_ns), us(w.p50_ns), us(w.p99_ns), us(w.max_ns),
                    snap.overruns, snap.overruns - overruns_at_stats, rx.dropped(),
                );
                notify::status(&notify::status_text(&snap, rate_hz, cfg.faults.current()));
                report.timing.merge(&window);
                window.clear();
                (last_stats, cycles_at_stats, overruns_at_stats) = (Instant::now(), snap.cycle, snap.overruns);
            }
            if snap.zeroed && rx.is_empty() {
                break;
            }
        }
        report.timing.merge(&window);
        report.dropped = rx.dropped();
        report
    })
}
