//! The host's checks of the driver tests without faults: `conformance-classic`/`-fd` (the `Device` conformance
//! suite's verdict) and `loop-classic`/`-fd` (a clean hold, and the bus load in the candump log equal to the
//! plan's computed one).
//!
//! Not here: the fault tests (`check_fault`), running them (`guest/tests.sh`).

use std::path::Path;

use tau_protocol::CanSettings;

use super::candump::{Log, bus_load_from_log};
use super::outputs::{exit_code, read, report_value};

pub(super) fn check_conformance(dir: &Path) -> Result<String, String> {
    let log = read(&dir.join("driver.log"))?;
    let checks = log.lines().filter(|l| l.starts_with("conformance: ")).count();
    match exit_code(dir)? {
        0 if log.contains("conformance OK") => Ok(format!("{checks} checks passed over vcan0")),
        rc => Err(format!("exit {rc}: {}", log.lines().rev().take(4).collect::<Vec<_>>().join(" | "))),
    }
}

pub(super) fn check_loop(dir: &Path, settings: &CanSettings) -> Result<String, String> {
    let report = read(&dir.join("report.txt"))?;
    if report_value(&report, "mode") != Some("running") {
        return Err(format!("the clean run faulted: {}", report_value(&report, "fault_cause").unwrap_or("?")));
    }
    let log = Log::parse(&read(&dir.join("candump.log"))?);
    let load = bus_load_from_log(&log, &settings.plan)?;
    let computed = settings.plan.bus_load();
    if load.frames_per_cycle_mode != computed.frames_per_cycle() {
        return Err(format!(
            "{} frames per cycle on the bus, the plan has {}",
            load.frames_per_cycle_mode,
            computed.frames_per_cycle()
        ));
    }
    if (load.worst_case_cycle_s - computed.cycle_time_s).abs() > 1e-9 {
        return Err(format!(
            "worst-case {:.1} µs per cycle from the log, the plan computed {:.1} µs",
            load.worst_case_cycle_s * 1e6,
            computed.cycle_time_s * 1e6
        ));
    }
    Ok(format!(
        "{} cycles logged, {} frames/cycle ({} of {} cycles), worst case {:.1} µs/cycle = {:.1} % (budget {:.0} %), \
         logged rate {:.0} cycles/s",
        load.cycles,
        load.frames_per_cycle_mode,
        load.cycles_at_mode,
        load.cycles,
        load.worst_case_cycle_s * 1e6,
        computed.fraction() * 100.0,
        settings.bus_load_budget * 100.0,
        load.cycles_per_s
    ))
}
