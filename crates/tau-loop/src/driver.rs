//! [`Driver`]: the loop's outer shell, generic over the clock: sleep until the deadline, measure the wake-up
//! latency, take requests from the [`Link`], run one [`LoopCore`] cycle, hand its telemetry to the ring, publish
//! the heartbeat, and apply the overrun policy of the [`Scheduler`]. `taud` runs it on the real-time thread
//! with `clock_nanosleep`; tests run it with a [`crate::ManualClock`].
//!
//! Not here: thread setup (priority, memory locking, affinity, signal masks: `taud::rt`).

use tau_device::Device;

use crate::ring::Producer;
use crate::{Clock, Commands, CycleFn, CycleInput, Link, LoopCore, Mode, Scheduler, Telemetry};

/// What the owner of the loop does at each cycle boundary, on the real-time thread (so: no allocation, no lock,
/// no logging, bounded): [`CycleHooks::before`] may add requests and change the cycle function (e.g. commands
/// from another process), [`CycleHooks::after`] sees the cycle's telemetry, the requests it ran with and the device
/// (e.g. to record the cycle). A closure `FnMut(&mut Commands, &mut F)` is a `before` hook.
pub trait CycleHooks<F, D> {
    /// Before the cycle: the requests taken from the [`Link`] may be extended; `f` may be changed.
    fn before(&mut self, commands: &mut Commands, f: &mut F);
    /// After the cycle: its telemetry, the requests it ran with, the cycle function and the device.
    fn after(&mut self, _rec: &Telemetry, _input: &CycleInput, _f: &F, _dev: &D) {}
}

impl<F, D, T: FnMut(&mut Commands, &mut F)> CycleHooks<F, D> for T {
    fn before(&mut self, commands: &mut Commands, f: &mut F) {
        self(commands, f);
    }
}

/// How a step (or a run) ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepEnd {
    /// The loop goes on.
    Running,
    /// The loop reached `SafeStop` (shutdown requested): torque zero, device disabled.
    Stopped,
    /// A forced stop: torque zeroed and device disabled at once, without a cycle.
    Forced,
}

/// The deadline loop around a [`LoopCore`].
pub struct Driver {
    sched: Scheduler,
    overran: bool,
}

impl Driver {
    /// A driver whose first deadline is one period after `start_ns`.
    pub fn new(period_ns: u64, start_ns: u64) -> Driver {
        Driver { sched: Scheduler::new(period_ns, start_ns), overran: false }
    }

    /// The scheduler (deadline, overrun and skip counts).
    pub fn scheduler(&self) -> &Scheduler {
        &self.sched
    }

    /// One cycle: sleep, run, publish. No allocation, no lock, no logging.
    pub fn step<D: Device, F: CycleFn, C: Clock>(
        &mut self,
        core: &mut LoopCore,
        dev: &mut D,
        f: &mut F,
        clock: &C,
        link: &Link,
        tx: &mut Producer<Telemetry>,
    ) -> StepEnd {
        self.step_with(core, dev, f, clock, link, tx, &mut |_: &mut Commands, _: &mut F| {})
    }

    /// [`Driver::step`] with cycle-boundary hooks: after the [`Link`]'s requests are taken and before the
    /// cycle runs, `boundary.before` may add to the cycle's [`Commands`] and change the cycle function (e.g. apply
    /// queued IPC commands); after it, `boundary.after` sees its telemetry (e.g. to record it). Neither may
    /// allocate, lock, log or block.
    #[allow(clippy::too_many_arguments)]
    pub fn step_with<D: Device, F: CycleFn, C: Clock, B: CycleHooks<F, D>>(
        &mut self,
        core: &mut LoopCore,
        dev: &mut D,
        f: &mut F,
        clock: &C,
        link: &Link,
        tx: &mut Producer<Telemetry>,
        boundary: &mut B,
    ) -> StepEnd {
        let deadline_ns = self.sched.deadline_ns();
        clock.sleep_until_ns(deadline_ns);
        let wakeup_ns = self.sched.wakeup_latency_ns(clock.now_ns());
        let mut commands = link.take_commands();
        if commands.force {
            core.emergency_stop(dev);
            link.publish(core.record(), self.sched.overruns());
            link.mark_zeroed();
            return StepEnd::Forced;
        }
        boundary.before(&mut commands, f);
        let input =
            CycleInput { deadline_ns, wakeup_ns, overran: self.overran, overruns: self.sched.overruns(), commands };
        let rec = core.cycle(dev, f, clock, &input);
        boundary.after(rec, &input, f, dev);
        tx.push(*rec);
        link.publish(rec, self.sched.overruns());
        self.overran = self.sched.finish(clock.now_ns()).overrun;
        if core.mode() == Mode::SafeStop {
            link.mark_zeroed();
            return StepEnd::Stopped;
        }
        StepEnd::Running
    }

    /// Steps until the loop stops; after `max_cycles` cycles (if given) it requests its own shutdown, so the
    /// last cycle still goes through `SafeStop`.
    pub fn run<D: Device, F: CycleFn, C: Clock>(
        &mut self,
        core: &mut LoopCore,
        dev: &mut D,
        f: &mut F,
        clock: &C,
        link: &Link,
        tx: &mut Producer<Telemetry>,
        max_cycles: Option<u64>,
    ) -> StepEnd {
        self.run_with(core, dev, f, clock, link, tx, max_cycles, &mut |_: &mut Commands, _: &mut F| {})
    }

    /// [`Driver::run`] with the cycle-boundary hook of [`Driver::step_with`].
    #[allow(clippy::too_many_arguments)]
    pub fn run_with<D: Device, F: CycleFn, C: Clock, B: CycleHooks<F, D>>(
        &mut self,
        core: &mut LoopCore,
        dev: &mut D,
        f: &mut F,
        clock: &C,
        link: &Link,
        tx: &mut Producer<Telemetry>,
        max_cycles: Option<u64>,
        boundary: &mut B,
    ) -> StepEnd {
        loop {
            if max_cycles.is_some_and(|n| core.cycles() >= n) {
                link.request_shutdown();
            }
            match self.step_with(core, dev, f, clock, link, tx, boundary) {
                StepEnd::Running => {}
                end => return end,
            }
        }
    }
}
