//! The servo reference prefilter: the second degree of freedom of a two-degree-of-freedom design. The LQR with
//! integral action is tuned for the wall (stiff, fast disturbance rejection); a reference step fed to it
//! directly overshoots (8.4 % in `step-response` against Table 2's 2 %). Shaping the commanded reference by a
//! critically damped second-order filter per joint, `r̈ = ω² (u − r) − 2ω ṙ`, and feeding its rate forward as
//! `q̇_ref`, lets the loop track a smooth trajectory instead: the step's overshoot goes, while the loop's answer
//! to a disturbance (the wall's behaviour) is unchanged, since the filter sits outside the loop. Discretized
//! exactly (the input held over the period), so the filtered reference never overshoots the target either.
//!
//! Allocation-free, fixed-size; for servo motion (the co-simulator's `[servo]` case feeds `Cycle::step_servo`
//! through it), not for wall rendering, whose reference is the contact point.
//!
//! Not here: the law (`law.rs`), where a reference comes from.

use nalgebra::{Matrix2, Vector2, Vector6};

use crate::{JOINTS, JointReference};

/// Why a prefilter was refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum PrefilterError {
    /// The bandwidth is not positive and finite, or not below the Nyquist rate of the period.
    #[error(
        "prefilter bandwidth must be positive, finite and below π / period = {nyquist_rad_per_s} rad/s, got {value} rad/s"
    )]
    Bandwidth {
        /// The value given (rad/s).
        value: f64,
        /// π / period (rad/s).
        nyquist_rad_per_s: f64,
    },
    /// The period is not positive and finite.
    #[error("prefilter period must be positive and finite, got {0} s")]
    Period(f64),
}

/// A critically damped second-order reference filter per joint (see the module comment).
#[derive(Clone, Debug, PartialEq)]
pub struct Prefilter {
    phi: Matrix2<f64>,
    /// State per joint: (reference angle, its rate).
    state: [Vector2<f64>; JOINTS],
}

impl Prefilter {
    /// A filter of natural frequency `bandwidth_rad_per_s` sampled at `period_s`, at rest at zero.
    ///
    /// # Errors
    /// [`PrefilterError`] for a non-positive or non-finite period, or a bandwidth not in `(0, π / period)`.
    pub fn new(bandwidth_rad_per_s: f64, period_s: f64) -> Result<Prefilter, PrefilterError> {
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(PrefilterError::Period(period_s));
        }
        let nyquist_rad_per_s = std::f64::consts::PI / period_s;
        let w = bandwidth_rad_per_s;
        if !(w.is_finite() && w > 0.0 && w < nyquist_rad_per_s) {
            return Err(PrefilterError::Bandwidth { value: w, nyquist_rad_per_s });
        }
        // e^{A h} for A = [[0, 1], [−ω², −2ω]] (a double pole at −ω).
        let (h, e) = (period_s, (-w * period_s).exp());
        let phi = Matrix2::new(e * (1.0 + w * h), e * h, -e * w * w * h, e * (1.0 - w * h));
        Ok(Prefilter { phi, state: [Vector2::zeros(); JOINTS] })
    }

    /// At rest at `q_rad` (start-up, and whenever the servo takes over).
    pub fn reset(&mut self, q_rad: &Vector6<f64>) {
        for j in 0..JOINTS {
            self.state[j] = Vector2::new(q_rad[j], 0.0);
        }
    }

    /// One period towards `target_rad`: the filtered reference (angle and rate) the law should hold this cycle.
    /// A non-finite target leaves the state unchanged and returns the present reference.
    pub fn step(&mut self, target_rad: &Vector6<f64>) -> JointReference {
        if target_rad.iter().all(|v| v.is_finite()) {
            for j in 0..JOINTS {
                // x⁺ − x* = Φ (x − x*) with the rest point x* = (target, 0) of the held input.
                let rest = Vector2::new(target_rad[j], 0.0);
                self.state[j] = rest + self.phi * (self.state[j] - rest);
            }
        }
        self.reference()
    }

    /// The present filtered reference.
    pub fn reference(&self) -> JointReference {
        JointReference {
            q_rad: Vector6::from_fn(|j, _| self.state[j][0]),
            qd_rad_per_s: Vector6::from_fn(|j, _| self.state[j][1]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_is_followed_without_overshoot_and_matches_the_continuous_response() {
        let (w, h) = (100.0, 1e-3);
        let mut f = Prefilter::new(w, h).expect("valid");
        f.reset(&Vector6::zeros());
        let target = Vector6::repeat(1e-3);
        let mut peak: f64 = 0.0;
        for k in 1..=200 {
            let r = f.step(&target);
            let t = k as f64 * h;
            // Critically damped step response: 1 − (1 + ωt) e^{−ωt}; its rate ω² t e^{−ωt}.
            let exact = 1e-3 * (1.0 - (1.0 + w * t) * (-w * t).exp());
            let rate = 1e-3 * w * w * t * (-w * t).exp();
            assert!((r.q_rad[0] - exact).abs() < 1e-15, "k {k}: {} vs {exact}", r.q_rad[0]);
            assert!((r.qd_rad_per_s[3] - rate).abs() < 1e-12, "k {k}");
            peak = peak.max(r.q_rad[5]);
        }
        assert!(peak <= 1e-3, "overshoot {peak}");
        assert!((f.reference().q_rad[2] - 1e-3).abs() < 1e-9, "settled");
    }

    #[test]
    fn reset_puts_the_filter_at_rest_at_the_given_angles() {
        let mut f = Prefilter::new(100.0, 1e-3).expect("valid");
        for _ in 0..10 {
            f.step(&Vector6::repeat(1e-3));
        }
        assert!(f.reference().qd_rad_per_s[0] > 0.0, "moving before the reset");
        let q = Vector6::new(0.1, -0.2, 0.3, 0.0, 0.5, -0.6);
        f.reset(&q);
        assert_eq!(f.reference(), JointReference { q_rad: q, qd_rad_per_s: Vector6::zeros() });
    }

    #[test]
    fn bad_settings_and_inputs_are_refused() {
        assert!(matches!(Prefilter::new(0.0, 1e-3), Err(PrefilterError::Bandwidth { .. })));
        assert!(matches!(Prefilter::new(f64::NAN, 1e-3), Err(PrefilterError::Bandwidth { .. })));
        let e = Prefilter::new(4000.0, 1e-3).unwrap_err();
        assert!(e.to_string().contains("below π / period = 3141.59"), "{e}");
        assert!(matches!(Prefilter::new(100.0, 0.0), Err(PrefilterError::Period(_))));
        let mut f = Prefilter::new(100.0, 1e-3).expect("valid");
        f.reset(&Vector6::repeat(0.5));
        let before = f.reference();
        let mut bad = Vector6::repeat(0.6);
        bad[2] = f64::INFINITY;
        assert_eq!(f.step(&bad), before);
    }
}
