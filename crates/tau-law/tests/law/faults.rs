//! Refused inputs: non-finite signals give zero torque and a flag and leave the state alone; invalid gain
//! descriptions are rejected at construction with a message that names the value.
//!
//! Not here: the clamp over valid inputs (`clamp`).

use nalgebra::{DMatrix, Vector6};
use tau_law::{ControlLaw, Gains, GainsError, JointReference, JointState, LawFault, Signal};

use crate::support::simple_gains;

fn in_contact_law() -> ControlLaw {
    let mut law = ControlLaw::new(&simple_gains(3.0)).expect("valid");
    let m = JointState { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::zeros() };
    let r = JointReference { q_rad: Vector6::repeat(1e-3), qd_rad_per_s: Vector6::zeros() };
    for _ in 0..10 {
        law.update(&m, Some(&r), &Vector6::zeros(), 1.0);
    }
    assert!(law.integral_nm().amax() > 0.0);
    law
}

/// (what is bad, measured, reference, feed-forward, limit scale, the signal the fault must name)
type Case = (&'static str, JointState, Option<JointReference>, Vector6<f64>, f64, Signal);

#[test]
fn non_finite_inputs_give_zero_torque_and_a_flag() {
    let ok = Vector6::repeat(0.1);
    let mut cases: Vec<Case> = Vec::new();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut v = ok;
        v[3] = bad;
        let r = JointReference { q_rad: ok, qd_rad_per_s: ok };
        cases.push(("q", JointState { q_rad: v, qd_rad_per_s: ok }, Some(r), ok, 1.0, Signal::Measured));
        cases.push(("q̇", JointState { q_rad: ok, qd_rad_per_s: v }, None, ok, 1.0, Signal::Measured));
        cases.push((
            "q_ref",
            JointState { q_rad: ok, qd_rad_per_s: ok },
            Some(JointReference { q_rad: v, qd_rad_per_s: ok }),
            ok,
            1.0,
            Signal::Reference,
        ));
        cases.push((
            "q̇_ref",
            JointState { q_rad: ok, qd_rad_per_s: ok },
            Some(JointReference { q_rad: ok, qd_rad_per_s: v }),
            ok,
            1.0,
            Signal::Reference,
        ));
        cases.push(("u_ff", JointState { q_rad: ok, qd_rad_per_s: ok }, None, v, 1.0, Signal::Feedforward));
    }
    cases.push(("limit_scale", JointState { q_rad: ok, qd_rad_per_s: ok }, None, ok, f64::NAN, Signal::LimitScale));
    for (what, m, r, ff, scale, signal) in cases {
        let mut law = in_contact_law();
        let before = law.integral_nm();
        let out = law.update(&m, r.as_ref(), &ff, scale);
        assert_eq!(out.command_nm, Vector6::zeros(), "{what}");
        assert_eq!(out.interaction_nm, Vector6::zeros(), "{what}");
        assert_eq!(out.fault, Some(LawFault::NonFiniteInput(signal)), "{what}");
        assert_eq!(law.integral_nm(), before, "{what}: state changed by a refused cycle");
        assert!(law.in_contact(), "{what}");
        assert!(out.fault.is_some_and(|f| f.to_string().contains("not finite")), "{what}");
    }
}

#[test]
fn overflowing_torque_is_refused() {
    let mut law = ControlLaw::new(&simple_gains(3.0)).expect("valid");
    let m = JointState { q_rad: Vector6::repeat(1e306), qd_rad_per_s: Vector6::repeat(-1e306) };
    let r = JointReference { q_rad: Vector6::repeat(-1e306), qd_rad_per_s: Vector6::zeros() };
    let out = law.update(&m, Some(&r), &Vector6::zeros(), 1.0);
    assert_eq!(out.fault, Some(LawFault::NonFiniteTorque));
    assert_eq!(out.command_nm, Vector6::zeros());
    assert!(out.fault.is_some_and(|f| f.to_string().contains("overflowed")));
}

fn check(gains: Gains, expected: GainsError, message: &str) {
    let error = ControlLaw::new(&gains).map(|_| ()).expect_err("must be rejected");
    assert_eq!(error, expected);
    assert!(error.to_string().contains(message), "{error} lacks {message:?}");
}

#[test]
fn invalid_gains_are_rejected_with_the_offending_value() {
    let mut g = simple_gains(1.0);
    g.l[2][7] = f64::NAN;
    check(g, GainsError::NonFinite { matrix: "L", row: 2, col: 7 }, "gain L[2][7] is not finite");
    let mut g = simple_gains(1.0);
    g.l_i[5][0] = f64::INFINITY;
    check(g, GainsError::NonFinite { matrix: "l_i", row: 5, col: 0 }, "gain l_i[5][0]");
    let mut g = simple_gains(1.0);
    g.period_s = 0.0;
    check(g, GainsError::InvalidPeriod { period_s: 0.0 }, "period_s must be a positive");
    let mut g = simple_gains(1.0);
    g.torque_nm_max[4] = -1.0;
    check(g, GainsError::InvalidTorqueLimit { joint: 4, value: -1.0 }, "torque_nm_max[4]");
    // A zero limit is refused too: the drive could never be commanded (a `>=` there would pass it).
    let mut g = simple_gains(1.0);
    g.torque_nm_max[3] = 0.0;
    check(g, GainsError::InvalidTorqueLimit { joint: 3, value: 0.0 }, "torque_nm_max[3]");
    let mut g = simple_gains(1.0);
    g.torque_nm_max[0] = f64::NAN;
    assert!(matches!(ControlLaw::new(&g), Err(GainsError::InvalidTorqueLimit { joint: 0, .. })));

    let wrong =
        Gains::from_matrices(&DMatrix::zeros(6, 6), &DMatrix::zeros(6, 6), &DMatrix::zeros(6, 6), 1e-3, [1.0; 6]);
    assert_eq!(wrong, Err(GainsError::Shape { matrix: "L", rows: 6, cols: 6, expected_rows: 6, expected_cols: 12 }));
    assert!(wrong.is_err_and(|e| e.to_string().contains("must be 6×12")));
}

/// The stiffness scale multiplies the angle feedback only, and out-of-range scales change nothing.
#[test]
fn stiffness_scale_scales_the_angle_feedback_and_refuses_out_of_range() {
    let m = JointState { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::zeros() };
    let r = JointReference { q_rad: Vector6::repeat(1e-4), qd_rad_per_s: Vector6::zeros() };
    let first = |scale: f64| {
        let mut law = ControlLaw::new(&simple_gains(3.0)).expect("valid");
        law.set_stiffness_scale(scale).expect("in range");
        law.update(&m, Some(&r), &Vector6::zeros(), 1.0).command_nm
    };
    let (full, half) = (first(1.0), first(0.5));
    assert!(full.amax() > 0.0);
    assert!((half - full * 0.5).amax() <= 1e-12 * full.amax(), "{half:?} vs {full:?}");
    let mut law = ControlLaw::new(&simple_gains(3.0)).expect("valid");
    law.set_stiffness_scale(0.5).unwrap();
    for bad in [0.0, -0.1, 1.5, f64::NAN] {
        assert_eq!(law.set_stiffness_scale(bad), Err(0.5), "{bad}");
    }
    assert_eq!(law.stiffness_scale(), 0.5);
}
