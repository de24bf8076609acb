//! The host's check of `taud-stale`: `taud` itself at a 10 ms period, the drives silent from the first SYNC, faults
//! stale within its bound and puts only zero torques on the bus, then none.
//!
//! Not here: the stale faults injected while `taud` holds (`check_fault`).

use std::path::Path;

use tau_protocol::{CanSettings, Message};

use super::candump::{Log, torques_after_fault, torques_of};
use super::outputs::{read, taud_summary};
use super::table::{STALE_CYCLES_MAX, TAUD_GUEST_PERIOD_S, TAUD_RUN_S};

/// `taud` itself over vcan with the drives silent from the first SYNC: Fault (stale encoder) within
/// `safety.stale_cycles_max` + 1 cycles; on the bus only zero torques (sent while enabled before the fault), then
/// none, and the SYNCs going on.
pub(super) fn check_taud_stale(dir: &Path, settings: &CanSettings) -> Result<String, String> {
    let (v, transitions) = taud_summary(dir)?;
    let Some((cycle, mode)) = transitions.iter().find(|(_, m)| m.starts_with("fault")) else {
        return Err(format!("taud never faulted with the drives silent: {transitions:?}"));
    };
    let bound = STALE_CYCLES_MAX + 1;
    if !mode.contains("stale") || *cycle > bound {
        return Err(format!("`{mode}` at cycle {cycle}; expected a stale-encoder fault by cycle {bound}"));
    }
    let dump = Log::parse(&read(&dir.join("candump.log"))?);
    let plan = &settings.plan;
    let mut torque_frames = 0;
    for f in &dump.frames {
        if let Ok(Message::Torque(fields)) = plan.decode(f.id, f.extended, f.fd, &f.data) {
            torque_frames += 1;
            let mut t = [0.0; 6];
            torques_of(plan, &fields, &mut t);
            if t.iter().any(|x| *x != 0.0) {
                return Err(format!("a torque frame with {t:?} N·m on the bus"));
            }
        }
    }
    let syncs = torques_after_fault(&dump, plan)?;
    Ok(format!(
        "{mode} at cycle {cycle} (bound {bound}); {torque_frames} torque frames on the bus, all zero, then {syncs} \
         SYNCs and none; {} cycles in {TAUD_RUN_S} s at a {} ms period, {} overruns",
        v["cycles"],
        TAUD_GUEST_PERIOD_S * 1e3,
        v["overruns"],
    ))
}
