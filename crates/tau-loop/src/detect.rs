//! The fault detectors: pure per-cycle checks with explicit thresholds ([`SafetyLimits`]), each with a stated
//! latency in cycles. They keep only fixed-size state (last counter, last angles, a bounded overrun history).
//!
//! | cause | fires when | latency |
//! |---|---|---|
//! | `Device(e)` | `read`, `write_torques`, `sync` or `enable` returns an error | the cycle of the error |
//! | `NonFinite` | a fresh joint angle or a requested torque is NaN/∞ | the cycle of the value |
//! | `EncoderJump` | \|Δq\| > `encoder_jump_rad_max` × cycles since the last fresh sample | the cycle of the sample |
//! | `StaleEncoder` | no new counter for more than `stale_cycles_max` cycles | `stale_cycles_max` + 1 cycles after the last fresh sample |
//! | `JointLimit` | q outside [`joint_rad_min`, `joint_rad_max`] | the cycle of the sample |
//! | `JointVelocity` | \|q̇\| > `joint_velocity_rad_per_s_max` | the cycle of the sample |
//! | `FkNotConverged` | the cycle function reports `FkStatus::Failed` | the same cycle |
//! | `CycleFn` | the cycle function reports its own failure (`cycle_fn_fault` ≠ 0) | the same cycle |
//! | `OutsideWorkspace` | the TCP is outside the workspace box by more than `workspace_margin_m` | the same cycle |
//! | `TcpVelocity` | ‖v_tcp‖ > `tcp_velocity_m_per_s_max` | the same cycle |
//! | `Overruns` | the `overruns_max`-th overrun within `overrun_window_cycles` cycles | the cycle after that overrun |
//!
//! "The cycle of the sample" is the cycle whose `read` delivers the offending sample; torque is zero from
//! the write of that same cycle on.
//!
//! Not here: what a fault does (the state machine in `mode.rs`, zero torque in `loop_core.rs`).

use tau_device::{DeviceError, EncoderSample, JOINTS, ReadStatus};

use crate::{FaultCause, FkStatus, Telemetry};

/// Longest overrun history: `overruns_max` may not exceed this.
pub const OVERRUNS_MAX_LIMIT: u32 = 64;

/// The workspace box the TCP must stay in (world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorkspaceBox {
    /// Centre (m).
    pub center_m: [f64; 3],
    /// Half the edge along x, y, z (m).
    pub half_extent_m: [f64; 3],
}

/// Every threshold of the detectors. Validated by the caller (`taud`'s settings) before the first cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct SafetyLimits {
    /// Loop period (s), for velocities from encoder differences.
    pub period_s: f64,
    /// Cycles without a new encoder counter that are tolerated; one more is a fault.
    pub stale_cycles_max: u32,
    /// Largest plausible change of a joint angle per cycle (rad).
    pub encoder_jump_rad_max: f64,
    /// Lower joint limits (rad).
    pub joint_rad_min: [f64; JOINTS],
    /// Upper joint limits (rad).
    pub joint_rad_max: [f64; JOINTS],
    /// Joint speed limits (rad/s).
    pub joint_velocity_rad_per_s_max: [f64; JOINTS],
    /// TCP linear speed limit (m/s).
    pub tcp_velocity_m_per_s_max: f64,
    /// The workspace box.
    pub workspace: WorkspaceBox,
    /// Slack around the workspace box before it is a fault (m).
    pub workspace_margin_m: f64,
    /// Overruns within the window that make a fault (1..=[`OVERRUNS_MAX_LIMIT`]).
    pub overruns_max: u32,
    /// The window for `overruns_max` (cycles).
    pub overrun_window_cycles: u64,
    /// Joint speed below which the device counts as still (rad/s).
    pub still_rad_per_s_max: f64,
    /// Consecutive still cycles needed before a fault may be cleared.
    pub still_cycles: u32,
}

/// What the encoder checks found in one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EncoderCheck {
    /// A new sample (new counter) arrived.
    pub fresh: bool,
    /// Joint velocities (rad/s): from the last two fresh samples, held while stale.
    pub qd_rad_per_s: [f64; JOINTS],
    /// The first fault found, if any.
    pub fault: Option<FaultCause>,
}

/// Encoder plausibility, staleness, joint angle and joint velocity limits.
#[derive(Clone, Debug, Default)]
pub struct EncoderMonitor {
    last_counter: Option<u32>,
    last_q_rad: [f64; JOINTS],
    qd_rad_per_s: [f64; JOINTS],
    stale_cycles: u32,
}

impl EncoderMonitor {
    /// No sample seen yet (staleness counts from the first cycle).
    pub fn new() -> EncoderMonitor {
        EncoderMonitor::default()
    }

    /// Checks one cycle's read result and sample.
    pub fn check(
        &mut self,
        read: Result<ReadStatus, DeviceError>,
        sample: &EncoderSample,
        limits: &SafetyLimits,
    ) -> EncoderCheck {
        let mut fault = None;
        let fresh = match read {
            Err(e) => {
                fault = Some(FaultCause::Device(e));
                false
            }
            Ok(ReadStatus::Stale) => false,
            Ok(ReadStatus::Fresh) => self.last_counter != Some(sample.counter),
        };
        if fresh {
            let elapsed_cycles = self.stale_cycles + 1;
            if !sample.q_rad.iter().all(|q| q.is_finite()) {
                fault = fault.or(Some(FaultCause::NonFinite));
            } else if self.last_counter.is_some() {
                let jump_max = limits.encoder_jump_rad_max * f64::from(elapsed_cycles);
                let dt = limits.period_s * f64::from(elapsed_cycles);
                for j in 0..JOINTS {
                    let dq = sample.q_rad[j] - self.last_q_rad[j];
                    if dq.abs() > jump_max {
                        fault = fault.or(Some(FaultCause::EncoderJump { joint: j as u8 }));
                    }
                    self.qd_rad_per_s[j] = dq / dt;
                }
            }
            self.last_counter = Some(sample.counter);
            self.last_q_rad = sample.q_rad;
            self.stale_cycles = 0;
        } else {
            self.stale_cycles = self.stale_cycles.saturating_add(1);
            if self.stale_cycles > limits.stale_cycles_max {
                fault = fault.or(Some(FaultCause::StaleEncoder));
            }
        }
        if self.last_counter.is_some() && fault.is_none() {
            for j in 0..JOINTS {
                let q = self.last_q_rad[j];
                if !(q >= limits.joint_rad_min[j] && q <= limits.joint_rad_max[j]) {
                    fault = Some(FaultCause::JointLimit { joint: j as u8 });
                    break;
                }
            }
        }
        if fault.is_none() {
            for j in 0..JOINTS {
                if !(self.qd_rad_per_s[j].abs() <= limits.joint_velocity_rad_per_s_max[j]) {
                    fault = Some(FaultCause::JointVelocity { joint: j as u8 });
                    break;
                }
            }
        }
        EncoderCheck { fresh, qd_rad_per_s: self.qd_rad_per_s, fault }
    }
}

/// Checks of what the cycle function produced: FK status, workspace, TCP speed, finite torques.
pub fn check_outputs(rec: &Telemetry, torque_request_nm: &[f64; JOINTS], limits: &SafetyLimits) -> Option<FaultCause> {
    if rec.cycle_fn_fault != 0 {
        return Some(FaultCause::CycleFn { code: rec.cycle_fn_fault });
    }
    if !torque_request_nm.iter().all(|t| t.is_finite()) {
        return Some(FaultCause::NonFinite);
    }
    match rec.fk_status {
        FkStatus::NotRun => None,
        FkStatus::Failed => Some(FaultCause::FkNotConverged),
        FkStatus::Converged => {
            let w = &limits.workspace;
            for i in 0..3 {
                let d = rec.tcp_position_m[i] - w.center_m[i];
                if !(d.abs() <= w.half_extent_m[i] + limits.workspace_margin_m) {
                    return Some(FaultCause::OutsideWorkspace);
                }
            }
            let v = rec.tcp_velocity_m_per_s;
            let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if !(speed <= limits.tcp_velocity_m_per_s_max) {
                return Some(FaultCause::TcpVelocity);
            }
            None
        }
    }
}

/// Repeated overruns: a bounded history of the cycles that overran.
#[derive(Clone, Debug)]
pub struct OverrunMonitor {
    cycles: [u64; OVERRUNS_MAX_LIMIT as usize],
    len: usize,
    next: usize,
}

impl Default for OverrunMonitor {
    fn default() -> Self {
        OverrunMonitor { cycles: [0; OVERRUNS_MAX_LIMIT as usize], len: 0, next: 0 }
    }
}

impl OverrunMonitor {
    /// Empty history.
    pub fn new() -> OverrunMonitor {
        OverrunMonitor::default()
    }

    /// Notes that the cycle before `cycle` overran; a fault if it is the `overruns_max`-th within the window.
    pub fn record(&mut self, cycle: u64, limits: &SafetyLimits) -> Option<FaultCause> {
        let k = (limits.overruns_max.clamp(1, OVERRUNS_MAX_LIMIT)) as usize;
        self.cycles[self.next] = cycle;
        self.next = (self.next + 1) % k;
        self.len = (self.len + 1).min(k);
        if self.len < k {
            return None;
        }
        // `next` now points at the oldest of the last k overruns.
        let oldest = self.cycles[self.next];
        (cycle - oldest < limits.overrun_window_cycles).then_some(FaultCause::Overruns)
    }

    /// Forgets the history (when a fault is cleared).
    pub fn reset(&mut self) {
        self.len = 0;
        self.next = 0;
    }
}

/// Whether the device has been still long enough to clear a fault.
#[derive(Clone, Debug, Default)]
pub struct StillDetector {
    still_cycles: u32,
}

impl StillDetector {
    /// Not still yet.
    pub fn new() -> StillDetector {
        StillDetector::default()
    }

    /// Updates with one cycle's encoder check.
    pub fn update(&mut self, check: &EncoderCheck, limits: &SafetyLimits) {
        let still = check.fresh && check.qd_rad_per_s.iter().all(|v| v.abs() <= limits.still_rad_per_s_max);
        self.still_cycles = if still { self.still_cycles.saturating_add(1) } else { 0 };
    }

    /// At least `still_cycles` consecutive still cycles.
    pub fn is_still(&self, limits: &SafetyLimits) -> bool {
        self.still_cycles >= limits.still_cycles
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Limits used by the tests: ±1 rad, 10 rad/s, 0.05 rad jumps, 3 stale cycles, 3 overruns in 100 cycles.
    pub(crate) fn limits() -> SafetyLimits {
        SafetyLimits {
            period_s: 1e-3,
            stale_cycles_max: 3,
            encoder_jump_rad_max: 0.05,
            joint_rad_min: [-1.0; JOINTS],
            joint_rad_max: [1.0; JOINTS],
            joint_velocity_rad_per_s_max: [10.0; JOINTS],
            tcp_velocity_m_per_s_max: 0.5,
            workspace: WorkspaceBox { center_m: [0.1, 0.0, 0.0], half_extent_m: [0.025; 3] },
            workspace_margin_m: 0.005,
            overruns_max: 3,
            overrun_window_cycles: 100,
            still_rad_per_s_max: 0.05,
            still_cycles: 5,
        }
    }

    fn sample(counter: u32, q0: f64) -> EncoderSample {
        EncoderSample { q_rad: [q0, 0.0, 0.0, 0.0, 0.0, 0.0], counter, t_ns: 0 }
    }

    /// Feeds (read result, counter, q0) per cycle; returns each cycle's fault.
    fn run(steps: &[(Result<ReadStatus, DeviceError>, u32, f64)]) -> Vec<Option<FaultCause>> {
        let l = limits();
        let mut m = EncoderMonitor::new();
        steps.iter().map(|&(r, c, q)| m.check(r, &sample(c, q), &l).fault).collect()
    }

    const FRESH: Result<ReadStatus, DeviceError> = Ok(ReadStatus::Fresh);
    const STALE: Result<ReadStatus, DeviceError> = Ok(ReadStatus::Stale);

    #[test]
    fn stale_fires_after_stale_cycles_max_plus_one() {
        let f = run(&[(FRESH, 1, 0.0), (STALE, 1, 0.0), (STALE, 1, 0.0), (STALE, 1, 0.0), (STALE, 1, 0.0)]);
        assert_eq!(f, vec![None, None, None, None, Some(FaultCause::StaleEncoder)]);
        // A "fresh" read that repeats the counter is stale too.
        let f = run(&[(FRESH, 7, 0.0), (FRESH, 7, 0.0), (FRESH, 7, 0.0), (FRESH, 7, 0.0), (FRESH, 7, 0.0)]);
        assert_eq!(f[4], Some(FaultCause::StaleEncoder));
        // Without any sample at all, staleness counts from the start.
        let f = run(&[(STALE, 0, 0.0), (STALE, 0, 0.0), (STALE, 0, 0.0), (STALE, 0, 0.0)]);
        assert_eq!(f[3], Some(FaultCause::StaleEncoder));
    }

    #[test]
    fn jumps_scale_with_the_cycles_since_the_last_sample() {
        let f = run(&[(FRESH, 1, 0.0), (FRESH, 2, 0.006), (FRESH, 3, 0.06)]);
        assert_eq!(f, vec![None, None, Some(FaultCause::EncoderJump { joint: 0 })]);
        // 0.08 rad after two stale cycles (3 periods) is within 3 × 0.05 rad; speed 0.08/3 ms ≈ 27 rad/s is not.
        let f = run(&[(FRESH, 1, 0.0), (STALE, 1, 0.0), (STALE, 1, 0.0), (FRESH, 2, 0.08)]);
        assert_eq!(f[3], Some(FaultCause::JointVelocity { joint: 0 }));
    }

    #[test]
    fn limits_velocity_errors_and_non_finite() {
        let f = run(&[(FRESH, 1, 0.99), (FRESH, 2, 1.001)]);
        assert_eq!(f, vec![None, Some(FaultCause::JointLimit { joint: 0 })]);
        let f = run(&[(FRESH, 1, 0.0), (FRESH, 2, 0.011)]);
        assert_eq!(f[1], Some(FaultCause::JointVelocity { joint: 0 }));
        let f = run(&[(FRESH, 1, 0.0), (Err(DeviceError::Timeout), 1, 0.0)]);
        assert_eq!(f[1], Some(FaultCause::Device(DeviceError::Timeout)));
        let f = run(&[(FRESH, 1, f64::NAN)]);
        assert_eq!(f[0], Some(FaultCause::NonFinite));
        let f = run(&[(FRESH, 1, 0.5), (FRESH, 2, 0.5009)]);
        assert_eq!(f, vec![None, None]);
    }

    fn outputs(status: FkStatus, tcp: [f64; 3], v: [f64; 3], torque: f64) -> Option<FaultCause> {
        let rec = Telemetry { fk_status: status, tcp_position_m: tcp, tcp_velocity_m_per_s: v, ..Default::default() };
        check_outputs(&rec, &[torque; JOINTS], &limits())
    }

    #[test]
    fn output_checks() {
        let inside = [0.1, 0.0, 0.0];
        assert_eq!(outputs(FkStatus::Converged, inside, [0.0; 3], 0.0), None);
        assert_eq!(outputs(FkStatus::NotRun, [9.0; 3], [9.0; 3], 0.0), None);
        assert_eq!(outputs(FkStatus::Failed, inside, [0.0; 3], 0.0), Some(FaultCause::FkNotConverged));
        assert_eq!(outputs(FkStatus::Converged, [0.129, 0.0, 0.0], [0.0; 3], 0.0), None, "inside the margin");
        assert_eq!(outputs(FkStatus::Converged, [0.131, 0.0, 0.0], [0.0; 3], 0.0), Some(FaultCause::OutsideWorkspace));
        assert_eq!(
            outputs(FkStatus::Converged, [0.1, 0.0, f64::NAN], [0.0; 3], 0.0),
            Some(FaultCause::OutsideWorkspace)
        );
        assert_eq!(outputs(FkStatus::Converged, inside, [0.3, 0.4, 0.01], 0.0), Some(FaultCause::TcpVelocity));
        assert_eq!(outputs(FkStatus::Converged, inside, [0.3, 0.39, 0.0], 0.0), None);
        assert_eq!(outputs(FkStatus::NotRun, inside, [0.0; 3], f64::INFINITY), Some(FaultCause::NonFinite));
        let rec = Telemetry { cycle_fn_fault: 7, ..Default::default() };
        assert_eq!(check_outputs(&rec, &[0.0; JOINTS], &limits()), Some(FaultCause::CycleFn { code: 7 }));
    }

    #[test]
    fn overruns_need_k_within_the_window() {
        let l = limits(); // 3 within 100 cycles
        let mut m = OverrunMonitor::new();
        assert_eq!(m.record(10, &l), None);
        assert_eq!(m.record(60, &l), None);
        assert_eq!(m.record(120, &l), None, "10..120 spans more than 100 cycles");
        assert_eq!(m.record(150, &l), Some(FaultCause::Overruns), "60, 120, 150 are within 100");
        m.reset();
        assert_eq!(m.record(151, &l), None);
        assert_eq!(m.record(152, &l), None);
        assert_eq!(m.record(153, &l), Some(FaultCause::Overruns));
    }

    #[test]
    fn stillness_needs_consecutive_fresh_still_cycles() {
        let l = limits();
        let mut s = StillDetector::new();
        let check = |fresh, v| EncoderCheck { fresh, qd_rad_per_s: [v; JOINTS], fault: None };
        for _ in 0..4 {
            s.update(&check(true, 0.01), &l);
        }
        assert!(!s.is_still(&l));
        s.update(&check(false, 0.0), &l);
        for _ in 0..5 {
            s.update(&check(true, 0.01), &l);
        }
        assert!(s.is_still(&l));
        s.update(&check(true, 0.2), &l);
        assert!(!s.is_still(&l));
    }
}
