//! The daemon's only `unsafe` code: thin wrappers over the libc calls the real-time setup and the clock need
//! (`mlockall`, `clock_gettime`, `clock_nanosleep`, `pthread_sigmask`, `sched_setaffinity`, `sched_getcpu`,
//! `getrlimit`). Each returns a plain `Result` with the errno; each `unsafe` block states why it is sound.
//!
//! Not here: policy (what to do when a call fails: `rt.rs`), time arithmetic (`clock.rs`).
#![allow(unsafe_code)]

use std::mem::MaybeUninit;

/// An errno value.
pub type Errno = i32;

fn last_errno() -> Errno {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`: lock every present and future page of the process in RAM.
pub fn mlockall() -> Result<(), Errno> {
    // SAFETY: mlockall takes flags only and touches no memory of ours.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 { Ok(()) } else { Err(last_errno()) }
}

/// `CLOCK_MONOTONIC` now, in ns since an arbitrary start.
pub fn monotonic_ns() -> u64 {
    let mut ts = MaybeUninit::<libc::timespec>::uninit();
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux, so the call cannot
    // fail and fully initialises `ts`.
    let ts = unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, ts.as_mut_ptr());
        ts.assume_init()
    };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Most `EINTR` retries of one sleep (signals are blocked on the real-time thread, so one is already rare).
const EINTR_RETRIES_MAX: u32 = 1000;

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` (`clock_nanosleep` with `TIMER_ABSTIME`), retrying `EINTR`.
/// Absolute, so a retry does not stretch the sleep.
pub fn sleep_until_ns(deadline_ns: u64) -> Result<(), Errno> {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    for _ in 0..EINTR_RETRIES_MAX {
        // SAFETY: `ts` is a valid timespec that outlives the call; the remainder pointer may be null with
        // TIMER_ABSTIME. clock_nanosleep returns the error number instead of setting errno.
        let rc =
            unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        match rc {
            0 => return Ok(()),
            libc::EINTR => continue,
            e => return Err(e),
        }
    }
    Err(libc::EINTR)
}

/// Blocks SIGINT, SIGTERM and SIGHUP for the calling thread, so they are delivered to other threads.
pub fn block_termination_signals() -> Result<(), Errno> {
    let mut set = MaybeUninit::<libc::sigset_t>::uninit();
    // SAFETY: sigemptyset initialises the set; sigaddset with valid signal numbers only modifies it;
    // pthread_sigmask reads it and may leave the old mask pointer null.
    let rc = unsafe {
        libc::sigemptyset(set.as_mut_ptr());
        let mut set = set.assume_init();
        for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
            libc::sigaddset(&mut set, sig);
        }
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut())
    };
    if rc == 0 { Ok(()) } else { Err(rc) }
}

/// Pins the calling thread to one CPU.
pub fn pin_current_thread(cpu: usize) -> Result<(), Errno> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(libc::EINVAL);
    }
    // SAFETY: an all-zero cpu_set_t is a valid empty set; CPU_SET is given an index below CPU_SETSIZE (checked
    // above); sched_setaffinity(0, …) acts on the calling thread and only reads the set.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 { Ok(()) } else { Err(last_errno()) }
}

/// The CPU the calling thread runs on now.
pub fn current_cpu() -> Option<usize> {
    // SAFETY: sched_getcpu takes no arguments.
    let cpu = unsafe { libc::sched_getcpu() };
    usize::try_from(cpu).ok()
}

/// A resource limit (soft, hard); `None` means unlimited.
pub type Rlimit = (Option<u64>, Option<u64>);

fn rlimit(resource: libc::__rlimit_resource_t) -> Option<Rlimit> {
    let mut r = MaybeUninit::<libc::rlimit>::uninit();
    // SAFETY: `r` is a valid, writable rlimit; on success getrlimit initialises it.
    let r = unsafe {
        if libc::getrlimit(resource, r.as_mut_ptr()) != 0 {
            return None;
        }
        r.assume_init()
    };
    let v = |x: libc::rlim_t| (x != libc::RLIM_INFINITY).then_some(x);
    Some((v(r.rlim_cur), v(r.rlim_max)))
}

/// `RLIMIT_MEMLOCK` in bytes.
pub fn memlock_limit() -> Option<Rlimit> {
    rlimit(libc::RLIMIT_MEMLOCK)
}

/// `RLIMIT_RTPRIO`.
pub fn rtprio_limit() -> Option<Rlimit> {
    rlimit(libc::RLIMIT_RTPRIO)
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
            pin_current_thread(0).unwrap();
            assert_eq!(current_cpu(), Some(0));
            assert_eq!(pin_current_thread(100_000), Err(libc::EINVAL));
        })
        .join()
        .unwrap();
        assert!(memlock_limit().is_some());
        assert!(rtprio_limit().is_some());
        assert!(!errno_name(libc::EPERM).is_empty());
    }
}
