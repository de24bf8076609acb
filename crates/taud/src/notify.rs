//! systemd integration with sd-notify: `READY=1` once the loop runs, `STATUS=` with mode and rate,
//! `WATCHDOG=1` only while the loop's heartbeat advances and it is not in a fault, `STOPPING=1` on the way out.
//! Each notification builds a string and opens a socket, so this is called from the supervisor thread only.
//! Without `NOTIFY_SOCKET` (not started by systemd) every call is a silent no-op.
//!
//! Not here: when to call these (`supervisor.rs`).

use std::time::Duration;

use sd_notify::NotifyState;
use tau_loop::{LinkSnapshot, Mode};

/// Decides whether to feed the watchdog: only if the cycle counter advanced since the last decision and the
/// loop is running and not faulted. A stuck loop or a latched fault therefore lets systemd's watchdog expire.
#[derive(Clone, Debug, Default)]
pub struct WatchdogGate {
    last_cycle: u64,
}

impl WatchdogGate {
    /// No heartbeat seen yet.
    pub fn new() -> WatchdogGate {
        WatchdogGate::default()
    }

    /// Whether to send `WATCHDOG=1` now.
    pub fn should_feed(&mut self, snap: &LinkSnapshot) -> bool {
        let advanced = snap.cycle > self.last_cycle;
        self.last_cycle = snap.cycle;
        advanced && matches!(snap.mode, Some(m) if !matches!(m, Mode::Fault(_)))
    }
}

/// How often to feed the watchdog: half of `WatchdogSec=` (from `WATCHDOG_USEC`), or `None` if it is off.
pub fn watchdog_interval() -> Option<Duration> {
    sd_notify::watchdog_enabled().map(|d| d / 2)
}

/// The `STATUS=` text: mode, rate, cycles, overruns.
pub fn status_text(snap: &LinkSnapshot, rate_hz: f64) -> String {
    let mode = snap.mode.map_or_else(|| "starting".to_string(), |m| m.to_string());
    format!("{mode}, {rate_hz:.1} Hz, cycle {}, {} overruns", snap.cycle, snap.overruns)
}

fn send(states: &[NotifyState<'_>]) {
    if let Err(e) = sd_notify::notify(states) {
        tracing::warn!("sd_notify failed: {e}");
    }
}

/// `READY=1` with a status.
pub fn ready(status: &str) {
    send(&[NotifyState::Ready, NotifyState::Status(status)]);
}

/// `STATUS=…`.
pub fn status(status: &str) {
    send(&[NotifyState::Status(status)]);
}

/// `WATCHDOG=1`.
pub fn watchdog() {
    send(&[NotifyState::Watchdog]);
}

/// `STOPPING=1` with a status.
pub fn stopping(status: &str) {
    send(&[NotifyState::Stopping, NotifyState::Status(status)]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use tau_loop::FaultCause;

    fn snap(cycle: u64, mode: Option<Mode>) -> LinkSnapshot {
        LinkSnapshot { cycle, mode, overruns: 0, zeroed: false }
    }

    #[test]
    fn the_watchdog_is_fed_only_while_the_loop_advances_outside_a_fault() {
        let mut g = WatchdogGate::new();
        for (s, expected) in [
            (snap(0, None), false),
            (snap(5, Some(Mode::Init)), true),
            (snap(5, Some(Mode::Free)), false), // stuck
            (snap(900, Some(Mode::Free)), true),
            (snap(1900, Some(Mode::Contact)), true),
            (snap(2900, Some(Mode::Fault(FaultCause::StaleEncoder))), false),
            (snap(3900, Some(Mode::Ready)), true),
            (snap(4900, Some(Mode::SafeStop)), true),
        ] {
            assert_eq!(g.should_feed(&s), expected, "{s:?}");
        }
    }

    #[test]
    fn status_names_mode_and_rate() {
        assert_eq!(status_text(&snap(12, Some(Mode::Free)), 999.96), "free, 1000.0 Hz, cycle 12, 0 overruns");
        assert_eq!(
            status_text(&snap(1, Some(Mode::Fault(FaultCause::Overruns))), 0.0),
            "fault (repeated deadline overruns), 0.0 Hz, cycle 1, 0 overruns"
        );
        assert_eq!(status_text(&snap(0, None), 0.0), "starting, 0.0 Hz, cycle 0, 0 overruns");
    }
}
