//! Faults survive restarts: the latched fault (cause, cycle, time) is kept in a small JSON file in the runtime
//! directory (`runtime_dir.rs`), `fault-<ipc instance>.json`, written by the supervisor thread when it sees the
//! loop go to `Fault` in the telemetry and removed when it sees the clear (`Fault → Init`, usually `Fault → Ready`
//! in one cycle). A daemon that starts
//! and finds the file starts its loop latched in that fault (`tau_loop::LoopCore::start_faulted`): zero torque,
//! device disabled, until an explicit clear (the IPC `clear-fault` command) with a still device. A stop while
//! faulted keeps the file, so a restart (by systemd or by hand) never clears a fault.
//!
//! The file is for people too: `text` says what happened and how to clear it. A file that cannot be read as a
//! fault is an error at start (the daemon refuses to run rather than guess that nothing was latched). Writing
//! never takes the loop down: a failure is logged (error) and the fault stays latched in the running loop.
//!
//! Not here: where the runtime directory is (`runtime_dir.rs`), when the supervisor calls this (`supervisor.rs`).

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use tau_loop::{FaultCause, Mode};

/// The file's format version.
pub const VERSION: u32 = 1;

/// How a latched fault is cleared (in the file, the journal and `STATUS=`).
pub const HOW_TO_CLEAR: &str = "hold the tool still and send clear-fault (tau-monitor key c, or the IPC command)";

/// One latched fault, as kept in the file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatchedFault {
    /// [`VERSION`].
    pub version: u32,
    /// The cause as text (`FaultCause`'s display).
    pub cause: String,
    /// The cause's telemetry code (`FaultCause::code`: 1..=11).
    pub cause_code: u8,
    /// Its detail (joint, device error code, cycle-function code).
    pub cause_detail: u8,
    /// The loop cycle in which the supervisor saw it latch (of the run that latched it).
    pub cycle: u64,
    /// When the supervisor saw it (UTC, RFC 3339, seconds).
    pub time_utc: String,
    /// The same instant, seconds since the Unix epoch.
    pub unix_time_s: u64,
    /// The process that latched it.
    pub pid: u32,
    /// One line for people: what, when, how to clear.
    pub text: String,
}

impl LatchedFault {
    /// A fault latched now at `cycle`.
    pub fn now(cause: FaultCause, cycle: u64) -> LatchedFault {
        let unix_time_s = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
        let time_utc = rfc3339(unix_time_s);
        let (cause_code, cause_detail) = cause.code();
        LatchedFault {
            version: VERSION,
            cause: cause.to_string(),
            cause_code,
            cause_detail,
            cycle,
            text: format!(
                "fault ({cause}) latched at cycle {cycle}, {time_utc}: torque off, device disabled until cleared; \
                 {HOW_TO_CLEAR}"
            ),
            time_utc,
            unix_time_s,
            pid: std::process::id(),
        }
    }

    /// The cause, decoded.
    pub fn fault_cause(&self) -> Option<FaultCause> {
        FaultCause::from_code(self.cause_code, self.cause_detail)
    }
}

/// `YYYY-MM-DDTHH:MM:SSZ` of seconds since the Unix epoch (the civil-from-days algorithm).
fn rfc3339(unix_s: u64) -> String {
    let (days, secs) = ((unix_s / 86_400) as i64, unix_s % 86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", secs / 3600, secs / 60 % 60, secs % 60)
}

/// The fault file of the daemon of IPC instance `instance`: `<runtime dir>/fault-<instance>.json`.
pub fn file_for(instance: &str) -> Result<PathBuf, String> {
    Ok(crate::runtime_dir::runtime_dir()?.join(format!("fault-{instance}.json")))
}

/// Reads the fault file: `None` if there is none.
pub fn load(path: &Path) -> Result<Option<LatchedFault>, String> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("fault file {}: cannot read it: {e}", path.display())),
    };
    let damaged = |why: String| {
        format!(
            "fault file {}: {why}; it records a fault latched by an earlier run, so taud does not start as if \
             there were none: check the device, then remove the file by hand to clear the fault",
            path.display()
        )
    };
    let f: LatchedFault = serde_json::from_str(&text).map_err(|e| damaged(format!("not a fault record ({e})")))?;
    if f.version != VERSION {
        return Err(damaged(format!("version {} (this taud reads {VERSION})", f.version)));
    }
    if f.fault_cause().is_none() {
        return Err(damaged(format!("cause code {} / {} is not a fault cause", f.cause_code, f.cause_detail)));
    }
    Ok(Some(f))
}

/// Writes the fault file (a temporary file renamed over it, mode 0600, so a crash leaves the old or the new).
pub fn save(path: &Path, f: &LatchedFault) -> Result<(), String> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(f).map_err(|e| e.to_string())? + "\n";
    let written = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&tmp)
        .and_then(|mut file| file.write_all(text.as_bytes()).and_then(|()| file.sync_all()))
        .and_then(|()| std::fs::rename(&tmp, path));
    written.map_err(|e| format!("fault file {}: cannot write it: {e}", path.display()))
}

/// Removes the fault file (none is fine).
pub fn remove(path: &Path) -> Result<(), String> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(format!("fault file {}: cannot remove it: {e}", path.display())),
    }
}

/// The supervisor's side: keeps the file in step with the mode changes it sees, and knows the latched fault for
/// `STATUS=`.
#[derive(Clone, Debug, Default)]
pub struct Keeper {
    file: Option<PathBuf>,
    current: Option<LatchedFault>,
    restored: bool,
}

impl Keeper {
    /// Keeps faults in `file` (`None`: not kept, e.g. in-process tests); `restored` is the fault read at start,
    /// which the loop starts latched in.
    pub fn new(file: Option<PathBuf>, restored: Option<LatchedFault>) -> Keeper {
        Keeper { file, restored: restored.is_some(), current: restored }
    }

    /// The fault latched now (`None` outside a fault), and whether it was kept from an earlier run.
    pub fn current(&self) -> Option<(&LatchedFault, bool)> {
        self.current.as_ref().map(|f| (f, self.restored))
    }

    /// A mode change seen at `cycle`. Returns whether it was the restored fault coming up (logged here, once,
    /// instead of as a plain transition).
    pub fn transition(&mut self, cycle: u64, from: Option<Mode>, to: Mode) -> bool {
        match to {
            Mode::Fault(cause) => {
                if self.restored
                    && from.is_none()
                    && self.current.as_ref().and_then(LatchedFault::fault_cause) == Some(cause)
                {
                    let f = self.current.as_ref().map(|f| f.text.clone()).unwrap_or_default();
                    let file = self.file.as_ref().map_or(String::new(), |p| format!(" (kept in {})", p.display()));
                    tracing::error!("cycle {cycle}: starting latched, from an earlier run{file}: {f}");
                    return true;
                }
                let f = LatchedFault::now(cause, cycle);
                if let Some(path) = &self.file {
                    match save(path, &f) {
                        Ok(()) => {
                            tracing::info!("fault kept in {} until cleared: a restart comes up in it", path.display())
                        }
                        Err(e) => tracing::error!("{e}: the loop keeps the fault latched, but a restart would not"),
                    }
                }
                (self.current, self.restored) = (Some(f), false);
            }
            // The clear: `Fault → Init`, and in the same cycle on to `Ready` when the device is ready.
            Mode::Init | Mode::Ready | Mode::Free | Mode::Contact if matches!(from, Some(Mode::Fault(_))) => {
                if let Some(path) = &self.file {
                    match remove(path) {
                        Ok(()) => tracing::info!("fault cleared: {} removed", path.display()),
                        Err(e) => tracing::error!("{e}: remove it by hand, or a restart comes up in the old fault"),
                    }
                }
                (self.current, self.restored) = (None, false);
            }
            _ => {}
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_utc_rfc3339() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        assert_eq!(rfc3339(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(rfc3339(1_797_523_199), "2026-12-17T15:59:59Z");
    }

    #[test]
    fn a_fault_is_kept_read_back_and_removed_by_the_clear() {
        let dir = std::env::temp_dir().join(format!("taud-fault-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("fault-x.json");
        let _ = std::fs::remove_file(&path);
        assert_eq!(load(&path).unwrap(), None);
        let mut k = Keeper::new(Some(path.clone()), None);
        assert!(!k.transition(3, Some(Mode::Free), Mode::Fault(FaultCause::JointVelocity { joint: 5 })));
        let kept = load(&path).unwrap().expect("kept");
        assert_eq!((kept.fault_cause(), kept.cycle), (Some(FaultCause::JointVelocity { joint: 5 }), 3));
        assert!(kept.text.contains("fault (joint 6 too fast) latched at cycle 3") && kept.text.contains("clear-fault"));
        // A stop keeps it; a restart restores it and does not rewrite it; the clear removes it.
        k.transition(9, Some(kept.fault_cause().map(Mode::Fault).unwrap()), Mode::SafeStop);
        assert!(path.exists());
        let mut k = Keeper::new(Some(path.clone()), load(&path).unwrap());
        assert!(k.transition(1, None, Mode::Fault(FaultCause::JointVelocity { joint: 5 })));
        assert_eq!(k.current().map(|(f, restored)| (f.cycle, restored)), Some((3, true)));
        k.transition(700, Some(Mode::Fault(FaultCause::JointVelocity { joint: 5 })), Mode::Ready);
        assert!(!path.exists() && k.current().is_none());
        // A damaged file is an error naming the file and the way out.
        std::fs::write(&path, "{ \"version\": 1 ").unwrap();
        let e = load(&path).unwrap_err();
        assert!(e.contains("fault-x.json: not a fault record") && e.contains("remove the file by hand"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
