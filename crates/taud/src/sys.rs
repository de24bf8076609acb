//! Thin wrappers over the system calls the real-time setup and the clock need (`mlockall`, `clock_gettime`,
//! `clock_nanosleep`, `pthread_sigmask`, `sched_setaffinity`, `sched_getcpu`, `getrlimit`), each returning a
//! plain `Result` with the errno. They call [`nix`]'s safe API, so there is no `unsafe` here.
//!
//! `nix`, not `rustix`: rustix has no safe `pthread_sigmask` (only the unsafe kernel-sigset call of
//! `rustix::runtime`, meant for writing a libc), and nix 0.32 is in the build already (`ctrlc` uses it), so it
//! adds no crate. One quirk of nix 0.32 kept in mind: its `pthread_sigmask` takes a failure for success (the
//! call returns the error number, nix looks for −1); the only failure, `EINVAL` for a bad `how`, cannot happen
//! with `SIG_BLOCK`.
//!
//! Not here: policy (what to do when a call fails: `rt.rs`), time arithmetic (`clock.rs`).

use nix::sched::{CpuSet, sched_getcpu, sched_setaffinity};
use nix::sys::mman::{MlockAllFlags, mlockall as nix_mlockall};
use nix::sys::resource::{RLIM_INFINITY, Resource, getrlimit, rlim_t};
use nix::sys::signal::{SigSet, Signal};
use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};
use nix::unistd::Pid;

/// An errno value.
pub type Errno = i32;

fn raw(e: nix::errno::Errno) -> Errno {
    e as Errno
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`: lock every present and future page of the process in RAM.
pub fn mlockall() -> Result<(), Errno> {
    nix_mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE).map_err(raw)
}

/// `CLOCK_MONOTONIC` now, in ns since an arbitrary start.
pub fn monotonic_ns() -> u64 {
    // CLOCK_MONOTONIC exists on every Linux and the timespec is nix's own: the call cannot fail.
    let ts = clock_gettime(ClockId::CLOCK_MONOTONIC).expect("CLOCK_MONOTONIC is readable");
    ts.tv_sec() as u64 * 1_000_000_000 + ts.tv_nsec() as u64
}

/// Most `EINTR` retries of one sleep (signals are blocked on the real-time thread, so one is already rare).
const EINTR_RETRIES_MAX: u32 = 1000;

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` (`clock_nanosleep` with `TIMER_ABSTIME`), retrying `EINTR`.
/// Absolute, so a retry does not stretch the sleep.
pub fn sleep_until_ns(deadline_ns: u64) -> Result<(), Errno> {
    let ts = TimeSpec::new((deadline_ns / 1_000_000_000) as _, (deadline_ns % 1_000_000_000) as _);
    for _ in 0..EINTR_RETRIES_MAX {
        match clock_nanosleep(ClockId::CLOCK_MONOTONIC, ClockNanosleepFlags::TIMER_ABSTIME, &ts) {
            Ok(_) => return Ok(()),
            Err(nix::errno::Errno::EINTR) => continue,
            Err(e) => return Err(raw(e)),
        }
    }
    Err(raw(nix::errno::Errno::EINTR))
}

/// Blocks SIGINT, SIGTERM and SIGHUP for the calling thread, so they are delivered to other threads.
pub fn block_termination_signals() -> Result<(), Errno> {
    let mut set = SigSet::empty();
    for sig in [Signal::SIGINT, Signal::SIGTERM, Signal::SIGHUP] {
        set.add(sig);
    }
    set.thread_block().map_err(raw)
}

/// Pins the calling thread to one CPU.
pub fn pin_current_thread(cpu: usize) -> Result<(), Errno> {
    let mut set = CpuSet::new();
    set.set(cpu).map_err(raw)?; // EINVAL at or above CPU_SETSIZE
    sched_setaffinity(Pid::from_raw(0), &set).map_err(raw)
}

/// The CPU the calling thread runs on now.
pub fn current_cpu() -> Option<usize> {
    sched_getcpu().ok()
}

/// A resource limit (soft, hard); `None` means unlimited.
pub type Rlimit = (Option<u64>, Option<u64>);

fn rlimit(resource: Resource) -> Option<Rlimit> {
    let (soft, hard) = getrlimit(resource).ok()?;
    let v = |x: rlim_t| (x != RLIM_INFINITY).then_some(x);
    Some((v(soft), v(hard)))
}

/// `RLIMIT_MEMLOCK` in bytes.
pub fn memlock_limit() -> Option<Rlimit> {
    rlimit(Resource::RLIMIT_MEMLOCK)
}

/// `RLIMIT_RTPRIO`.
pub fn rtprio_limit() -> Option<Rlimit> {
    rlimit(Resource::RLIMIT_RTPRIO)
}

/// A human name for an errno.
pub fn errno_name(e: Errno) -> String {
    std::io::Error::from_raw_os_error(e).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_monotonic_clock_advances_and_sleeps_until_the_deadline() {
        let t0 = monotonic_ns();
        sleep_until_ns(t0 + 2_000_000).unwrap();
        let t1 = monotonic_ns();
        assert!(t1 >= t0 + 2_000_000, "woke {} ns early", t0 + 2_000_000 - t1);
        sleep_until_ns(t0).unwrap(); // in the past: returns at once
    }

    #[test]
    fn signal_mask_affinity_and_limits() {
        std::thread::spawn(|| {
            block_termination_signals().unwrap();
            let mask = SigSet::thread_get_mask().unwrap();
            assert!([Signal::SIGINT, Signal::SIGTERM, Signal::SIGHUP].iter().all(|&s| mask.contains(s)));
            pin_current_thread(0).unwrap();
            assert_eq!(current_cpu(), Some(0));
            assert_eq!(pin_current_thread(100_000), Err(nix::errno::Errno::EINVAL as Errno));
            assert_eq!(pin_current_thread(1024), Err(nix::errno::Errno::EINVAL as Errno), "CPU_SETSIZE");
        })
        .join()
        .unwrap();
        assert!(memlock_limit().is_some());
        assert!(rtprio_limit().is_some());
        assert_eq!(errno_name(nix::errno::Errno::EPERM as Errno), errno_name(1));
        assert!(!errno_name(1).is_empty());
    }
}
