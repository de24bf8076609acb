//! [`MonotonicClock`]: the loop's clock on Linux — `clock_gettime(CLOCK_MONOTONIC)` to read it,
//! `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` to sleep to an absolute deadline (retrying `EINTR`).
//! Absolute deadlines mean the period does not drift with the time spent in the cycle or in wake-up latency.
//!
//! Not here: the deadline grid and overrun policy (`tau_loop::Scheduler`), the libc calls (`sys.rs`).

use crate::sys;

/// `CLOCK_MONOTONIC`, as a [`tau_loop::Clock`]. Zero-sized; reads and sleeps do not allocate.
#[derive(Clone, Copy, Debug, Default)]
pub struct MonotonicClock;

impl tau_loop::Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        sys::monotonic_ns()
    }

    /// A failure other than `EINTR` (only `EINVAL` for a malformed deadline, which the grid cannot produce)
    /// returns at once; the next cycle then counts as an overrun if it is late.
    fn sleep_until_ns(&self, deadline_ns: u64) {
        let _ = sys::sleep_until_ns(deadline_ns);
    }
}
