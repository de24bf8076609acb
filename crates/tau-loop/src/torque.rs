//! The last word on torque: the soft-start ramp of the limits ([`SoftStart`]) and the per-joint clamp
//! ([`clamp`]). Whatever the cycle function asks for, the device gets at most `scale × torque_nm_max` per joint.
//!
//! Not here: the control law's own saturation and anti-windup (`tau-law`); when torque is zero regardless
//! (the modes, `loop_core.rs`).

use tau_device::JOINTS;

/// A linear ramp of the torque limits from 0 to 1 over `ramp_ns`, restarted at every arming (after start and
/// after a fault is cleared); a restart may ask for a longer ramp ([`SoftStart::restart_over`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftStart {
    ramp_ns: u64,
    /// The ramp of the present start (ns): `ramp_ns`, or longer.
    current_ns: u64,
    start_ns: Option<u64>,
}

impl SoftStart {
    /// A ramp of `ramp_ns` (0: full limits at once), not started: the scale is 0 until [`SoftStart::restart`].
    pub fn new(ramp_ns: u64) -> SoftStart {
        SoftStart { ramp_ns, current_ns: ramp_ns, start_ns: None }
    }

    /// Starts the ramp at `now_ns`, over the configured ramp.
    pub fn restart(&mut self, now_ns: u64) {
        self.restart_over(now_ns, 0);
    }

    /// Starts the ramp at `now_ns`, over the configured ramp or `ramp_ns_min`, whichever is longer.
    pub fn restart_over(&mut self, now_ns: u64, ramp_ns_min: u64) {
        self.current_ns = self.ramp_ns.max(ramp_ns_min);
        self.start_ns = Some(now_ns);
    }

    /// The ramp of the present (or last) start (ns).
    pub fn present_ramp_ns(&self) -> u64 {
        self.current_ns
    }

    /// Scale of the limits at `now_ns`, in [0, 1].
    pub fn scale(&self, now_ns: u64) -> f64 {
        match self.start_ns {
            None => 0.0,
            Some(_) if self.current_ns == 0 => 1.0,
            Some(start) => (now_ns.saturating_sub(start) as f64 / self.current_ns as f64).min(1.0),
        }
    }
}

/// Clamps each torque to ±`scale × torque_nm_max[j]`; returns the result and whether anything was cut.
/// Non-finite requests become zero (the caller faults on them separately).
pub fn clamp(request_nm: &[f64; JOINTS], torque_nm_max: &[f64; JOINTS], scale: f64) -> ([f64; JOINTS], bool) {
    let mut out = [0.0; JOINTS];
    let mut limited = false;
    for j in 0..JOINTS {
        let max = torque_nm_max[j] * scale.clamp(0.0, 1.0);
        let r = if request_nm[j].is_finite() { request_nm[j] } else { 0.0 };
        out[j] = r.clamp(-max, max);
        limited |= out[j] != r;
    }
    (out, limited)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ramp_rises_linearly_and_restarts() {
        let mut s = SoftStart::new(1_000);
        assert_eq!(s.scale(500), 0.0, "not started");
        s.restart(100);
        for (t, expected) in [(100, 0.0), (350, 0.25), (600, 0.5), (1_100, 1.0), (9_000, 1.0), (50, 0.0)] {
            assert_eq!(s.scale(t), expected, "t={t}");
        }
        s.restart(10_000);
        assert_eq!(s.scale(10_500), 0.5);
        let mut instant = SoftStart::new(0);
        instant.restart(7);
        assert_eq!(instant.scale(7), 1.0);
        // A longer ramp asked for at a restart; the configured one is the floor, and comes back at the next.
        instant.restart_over(100, 1_000);
        assert_eq!(
            (instant.present_ramp_ns(), instant.scale(100), instant.scale(350), instant.scale(1_100)),
            (1_000, 0.0, 0.25, 1.0)
        );
        s.restart_over(0, 10);
        assert_eq!((s.present_ramp_ns(), s.scale(500)), (1_000, 0.5), "never shorter than configured");
        instant.restart(2_000);
        assert_eq!(instant.scale(2_000), 1.0);
    }

    #[test]
    fn clamp_cuts_per_joint_and_scales() {
        let max = [1.0, 2.0, 3.0, 1.0, 1.0, 1.0];
        let (t, limited) = clamp(&[0.5, -5.0, 2.0, 0.0, 0.0, 0.0], &max, 1.0);
        assert_eq!((t, limited), ([0.5, -2.0, 2.0, 0.0, 0.0, 0.0], true));
        let (t, limited) = clamp(&[0.5, -5.0, 2.0, 0.0, 0.0, 0.0], &max, 0.5);
        assert_eq!((t, limited), ([0.5, -1.0, 1.5, 0.0, 0.0, 0.0], true));
        let (t, limited) = clamp(&[0.1; JOINTS], &max, 1.0);
        assert_eq!((t, limited), ([0.1; JOINTS], false));
        let (t, _) = clamp(&[f64::NAN, 1.0, 0.0, 0.0, 0.0, 0.0], &max, 0.0);
        assert_eq!(t, [0.0; JOINTS]);
    }
}
