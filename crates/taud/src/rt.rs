//! The real-time thread: memory locked (`mlockall(MCL_CURRENT | MCL_FUTURE)`, done for the whole process
//! before the thread exists, and only with an unlimited `RLIMIT_MEMLOCK` or CAP_IPC_LOCK), a thread spawned with `SCHED_FIFO` at the configured priority (thread-priority's
//! `ThreadBuilder`), termination signals blocked in it, optionally pinned to one CPU, its stack pre-faulted.
//! What could not be had is collected into one [`RtReport`]; the caller logs it once, and [`start`] either
//! refuses (`rt.required = true`) or lets the thread run degraded.
//!
//! [`check_cpu`] says, before anything starts, whether a CPU to pin to (`--cpu`, `rt.cpu`) is one of this
//! machine's online CPUs.
//!
//! This module never logs: the real-time thread must not, and the report is the caller's to print.
//!
//! Not here: the loop itself (`tau_loop::Driver`), the libc calls (`sys.rs`), host set-up (docs/realtime.md).

use std::fmt;
use std::sync::mpsc;
use std::thread::JoinHandle;

use thread_priority::{RealtimeThreadSchedulePolicy, ThreadBuilder, ThreadPriority, ThreadSchedulePolicy};

use crate::sys;
use tau_config::RtSettings;

/// The thread's name (as in `ps -L`, `top -H`).
pub const THREAD_NAME: &str = "taud-rt";

/// What the real-time set-up achieved, item by item (`Err` holds a human reason).
#[derive(Clone, Debug, PartialEq)]
pub struct RtReport {
    /// `mlockall`.
    pub memory_locked: Result<(), String>,
    /// `SCHED_FIFO` at the configured priority.
    pub fifo: Result<(), String>,
    /// CPU pinning, if configured.
    pub affinity: Option<Result<(), String>>,
    /// Signal mask of the thread.
    pub signals_blocked: Result<(), String>,
    /// The configured priority.
    pub priority: u8,
    /// The CPU the thread ran on after set-up.
    pub cpu: Option<usize>,
}

impl RtReport {
    /// Every item was achieved.
    pub fn complete(&self) -> bool {
        self.memory_locked.is_ok()
            && self.fifo.is_ok()
            && self.affinity.as_ref().is_none_or(Result::is_ok)
            && self.signals_blocked.is_ok()
    }

    /// The failed items, joined.
    pub fn problems(&self) -> String {
        let mut p = Vec::new();
        if let Err(e) = &self.memory_locked {
            p.push(format!("memory not locked: {e}"));
        }
        if let Err(e) = &self.fifo {
            p.push(format!("SCHED_FIFO {} not permitted: {e}", self.priority));
        }
        if let Some(Err(e)) = &self.affinity {
            p.push(format!("CPU affinity not set: {e}"));
        }
        if let Err(e) = &self.signals_blocked {
            p.push(format!("signals not blocked: {e}"));
        }
        p.join("; ")
    }
}

impl fmt::Display for RtReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.complete() {
            write!(f, "SCHED_FIFO priority {}, memory locked", self.priority)?;
            if let Some(cpu) = self.cpu {
                write!(f, ", on CPU {cpu}")?;
            }
            if self.affinity.is_some() {
                f.write_str(" (pinned)")?;
            }
            Ok(())
        } else {
            f.write_str(&self.problems())
        }
    }
}

/// The set-up fell short and `rt.required = true`: the thread was not started.
#[derive(Debug, thiserror::Error)]
#[error("real-time set-up refused (rt.required = true): {}", .report.problems())]
pub struct RtRefused {
    /// What was and was not achieved.
    pub report: RtReport,
}

/// Why the thread could not even be spawned.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    /// Set-up incomplete and required.
    #[error(transparent)]
    Refused(#[from] RtRefused),
    /// The OS refused the thread.
    #[error("cannot spawn the real-time thread: {0}")]
    Spawn(std::io::Error),
}

/// A running real-time thread.
pub struct RtThread<T> {
    /// What the set-up achieved (log it once).
    pub report: RtReport,
    handle: JoinHandle<Option<T>>,
}

impl<T> RtThread<T> {
    /// Whether the body has returned.
    pub fn is_finished(&self) -> bool {
        self.handle.is_finished()
    }

    /// Waits for the body's result; `Err` if it panicked.
    pub fn join(self) -> Result<T, String> {
        match self.handle.join() {
            Ok(Some(t)) => Ok(t),
            Ok(None) => Err("the real-time thread was not started".into()),
            Err(_) => Err("the real-time thread panicked".into()),
        }
    }
}

fn describe_memlock(e: sys::Errno) -> String {
    let limit = match sys::memlock_limit() {
        Some((None, _)) => "unlimited".to_string(),
        Some((Some(soft), _)) => format!("{} KiB", soft / 1024),
        None => "unknown".to_string(),
    };
    format!("{} (RLIMIT_MEMLOCK {limit}; needs CAP_IPC_LOCK or LimitMEMLOCK=infinity)", sys::errno_name(e))
}

fn describe_fifo(e: &thread_priority::Error) -> String {
    let limit = match sys::rtprio_limit() {
        Some((Some(soft), _)) => format!("RLIMIT_RTPRIO {soft}"),
        Some((None, _)) => "RLIMIT_RTPRIO unlimited".to_string(),
        None => "RLIMIT_RTPRIO unknown".to_string(),
    };
    let e = match e {
        thread_priority::Error::OS(errno) => sys::errno_name(*errno),
        other => format!("{other:?}"),
    };
    format!("{e} ({limit}; needs CAP_SYS_NICE or LimitRTPRIO=)")
}

/// CAP_IPC_LOCK's bit in the capability sets.
const CAP_IPC_LOCK: u32 = 14;

/// Whether the effective capability set (from `/proc/self/status`) holds capability `bit`.
fn has_capability(bit: u32) -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let hex = s.lines().find_map(|l| l.strip_prefix("CapEff:"))?.trim().to_string();
            u64::from_str_radix(&hex, 16).ok()
        })
        .is_some_and(|caps| caps & (1 << bit) != 0)
}

/// Locks all memory, but only where that cannot starve the process later: `MCL_FUTURE` under a finite
/// `RLIMIT_MEMLOCK` without CAP_IPC_LOCK makes every later mapping (thread stacks, heap growth, shared memory)
/// fail once the limit is reached, so then memory stays unlocked and the report says why.
fn lock_memory() -> Result<(), String> {
    let limit = sys::memlock_limit();
    if let Some((Some(soft), _)) = limit
        && !has_capability(CAP_IPC_LOCK)
    {
        return Err(format!(
            "not attempted: RLIMIT_MEMLOCK is {} KiB without CAP_IPC_LOCK, and locking all future mappings under a \
             finite limit would make later allocations fail (needs LimitMEMLOCK=infinity or CAP_IPC_LOCK)",
            soft / 1024
        ));
    }
    sys::mlockall().map_err(describe_memlock)
}

/// Touches `bytes` of stack so its pages are mapped (and locked) before the first cycle.
#[inline(never)]
fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    let mut chunk = [0u8; CHUNK];
    std::hint::black_box(&mut chunk);
    if bytes > CHUNK {
        prefault_stack(bytes - CHUNK);
    }
    std::hint::black_box(&chunk);
}

/// Where Linux lists the online CPUs (`0-3,6`).
const ONLINE_CPUS: &str = "/sys/devices/system/cpu/online";

/// Parses a kernel CPU list (`0-3,6,8-9`) into inclusive ranges; `None` if it is not one.
fn parse_cpu_list(text: &str) -> Option<Vec<(usize, usize)>> {
    text.trim()
        .split(',')
        .map(|part| match part.split_once('-') {
            Some((a, b)) => Some((a.parse().ok()?, b.parse().ok()?)),
            None => part.parse().ok().map(|c| (c, c)),
        })
        .collect()
}

/// Whether `cpu` is one of `online` (the ranges of [`parse_cpu_list`]); `Err` names the CPUs there are.
fn cpu_among(cpu: usize, online: &[(usize, usize)]) -> Result<(), String> {
    if online.iter().any(|&(a, b)| (a..=b).contains(&cpu)) {
        return Ok(());
    }
    let list: Vec<String> =
        online.iter().map(|&(a, b)| if a == b { a.to_string() } else { format!("{a}..={b}") }).collect();
    Err(format!("cpu {cpu}: this machine has CPUs {}; pin to one of them or not at all", list.join(", ")))
}

/// Whether the loop thread can be pinned to `cpu`: it must be online (`/sys/devices/system/cpu/online`). Not
/// the process's affinity mask nor `available_parallelism`: under `isolcpus=` the isolated CPU, the one meant
/// for the loop, is outside the default mask. `Ok` when the list cannot be read (the pinning then reports).
pub fn check_cpu(cpu: usize) -> Result<(), String> {
    match std::fs::read_to_string(ONLINE_CPUS).ok().as_deref().and_then(parse_cpu_list) {
        Some(online) => cpu_among(cpu, &online),
        None => Ok(()),
    }
}

/// Locks memory, spawns the real-time thread and runs `body` on it once its set-up is complete — or, when the
/// set-up fell short, runs it degraded (`rt.required = false`) or refuses (`rt.required = true`).
/// Returns after the set-up, with the report and the running thread.
pub fn start<T, B>(rt: &RtSettings, body: B) -> Result<RtThread<T>, RtError>
where
    T: Send + 'static,
    B: FnOnce() -> T + Send + 'static,
{
    let memory_locked = lock_memory();
    let (report_tx, report_rx) = mpsc::sync_channel::<RtReport>(1);
    let (go_tx, go_rx) = mpsc::sync_channel::<bool>(1);
    let priority = rt.priority;
    let cpu = rt.cpu;
    let prefault_bytes = rt.prefault_stack_bytes;
    let value = thread_priority::ThreadPriorityValue::try_from(priority)
        .map_err(|e| RtError::Spawn(std::io::Error::new(std::io::ErrorKind::InvalidInput, e)))?;
    let handle = ThreadBuilder::default()
        .name(THREAD_NAME)
        .stack_size(rt.stack_bytes)
        .policy(ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo))
        .priority(ThreadPriority::Crossplatform(value))
        .spawn(move |fifo: Result<(), thread_priority::Error>| {
            let signals_blocked = sys::block_termination_signals().map_err(sys::errno_name);
            let affinity = cpu.map(|c| sys::pin_current_thread(c).map_err(sys::errno_name));
            prefault_stack(prefault_bytes);
            let report = RtReport {
                memory_locked,
                fifo: fifo.map_err(|e| describe_fifo(&e)),
                affinity,
                signals_blocked,
                priority,
                cpu: sys::current_cpu(),
            };
            let _ = report_tx.send(report);
            if go_rx.recv() == Ok(true) { Some(body()) } else { None }
        })
        .map_err(RtError::Spawn)?;
    let report = report_rx
        .recv()
        .map_err(|_| RtError::Spawn(std::io::Error::other("the real-time thread ended during set-up")))?;
    if !report.complete() && rt.required {
        let _ = go_tx.send(false);
        let _ = handle.join();
        return Err(RtRefused { report }.into());
    }
    let _ = go_tx.send(true);
    Ok(RtThread { report, handle })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_and_name_the_cpus_there_are() {
        assert_eq!(parse_cpu_list("0-3,6,8-9\n"), Some(vec![(0, 3), (6, 6), (8, 9)]));
        assert_eq!(parse_cpu_list("0\n"), Some(vec![(0, 0)]));
        assert_eq!(parse_cpu_list("x"), None);
        let online = parse_cpu_list("0-3,6").unwrap();
        assert!(cpu_among(6, &online).is_ok() && cpu_among(2, &online).is_ok());
        assert_eq!(
            cpu_among(9999, &online).unwrap_err(),
            "cpu 9999: this machine has CPUs 0..=3, 6; pin to one of them or not at all"
        );
        // This machine: CPU 0 is always online.
        assert!(check_cpu(0).is_ok());
    }
}
