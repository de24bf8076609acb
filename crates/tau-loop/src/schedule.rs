//! Deadlines as arithmetic: [`Scheduler`] keeps the absolute deadline of the next cycle on a fixed grid
//! (start + k·period) and applies the overrun policy; [`Clock`] is what the loop needs from time, with a
//! [`ManualClock`] for tests (the real one, `clock_gettime`/`clock_nanosleep`, lives in `taud`).
//!
//! Overrun policy: a cycle that ends at or after the *next* deadline is an overrun. It is counted, the
//! missed deadlines are skipped (the next deadline is the first grid point strictly after the end of the
//! cycle), and the loop never bursts: it never runs two cycles back to back to catch up. Skipping keeps the
//! grid, so the cycle stays in phase with the bus; one overrun costs at least one period of old torque.
//!
//! Not here: sleeping itself (the [`Clock`] implementation), what happens after repeated overruns (the
//! `Overruns` fault in `detect.rs`).

use std::cell::Cell;

/// Monotonic time as the loop needs it.
pub trait Clock {
    /// Now, on a monotonic clock (ns).
    fn now_ns(&self) -> u64;
    /// Sleeps until the absolute time `deadline_ns` on the same clock (returns at once if it has passed).
    fn sleep_until_ns(&self, deadline_ns: u64);
}

/// A clock that moves only when told to: `sleep_until_ns` jumps to the deadline, [`ManualClock::advance_ns`]
/// simulates work. For tests of the schedule and of whole cycles.
#[derive(Debug, Default)]
pub struct ManualClock {
    now_ns: Cell<u64>,
}

impl ManualClock {
    /// A clock showing `start_ns`.
    pub fn new(start_ns: u64) -> ManualClock {
        ManualClock { now_ns: Cell::new(start_ns) }
    }

    /// Moves time forward by `ns`.
    pub fn advance_ns(&self, ns: u64) {
        self.now_ns.set(self.now_ns.get() + ns);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.now_ns.get()
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        self.now_ns.set(self.now_ns.get().max(deadline_ns));
    }
}

/// What happened at the end of a cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tick {
    /// The cycle ended at or after the next deadline.
    pub overrun: bool,
    /// Deadlines skipped because of it (0 without an overrun).
    pub skipped: u64,
    /// The deadline of the next cycle (ns), always after the end of this one.
    pub next_deadline_ns: u64,
}

/// The deadline grid and the overrun policy.
#[derive(Clone, Debug)]
pub struct Scheduler {
    period_ns: u64,
    deadline_ns: u64,
    overruns: u64,
    skipped: u64,
}

impl Scheduler {
    /// A grid with the first deadline one period after `start_ns`.
    ///
    /// # Panics
    /// If `period_ns` is zero.
    pub fn new(period_ns: u64, start_ns: u64) -> Scheduler {
        assert!(period_ns > 0, "the period must be positive");
        Scheduler { period_ns, deadline_ns: start_ns + period_ns, overruns: 0, skipped: 0 }
    }

    /// The period (ns).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline the loop sleeps until next (ns).
    pub fn deadline_ns(&self) -> u64 {
        self.deadline_ns
    }

    /// Wake-up latency of a wake-up at `now_ns` for the current deadline (ns, 0 if early).
    pub fn wakeup_latency_ns(&self, now_ns: u64) -> u64 {
        now_ns.saturating_sub(self.deadline_ns)
    }

    /// Ends the current cycle at `now_ns` and moves to the next deadline, skipping missed ones.
    pub fn finish(&mut self, now_ns: u64) -> Tick {
        let mut next = self.deadline_ns + self.period_ns;
        let mut skipped = 0;
        if now_ns >= next {
            skipped = (now_ns - next) / self.period_ns + 1;
            next += skipped * self.period_ns;
            self.overruns += 1;
            self.skipped += skipped;
        }
        self.deadline_ns = next;
        Tick { overrun: skipped > 0, skipped, next_deadline_ns: next }
    }

    /// Overruns since start.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Deadlines skipped since start.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    /// Runs cycles of the given durations (ns) from t = 0 and returns (start time, tick) per cycle.
    fn run(durations_ns: &[u64]) -> Vec<(u64, Tick)> {
        let clock = ManualClock::new(0);
        let mut s = Scheduler::new(P, 0);
        durations_ns
            .iter()
            .map(|&d| {
                clock.sleep_until_ns(s.deadline_ns());
                let start = clock.now_ns();
                clock.advance_ns(d);
                (start, s.finish(clock.now_ns()))
            })
            .collect()
    }

    #[test]
    fn on_time_cycles_follow_the_grid() {
        let ticks = run(&[10_000, 999_999, 0]);
        assert_eq!(ticks.iter().map(|t| t.0).collect::<Vec<_>>(), vec![P, 2 * P, 3 * P]);
        assert!(ticks.iter().all(|t| !t.1.overrun));
    }

    #[test]
    fn an_overrun_skips_ahead_on_the_grid_and_never_bursts() {
        // Cycle 2 takes 2.5 periods: deadlines 3P and 4P are missed, the next cycle starts at 5P.
        let ticks = run(&[1_000, 2_500_000, 1_000, 1_000_000]);
        assert_eq!(ticks[1].1, Tick { overrun: true, skipped: 2, next_deadline_ns: 5 * P });
        assert_eq!(ticks[2].0, 5 * P, "no burst: the next cycle waits for the next grid point");
        // Exactly one period of work ends on the next deadline: that is an overrun of one.
        assert_eq!(ticks[3].1, Tick { overrun: true, skipped: 1, next_deadline_ns: 8 * P });
        for w in ticks.windows(2) {
            assert!(w[1].0 >= w[0].0 + P, "cycles start at least a period apart");
        }
    }

    #[test]
    fn counters_and_latency() {
        let mut s = Scheduler::new(P, 5);
        assert_eq!(s.deadline_ns(), P + 5);
        assert_eq!(s.wakeup_latency_ns(P + 5 + 42), 42);
        assert_eq!(s.wakeup_latency_ns(P), 0);
        s.finish(10 * P);
        s.finish(10 * P + 100);
        assert_eq!((s.overruns(), s.skipped()), (1, 8));
        assert_eq!(s.deadline_ns(), 11 * P + 5);
        assert_eq!(s.period_ns(), P);
    }
}
