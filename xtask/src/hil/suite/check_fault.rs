//! The host's checks of the fault tests (`fault-*`): the fault detected within its bound of cycles and the
//! torques zeroed after it, or the loop holding through a fault it must tolerate (flood, stuck counts).
//!
//! Not here: which faults there are (`table`), the watchdog and random flood (`check_watchdog`).

use std::path::Path;

use tau_protocol::CanSettings;

use super::candump::{Log, frozen_runs, torques_after_fault};
use super::outputs::{exit_code, read, report_value, taud_summary};
use super::table::{Expect, FaultTest, STALE_CYCLES_MAX};

/// What a fault run ended in: (mode, cause, first fault cycle), from `tau-hil-driver`'s report or `taud`'s
/// summary (its first fault transition; "running" without one).
fn fault_outcome(dir: &Path, taud: bool) -> Result<(String, String, u64), String> {
    if !taud {
        let report = read(&dir.join("report.txt"))?;
        let value = |k: &str| report_value(&report, k).unwrap_or("?").to_owned();
        let cycle = report_value(&report, "fault_cycle").and_then(|v| v.parse().ok()).unwrap_or(0);
        return Ok((value("mode"), value("fault_cause"), cycle));
    }
    let rc = exit_code(dir)?;
    if rc != 0 {
        return Err(format!("taud exited with {rc}"));
    }
    let (_, transitions) = taud_summary(dir)?;
    Ok(match transitions.iter().find(|(_, m)| m.starts_with("fault")) {
        Some((c, m)) => {
            let cause = m.strip_prefix("fault (").and_then(|x| x.strip_suffix(')')).unwrap_or(m);
            ("fault".into(), cause.to_owned(), *c)
        }
        None => ("running".into(), "-".into(), 0),
    })
}

pub(super) fn check_fault(dir: &Path, test: &FaultTest, settings: &CanSettings) -> Result<String, String> {
    let (mode, cause, fault_cycle) = fault_outcome(dir, test.taud)?;
    let (mode, cause, expect, fault, start) = (mode.as_str(), cause.as_str(), test.expect, test.spec(), test.start());
    let log = Log::parse(&read(&dir.join("candump.log"))?);
    let plan = &settings.plan;
    match expect {
        Expect::Holds => {
            if mode != "running" {
                return Err(format!("{fault}: the loop faulted ({cause}) at cycle {fault_cycle}"));
            }
            if test.kind == "stuck" {
                // The driver's own count of its fresh samples when it reports one (lossless), else candump's.
                let (inside, outside) = read(&dir.join("report.txt"))
                    .ok()
                    .and_then(|r| report_value(&r, "frozen_runs").map(str::to_owned))
                    .and_then(|v| {
                        let (a, b) = v.split_once(',')?;
                        Some((a.parse::<usize>().ok()?, b.parse::<usize>().ok()?))
                    })
                    .unwrap_or_else(|| frozen_runs(&log, plan));
                // 49 for the 50 frozen answers; up to a few fewer when candump dropped the first or last of them.
                if !(40..=50).contains(&inside) || outside > 10 {
                    return Err(format!(
                        "{fault}: the longest run of frozen encoder counts is {inside} answers, the next {outside} \
                         (expected 40..=50 for the 50-cycle fault and ≤ 10 otherwise: the drifting device moves)"
                    ));
                }
                return Ok(format!(
                    "{fault}: counts frozen for {inside} answers while the counter advanced (next longest run {outside}); \
                     loop holds (no detector sees a frozen encoder, by design of the loop's checks)"
                ));
            }
            let junk = log.frames.iter().filter(|f| f.id == u32::from(tau_simdev_flood_id())).count();
            if junk < 1000 {
                return Err(format!("{fault}: only {junk} flood frames in the log"));
            }
            Ok(format!("{fault}: {junk} junk frames on the bus, loop holds{}", if test.taud { " (taud)" } else { "" }))
        }
        Expect::Fault(word) => {
            if mode != "fault" || !cause.contains(word) {
                return Err(format!("{fault}: expected a fault ({word}), got mode {mode}, cause {cause}"));
            }
            // The last answer before the fault window is read in cycle `start`; the stale detector fires
            // `stale_cycles_max` + 1 cycles later; a jumped sample is read in the cycle after its SYNC.
            let latest = match word {
                "stale" => start + STALE_CYCLES_MAX + 1,
                _ => start + 1,
            };
            if fault_cycle < start || fault_cycle > latest {
                return Err(format!("{fault}: fault at cycle {fault_cycle}, expected in {start}..={latest}"));
            }
            let after = torques_after_fault(&log, plan)?;
            Ok(format!(
                "{fault}: {} Fault ({cause}) at cycle {fault_cycle} (bound {latest}); then zero torques, {after} SYNCs \
                 without torque frames",
                if test.taud { "taud:" } else { "driver:" }
            ))
        }
    }
}

fn tau_simdev_flood_id() -> u16 {
    0x7FF
}
