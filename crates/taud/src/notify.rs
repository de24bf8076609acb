//! systemd integration with sd-notify: `READY=1` once the loop runs, `STATUS=` with mode and rate,
//! `WATCHDOG=1` while the loop's heartbeat advances (in a fault too: the loop is alive and the torque is off, and
//! a restart would not clear the fault, `fault.rs`), `STOPPING=1` on the way out.
//! Each notification builds a string and opens a socket, so this is called from the supervisor thread only.
//! Without `NOTIFY_SOCKET` (not started by systemd) every call is a silent no-op.
//!
//! Not here: when to call these (`supervisor.rs`).

use std::time::Duration;

use sd_notify::NotifyState;
use tau_loop::{LinkSnapshot, Mode};

use crate::fault::LatchedFault;

/// Decides whether to feed the watchdog: only if the cycle counter advanced since the last decision and the
/// loop has published a mode. A stuck loop therefore lets systemd's watchdog expire (and `Restart=on-failure`
/// start the daemon again, latched in the fault it had); a loop in `Fault` is alive, safe and fed.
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
        advanced && snap.mode.is_some()
    }
}

/// How often to feed the watchdog: a quarter of `WatchdogSec=` (from `WATCHDOG_USEC`), or `None` if it is off.
/// systemd asks for `WatchdogSec/2` or faster; a quarter keeps the supervisor's 10 ms polling and a busy host's
/// scheduling delays well inside that.
pub fn watchdog_interval() -> Option<Duration> {
    sd_notify::watchdog_enabled().map(|d| d / 4)
}

/// The `STATUS=` text: mode, rate, cycles, overruns; in a fault also where it latched (`latched`: the fault and
/// whether it was kept from an earlier run) and how to clear it.
pub fn status_text(snap: &LinkSnapshot, rate_hz: f64, latched: Option<(&LatchedFault, bool)>) -> String {
    let mode = snap.mode.map_or_else(|| "starting".to_string(), |m| m.to_string());
    let fault = match (snap.mode, latched) {
        (Some(Mode::Fault(_)), Some((f, earlier))) => format!(
            " latched at cycle {}{} ({}), torque off; to clear: {}",
            f.cycle,
            if earlier { " of an earlier run" } else { "" },
            f.time_utc,
            crate::fault::HOW_TO_CLEAR
        ),
        _ => String::new(),
    };
    format!("{mode}{fault}, {rate_hz:.1} Hz, cycle {}, {} overruns", snap.cycle, snap.overruns)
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
    fn the_watchdog_is_fed_while_the_loop_advances_in_a_fault_too_and_not_when_it_is_stuck() {
        let mut g = WatchdogGate::new();
        for (s, expected) in [
            (snap(0, None), false),
            (snap(5, Some(Mode::Init)), true),
            (snap(5, Some(Mode::Free)), false), // stuck
            (snap(900, Some(Mode::Free)), true),
            (snap(1900, Some(Mode::Contact)), true),
            (snap(2900, Some(Mode::Fault(FaultCause::StaleEncoder))), true),
            (snap(2900, Some(Mode::Fault(FaultCause::StaleEncoder))), false), // stuck in a fault
            (snap(3900, Some(Mode::Ready)), true),
            (snap(4900, Some(Mode::SafeStop)), true),
        ] {
            assert_eq!(g.should_feed(&s), expected, "{s:?}");
        }
    }

    #[test]
    fn status_names_mode_and_rate() {
        assert_eq!(status_text(&snap(12, Some(Mode::Free)), 999.96, None), "free, 1000.0 Hz, cycle 12, 0 overruns");
        assert_eq!(
            status_text(&snap(1, Some(Mode::Fault(FaultCause::Overruns))), 0.0, None),
            "fault (repeated deadline overruns), 0.0 Hz, cycle 1, 0 overruns"
        );
        let mut f = LatchedFault::now(FaultCause::Overruns, 106);
        f.time_utc = "2026-12-17T16:00:00Z".into();
        assert_eq!(
            status_text(&snap(900, Some(Mode::Fault(FaultCause::Overruns))), 1000.0, Some((&f, true))),
            format!(
                "fault (repeated deadline overruns) latched at cycle 106 of an earlier run (2026-12-17T16:00:00Z), \
                 torque off; to clear: {}, 1000.0 Hz, cycle 900, 0 overruns",
                crate::fault::HOW_TO_CLEAR
            )
        );
        assert_eq!(status_text(&snap(0, None), 0.0, None), "starting, 0.0 Hz, cycle 0, 0 overruns");
    }
}
