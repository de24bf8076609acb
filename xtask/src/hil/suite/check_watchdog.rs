//! The host's checks of the tests that abuse the bus around `taud`: `watchdog` (the daemon SIGKILLed with torque
//! on, the drives zero it within their watchdog) and `random-flood` (`cangen` random frames, the daemon holds).
//!
//! Not here: the drives' own fault injection (`check_fault`).

use std::path::Path;

use tau_protocol::CanSettings;

use super::candump::{Log, bus_torque_max, last_torque_set};
use super::outputs::{exit_code, read, taud_summary};
use super::table::{GUEST_WATCHDOG_S, TAUD_WALL_DILATION};

/// Slack on the watchdog in the guest: the drives check it between plant periods, and one period of the plant
/// takes up to about 20 ms of the emulated CPU (s). On time-true hardware the bound is one tick (`SimDrive` tests).
const WATCHDOG_SLACK_S: f64 = 0.025;
/// Random frames the log must show of the 2 × [`RANDOM_FLOOD_FRAMES`](super::table::RANDOM_FLOOD_FRAMES) sent (candump in the guest may lose some).
const RANDOM_FLOOD_LOGGED_MIN: usize = 1000;

pub(super) fn check_watchdog(dir: &Path, settings: &CanSettings) -> Result<String, String> {
    let sim = read(&dir.join("simdev.log"))?;
    let trips: Vec<&str> = sim.lines().filter(|l| l.contains("event=watchdog ")).collect();
    let line = *trips.last().ok_or("the drives never tripped their watchdog")?;
    if trips.len() > 1 {
        return Err(format!("{} watchdog trips: it also tripped while taud ran ({})", trips.len(), trips[0]));
    }
    let field = |key: &str| -> Option<f64> {
        line.split_whitespace().find_map(|w| w.strip_prefix(key)?.strip_prefix('=')?.parse().ok())
    };
    let since_ms = field("since_torque_ms").ok_or("no since_torque_ms")?;
    let held = field("held_nm_max").ok_or("no held_nm_max")?;
    let limit_ms = (GUEST_WATCHDOG_S + WATCHDOG_SLACK_S) * 1e3;
    if held <= 0.0 {
        return Err(format!("the drives held no torque when the watchdog tripped ({line})"));
    }
    if since_ms > limit_ms {
        return Err(format!("tripped {since_ms:.1} ms after the last torque frame, limit {limit_ms:.1} ms"));
    }
    let log = Log::parse(&read(&dir.join("candump.log"))?);
    let last = last_torque_set(&log, &settings.plan).ok_or("no torque frames in the log")?;
    if last.iter().all(|t| *t == 0.0) {
        return Err("the killed daemon's last torques were zero: nothing to test".into());
    }
    Ok(format!(
        "taud SIGKILLed with {held:.3} N·m on (last torques on the bus non-zero); the drives zeroed it \
         {since_ms:.1} ms after the last torque frame (guest watchdog {:.0} ms + {:.0} ms slack)",
        GUEST_WATCHDOG_S * 1e3,
        WATCHDOG_SLACK_S * 1e3
    ))
}

/// `taud` over vcan while `cangen` floods the bus: it holds Free (no fault, no other mode until the SIGTERM at the
/// end, exit 0), every torque on the bus within the limits, the random frames in the log.
pub(super) fn check_random_flood(dir: &Path, config: &Path) -> Result<String, String> {
    let rc = exit_code(dir)?;
    let (v, transitions) = taud_summary(dir)?;
    let modes: Vec<&str> = transitions.iter().map(|(_, m)| m.as_str()).collect();
    if modes != ["init", "ready", "free", "safe-stop"] || rc != 0 {
        return Err(format!("the loop did not hold Free through the flood: transitions {modes:?}, exit {rc}"));
    }
    let settings = tau_config::can::load_can(config).map_err(|e| e.to_string())?;
    let limits = tau_config::Config::load(config).map_err(|e| e.to_string())?.torque_nm_max;
    let log = Log::parse(&read(&dir.join("candump.log"))?);
    let foreign = log.frames.iter().filter(|f| f.extended || f.fd).count();
    if foreign < RANDOM_FLOOD_LOGGED_MIN {
        return Err(format!("only {foreign} random frames in the log (at least {RANDOM_FLOOD_LOGGED_MIN})"));
    }
    let (wire_max, torque_frames) = bus_torque_max(&log, &settings.plan);
    if wire_max.iter().zip(&limits).any(|(m, l)| m > l) {
        return Err(format!("torques on the bus {wire_max:?} N·m above the limits {limits:?}"));
    }
    let counters = read(&dir.join("taud.log"))?
        .lines()
        .rev()
        .find_map(|l| l.split_once("CAN device counters: ").map(|x| x.1.to_owned()))
        .unwrap_or_default();
    Ok(format!(
        "{foreign} random frames; taud held Free for {} cycles (time dilation {TAUD_WALL_DILATION}), {} overruns; \
         {torque_frames} torque frames, largest {:.3} N·m; {counters}",
        v["cycles"],
        v["overruns"],
        wire_max.iter().fold(0.0f64, |a, b| a.max(*b))
    ))
}
