//! The projected update: what the law adds to the feed-forward, and every integral step, pass through the
//! projector the renderer gives in contact; a non-finite projector is refused like any other input.
//!
//! Not here: how the renderer builds the projector (`tau-haptics`' render tests).

use nalgebra::{Matrix6, Vector6};
use tau_law::{ControlLaw, JointReference, JointState, LawFault, Signal};

use crate::support::simple_gains;

/// A rank-2 orthogonal projector onto the span of two fixed joint directions.
fn projector() -> Matrix6<f64> {
    let a = Vector6::new(1.0, 2.0, 0.0, -1.0, 0.5, 0.0).normalize();
    let b = Vector6::new(0.0, 1.0, 1.0, 0.0, -0.5, 2.0);
    let b = (b - a * a.dot(&b)).normalize();
    a * a.transpose() + b * b.transpose()
}

fn inputs() -> (JointState, JointReference) {
    let m = JointState {
        q_rad: Vector6::new(0.01, -0.02, 0.0, 0.03, 0.0, -0.01) * 1e-2,
        qd_rad_per_s: Vector6::repeat(1e-3),
    };
    let r =
        JointReference { q_rad: Vector6::new(0.02, 0.0, -0.01, 0.0, 0.01, 0.0) * 1e-2, qd_rad_per_s: Vector6::zeros() };
    (m, r)
}

#[test]
fn the_deviation_and_the_integral_stay_in_the_projectors_range() {
    let p = projector();
    let (m, r) = inputs();
    let ff = Vector6::new(0.1, 0.2, 0.0, -0.1, 0.05, 0.0);
    let mut plain = ControlLaw::new(&simple_gains(100.0)).expect("valid");
    let mut projected = ControlLaw::new(&simple_gains(100.0)).expect("valid");
    for cycle in 0..20 {
        let a = plain.update(&m, Some(&r), &ff, 1.0);
        let b = projected.update_projected(&m, Some(&r), &ff, 1.0, Some(&p));
        assert_eq!(b.fault, None);
        // The first cycle (zero integral): exactly the projection of the unprojected deviation.
        if cycle == 0 {
            assert!((b.interaction_nm - p * a.interaction_nm).amax() < 1e-15, "{cycle}");
        }
        // Every cycle: nothing outside the projector's range, in the torque or in the integral.
        assert!(((Matrix6::identity() - p) * b.interaction_nm).amax() < 1e-12, "{cycle}");
        assert!(((Matrix6::identity() - p) * projected.integral_nm()).amax() < 1e-12, "{cycle}");
    }
    // The unprojected law does have a component outside (the test would not see a missing projection).
    assert!(((Matrix6::identity() - p) * plain.integral_nm()).amax() > 1e-6);
    // Without a projector: the plain update, bit for bit.
    let mut again = ControlLaw::new(&simple_gains(100.0)).expect("valid");
    let mut reference = ControlLaw::new(&simple_gains(100.0)).expect("valid");
    for _ in 0..5 {
        assert_eq!(again.update_projected(&m, Some(&r), &ff, 1.0, None), reference.update(&m, Some(&r), &ff, 1.0));
    }
}

#[test]
fn a_non_finite_projector_is_refused_and_changes_nothing() {
    let (m, r) = inputs();
    let mut law = ControlLaw::new(&simple_gains(100.0)).expect("valid");
    for _ in 0..3 {
        law.update(&m, Some(&r), &Vector6::zeros(), 1.0);
    }
    let before = law.integral_nm();
    let mut bad = projector();
    bad[(2, 4)] = f64::NAN;
    let out = law.update_projected(&m, Some(&r), &Vector6::repeat(0.1), 1.0, Some(&bad));
    assert_eq!(out.fault, Some(LawFault::NonFiniteInput(Signal::TorqueProjector)));
    assert_eq!(out.command_nm, Vector6::zeros());
    assert_eq!(law.integral_nm(), before);
    assert!(out.fault.is_some_and(|f| f.to_string().contains("contact torque projector")));
}

#[test]
fn a_projected_torque_beyond_the_limits_is_shortened_not_turned() {
    // A large error: the projected deviation is several times the 0.25 N·m limit. A per-joint clamp would change
    // its direction (the force would gain a sideways part); the projected law scales it as a whole.
    let p = projector();
    let (m, _) = inputs();
    let r = JointReference {
        q_rad: m.q_rad + Vector6::new(0.01, 0.0, -0.005, 0.0, 0.002, 0.0),
        qd_rad_per_s: Vector6::zeros(),
    };
    let ff = Vector6::new(0.1, -0.2, 0.0, 0.05, 0.0, 0.0);
    let limit = 0.25;
    let mut unlimited = ControlLaw::new(&simple_gains(1e3)).expect("valid");
    let wanted = unlimited.update_projected(&m, Some(&r), &ff, 1.0, Some(&p)).interaction_nm;
    let mut law = ControlLaw::new(&simple_gains(limit)).expect("valid");
    let out = law.update_projected(&m, Some(&r), &ff, 1.0, Some(&p));
    let got = out.interaction_nm;
    assert!(wanted.amax() > 3.0 * limit, "the case must saturate: {wanted:?}");
    // Parallel to what was wanted, shorter, and within the limits.
    let s = got.dot(&wanted) / wanted.norm_squared();
    assert!(s > 0.0 && s < 1.0, "scale {s}");
    assert!((got - wanted * s).amax() < 1e-12, "turned: {got:?} vs {wanted:?}");
    assert!(out.command_nm.iter().all(|u| u.abs() <= limit + 1e-12));
    // One joint bounds the scale; every joint taking part is flagged in the direction of its share, so the
    // anti-windup stops every step that would push the shortened force further.
    assert!((0..6).any(|j| (out.command_nm[j].abs() - limit).abs() < 1e-9), "no joint at its limit");
    for j in 0..6 {
        let expected = match got[j] {
            v if v > 0.0 => tau_law::Saturation::Upper,
            v if v < 0.0 => tau_law::Saturation::Lower,
            _ => tau_law::Saturation::Within,
        };
        assert_eq!(out.saturation[j], expected, "joint {j}");
    }
    // Unprojected, the same case is clamped per joint: the direction changes (what the projection avoids).
    let mut plain = ControlLaw::new(&simple_gains(limit)).expect("valid");
    let mut plain_unlimited = ControlLaw::new(&simple_gains(1e3)).expect("valid");
    let a = plain.update(&m, Some(&r), &ff, 1.0).interaction_nm;
    let b = plain_unlimited.update(&m, Some(&r), &ff, 1.0).interaction_nm;
    let s = a.dot(&b) / b.norm_squared();
    assert!((a - b * s).amax() > 1e-3, "the per-joint clamp keeps the direction here: the case shows nothing");
}

/// Projected and saturated, the deviation is shortened as a whole by the largest scale that keeps every joint
/// within its limit (the binding one here pushes down: its room is `−limit − u_ff`), skipping a joint whose
/// feed-forward alone is beyond its limit (the clamp cuts it) and one the deviation does not move (even at its
/// limit); a joint exactly at its limit with the deviation pushing further allows no deviation at all.
#[test]
fn saturation_shortens_the_projected_torque_without_turning_it() {
    let limit = 1.0;
    let gains = simple_gains(limit);
    let identity = Matrix6::identity();
    // With q = q̇ = 0 on entry (no integral yet) the deviation is 300 · q_ref.
    let deviation = |d: Vector6<f64>| {
        let m = JointState { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::zeros() };
        (m, JointReference { q_rad: d / 300.0, qd_rad_per_s: Vector6::zeros() })
    };
    let d = Vector6::new(0.5, -3.0, 0.0, -0.1, 0.1, -0.4);
    let ff = Vector6::new(0.3, 0.4, 1.0, 2.0, 0.0, -0.2);
    let (m, r) = deviation(d);
    let mut law = ControlLaw::new(&gains).expect("valid");
    assert_eq!(law.period_s(), gains.period_s);
    let out = law.update_projected(&m, Some(&r), &ff, 1.0, Some(&identity));
    let scale = 1.4 / 3.0; // joint 1: (−1 − 0.4) / −3
    for j in [0, 1, 2, 4, 5] {
        assert!((out.command_nm[j] - (ff[j] + scale * d[j])).abs() < 1e-12, "joint {j}: {:?}", out.command_nm);
    }
    assert!((out.command_nm[1] + limit).abs() < 1e-12, "the binding joint ends at −limit: {}", out.command_nm[1]);
    assert_eq!(out.command_nm[3], limit, "the joint beyond its limit is cut by the clamp");
    // Every joint taking part is flagged by the side its share pushes; the clamped one keeps the clamp's flag
    // (its share pulls back, but its torque is cut at the upper limit), the unmoved one none.
    use tau_law::Saturation::{Lower, Upper, Within};
    assert_eq!(out.saturation, [Upper, Lower, Within, Upper, Upper, Lower]);

    // A joint exactly at its limit from the feed-forward, with the deviation pushing it further: no deviation.
    let d = Vector6::new(0.5, -0.3, 0.2, 0.0, 0.1, 0.0);
    let ff = Vector6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0);
    let (m, r) = deviation(d);
    let mut law = ControlLaw::new(&gains).expect("valid");
    let out = law.update_projected(&m, Some(&r), &ff, 1.0, Some(&identity));
    assert!((out.command_nm - ff).amax() < 1e-15, "{:?}", out.command_nm);
}

/// A torque exactly at its limit is not cut and not flagged (the anti-windup then keeps integrating); just beyond,
/// it is cut and flagged, on either side. Gains of a power of two make the torques exact.
#[test]
fn a_torque_exactly_at_its_limit_is_within() {
    let mut gains = simple_gains(1.5);
    for j in 0..6 {
        gains.l[j] = [0.0; 12];
        gains.l[j][6 + j] = 256.0;
    }
    let m = JointState { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::zeros() };
    let at = 1.5 / 256.0; // exact: 3 / 512
    let beyond = at * (1.0 + 1e-12);
    let r = JointReference { q_rad: Vector6::new(at, -at, beyond, -beyond, 0.0, 0.0), qd_rad_per_s: Vector6::zeros() };
    let out = ControlLaw::new(&gains).expect("valid").update(&m, Some(&r), &Vector6::zeros(), 1.0);
    use tau_law::Saturation::{Lower, Upper, Within};
    assert_eq!(out.saturation, [Within, Within, Upper, Lower, Within, Within]);
    assert_eq!(out.command_nm, Vector6::new(1.5, -1.5, 1.5, -1.5, 0.0, 0.0));
}
