//! Signals: ctrlc with its `termination` feature handles SIGINT, SIGTERM (and SIGHUP). The first signal asks
//! the loop to stop: it finishes its cycle, writes zero torque, disables the device and leaves; the non-real-time
//! side then flushes its logs and statistics and the process exits 0. A second signal forces the exit: the loop
//! zeroes and disables at its next wake-up without another cycle, the handler waits (bounded) for that, then
//! exits with [`EXIT_FORCED`]. If the loop does not confirm within the bound, the process exits anyway and the
//! drives' own command timeout takes the torque off.
//!
//! The handler runs on ctrlc's own thread (SCHED_OTHER, since it is installed from `main` before the
//! real-time thread exists), never in signal context; the real-time thread has the signals blocked.
//!
//! Not here: the zeroing itself (`tau_loop::LoopCore::emergency_stop`, the `SafeStop` mode).

use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use tau_loop::Link;

/// Exit code after a forced (second-signal) exit.
pub const EXIT_FORCED: i32 = 1;

/// How long a forced exit waits for the loop to confirm zero torque (at least; see [`force_wait`]).
pub const FORCE_WAIT: Duration = Duration::from_millis(200);

/// The forced exit's wait for a loop whose wall-clock period is `wall_period`: the loop zeroes at its next
/// wake-up, so at least two periods (matters only under `--time-dilation`, whose period may be longer than
/// [`FORCE_WAIT`]).
pub fn force_wait(wall_period: Duration) -> Duration {
    FORCE_WAIT.max(wall_period * 2)
}

/// What a signal means, given how many came before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SignalAction {
    /// First signal: orderly shutdown.
    Shutdown,
    /// Any later signal: force.
    Force,
}

/// Counts signals and turns them into requests on the [`Link`].
#[derive(Debug)]
pub struct Signals {
    link: Arc<Link>,
    count: AtomicU32,
}

impl Signals {
    /// For the loop behind `link`.
    pub fn new(link: Arc<Link>) -> Signals {
        Signals { link, count: AtomicU32::new(0) }
    }

    /// Handles one signal: requests shutdown or force on the link, and says which.
    pub fn on_signal(&self) -> SignalAction {
        if self.count.fetch_add(1, Ordering::AcqRel) == 0 {
            self.link.request_shutdown();
            SignalAction::Shutdown
        } else {
            self.link.request_force();
            SignalAction::Force
        }
    }

    /// Waits until the loop has zeroed the torque, at most `bound`; true if it did.
    pub fn wait_zeroed(&self, bound: Duration) -> bool {
        let until = Instant::now() + bound;
        while Instant::now() < until {
            if self.link.snapshot().zeroed {
                return true;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        self.link.snapshot().zeroed
    }
}

/// Installs the handler (call early from `main`, before any other thread is spawned); a forced exit waits up to
/// `force_wait` for the loop's zero torque.
pub fn install(link: Arc<Link>, force_wait: Duration) -> Result<(), ctrlc::Error> {
    let signals = Signals::new(link);
    ctrlc::set_handler(move || match signals.on_signal() {
        SignalAction::Shutdown => tracing::info!("stop requested: finishing the cycle, zero torque, disabling"),
        SignalAction::Force => {
            let zeroed = signals.wait_zeroed(force_wait);
            if zeroed {
                tracing::warn!("second signal: forced exit after zero torque");
            } else {
                tracing::error!(
                    "second signal: the loop did not confirm zero torque in {force_wait:?}; exiting anyway"
                );
            }
            std::process::exit(EXIT_FORCED);
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_signal_stops_second_forces() {
        let link = Arc::new(Link::new());
        let s = Signals::new(Arc::clone(&link));
        assert_eq!(s.on_signal(), SignalAction::Shutdown);
        let c = link.take_commands();
        assert!(c.shutdown && !c.force);
        assert_eq!(s.on_signal(), SignalAction::Force);
        assert!(link.take_commands().force);
        assert_eq!(s.on_signal(), SignalAction::Force);
        assert!(!s.wait_zeroed(Duration::from_millis(5)));
        link.mark_zeroed();
        assert!(s.wait_zeroed(Duration::from_millis(5)));
        assert_eq!(force_wait(Duration::from_millis(1)), FORCE_WAIT, "at 1 kHz the fixed bound");
        assert_eq!(force_wait(Duration::from_millis(200)), Duration::from_millis(400), "two dilated periods");
    }
}
