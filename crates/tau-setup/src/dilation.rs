//! [`TimeDilation`]: `taud --time-dilation N`, the loop's wall-clock period stretched for an emulated host (a VM
//! without KVM, whose simulated drives run far slower than real time) while the daemon keeps counting control
//! periods. Applied once, before the loop starts (`taud`'s `daemon.rs`, `tau replay`); nothing of it runs on the
//! real-time thread.
//!
//! Not here: the loop's deadline grid (`tau_loop::Scheduler`), the forced exit's wait (`shutdown::force_wait`).

/// Time dilation for an emulated host (`taud --time-dilation N`, never a configuration key): the loop's wall-clock
/// period is N × `[control] period_s`, while everything the control and the safety chain compute stays in control
/// periods, so the daemon behaves as at 1/period_s in "simulated time" (one control period per cycle), only N
/// times slower. Per place:
///
/// - deadline grid, overruns, wake-up latency, per-phase times: wall clock, against the dilated period (an overrun
///   is a cycle that ends after the next dilated deadline; the phase times are the real compute times);
/// - the control period h (estimator, law, the safety chain's velocities and jump bounds), stale-cycle and
///   overrun-window counts: control periods, unchanged;
/// - soft start: it ramps on the wall clock, so its wall length is N × `soft_start_s` (the same number of
///   cycles);
/// - `--run-seconds`: simulated seconds (`run_seconds / period_s` cycles, N × `run_seconds` of wall time);
/// - the supervisor's per-second line and systemd's watchdog: wall clock (the line's rate is the wall-clock cycle
///   rate, 1/(N × period_s));
/// - the forced exit's wait for zero torque (second signal): at least two wall-clock periods
///   (`shutdown::force_wait`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TimeDilation(u32);

impl TimeDilation {
    /// The dilation of `taud --time-dilation N` (0 is taken as 1).
    pub fn new(n: u32) -> TimeDilation {
        TimeDilation(n.max(1))
    }

    /// N.
    pub fn factor(self) -> u32 {
        self.0
    }

    /// The loop's wall-clock period (ns) for the control period `period_ns`.
    pub fn wall_period_ns(self, period_ns: u64) -> u64 {
        period_ns * u64::from(self.0)
    }

    /// The loop's settings on the wall clock: the soft-start ramps N times longer (the same number of cycles);
    /// the control period and every count unchanged.
    pub fn loop_settings(self, mut s: tau_loop::LoopSettings) -> tau_loop::LoopSettings {
        s.soft_start_ns *= u64::from(self.0);
        s.rearm_soft_start_ns_min *= u64::from(self.0);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DaemonConfig;

    #[test]
    fn time_dilation_stretches_the_period_and_the_soft_start_only() {
        let cfg = DaemonConfig::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tau.toml"))
            .expect("config/tau.toml");
        let mut plain = cfg.loop_settings();
        plain.soft_start_ns = 250_000_000;
        assert_eq!(TimeDilation::new(0), TimeDilation::new(1), "0 is no dilation");
        assert_eq!(TimeDilation::new(1).loop_settings(plain.clone()).soft_start_ns, plain.soft_start_ns);
        let d = TimeDilation::new(40);
        assert_eq!(d.wall_period_ns(1_000_000), 40_000_000);
        let s = d.loop_settings(plain.clone());
        assert_eq!(s.soft_start_ns, 40 * plain.soft_start_ns, "the same number of cycles on the wall clock");
        assert_eq!(s.rearm_soft_start_ns_min, 40 * plain.rearm_soft_start_ns_min);
        assert_eq!(s.period_ns, plain.period_ns, "the control period stays");
        assert_eq!(s.safety.period_s, plain.safety.period_s, "velocities in control periods");
        assert_eq!(s.safety.stale_cycles_max, plain.safety.stale_cycles_max);
        assert_eq!(s.safety.overrun_window_cycles, plain.safety.overrun_window_cycles);
    }
}
