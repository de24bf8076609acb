//! Anti-windup under saturation: conditional integration per joint and the bound `|u_ff + z| ≤ limit`.
//!
//! Not here: the clamp itself over random inputs (`clamp`).

use nalgebra::{SVector, Vector6};
use tau_law::{ControlLaw, JOINTS, JointReference, JointState, STATES, Saturation};

use crate::support::{designed, law};

#[test]
fn integrator_stays_bounded_and_stops_while_the_joints_are_blocked() {
    // The user holds the tool rigidly (q = 0, q̇ = 0) while the reference is 0.1 rad away: every torque saturates.
    let (_, design) = designed();
    let limit_nm = 0.5;
    let ff = Vector6::from_fn(|j, _| 0.05 * (j as f64 - 2.5));
    let held = JointState { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::zeros() };
    let r = JointReference { q_rad: Vector6::repeat(0.1), qd_rad_per_s: Vector6::zeros() };
    let mut ctl = law(&design, limit_nm);
    let mut at_4000 = Vector6::zeros();
    for cycle in 0..5000 {
        let out = ctl.update(&held, Some(&r), &ff, 1.0);
        assert!(out.saturation.iter().all(|s| *s != Saturation::Within), "cycle {cycle}: {:?}", out.saturation);
        let z = ctl.integral_nm();
        for j in 0..JOINTS {
            assert!((ff[j] + z[j]).abs() <= limit_nm + 1e-15, "cycle {cycle} joint {j}: u_ff + z = {}", ff[j] + z[j]);
        }
        if cycle == 3999 {
            at_4000 = z;
        }
    }
    assert_eq!(ctl.integral_nm(), at_4000, "the integrator kept moving while saturated");
    // Without saturation the same error would have wound the integral up to thousands of N·m.
    let mut unclamped = law(&design, 1e9);
    for _ in 0..5000 {
        unclamped.update(&held, Some(&r), &ff, 1.0);
    }
    assert!(unclamped.integral_nm().amax() > 1e3, "reference windup only {:e}", unclamped.integral_nm().amax());
}

/// The same law without anti-windup: `z` always integrates. Test-only comparison.
fn naive_cycle(
    design: &tau_control::LqiDesign,
    z: &mut Vector6<f64>,
    m: &JointState,
    r: &JointReference,
    limit_nm: f64,
) -> Vector6<f64> {
    let l = nalgebra::SMatrix::<f64, JOINTS, STATES>::from_fn(|a, b| design.l[(a, b)]);
    let l_i = nalgebra::Matrix6::from_fn(|a, b| design.l_i[(a, b)]);
    let e: SVector<f64, STATES> = SVector::from_fn(|k, _| {
        if k < JOINTS { m.qd_rad_per_s[k] - r.qd_rad_per_s[k] } else { m.q_rad[k - JOINTS] - r.q_rad[k - JOINTS] }
    });
    let u = (-(l * e) + *z).map(|v| v.clamp(-limit_nm, limit_nm));
    *z -= l_i * (r.q_rad - m.q_rad) * design.period_s;
    u
}

/// Peak overshoot (fraction of the step) and final error of a 0.05 rad step on every joint at a 1 N·m limit,
/// for one cycle function `law(measured, reference) -> torque`.
fn saturated_step(mut cycle: impl FnMut(&JointState, &JointReference) -> Vector6<f64>) -> (f64, f64) {
    let r = JointReference { q_rad: Vector6::repeat(0.05), qd_rad_per_s: Vector6::zeros() };
    let (mut plant, _) = designed();
    let mut overshoot = 0.0_f64;
    for _ in 0..3000 {
        let u = cycle(&plant.measured(), &r);
        plant.step(&u);
        overshoot = (0..JOINTS).map(|j| (plant.q()[j] - r.q_rad[j]) / r.q_rad[j]).fold(overshoot, f64::max);
    }
    (overshoot, (plant.q() - r.q_rad).amax())
}

#[test]
fn saturated_step_overshoots_no_more_than_without_integral_action() {
    // Deep saturation (the LQR asks for tens of N·m): the overshoot comes from the saturated state feedback
    // itself. With anti-windup the integrator adds almost nothing to it; an always-integrating one adds a lot.
    let (_, design) = designed();
    let limit_nm = 1.0;
    let mut ctl: ControlLaw = law(&design, limit_nm);
    let (ours, settled) = saturated_step(|m, r| ctl.update(m, Some(r), &Vector6::zeros(), 1.0).command_nm);

    let mut no_integral = crate::support::gains(&design, limit_nm);
    no_integral.l_i = [[0.0; JOINTS]; JOINTS];
    let mut pd = ControlLaw::new(&no_integral).expect("valid");
    let (baseline, _) = saturated_step(|m, r| pd.update(m, Some(r), &Vector6::zeros(), 1.0).command_nm);

    let mut z = Vector6::zeros();
    let (naive, _) = saturated_step(|m, r| naive_cycle(&design, &mut z, m, r, limit_nm));
    eprintln!(
        "0.05 rad step at 1 N·m: overshoot {:.2} % with anti-windup, {:.2} % without integral, {:.2} % with a naive integrator",
        ours * 100.0,
        baseline * 100.0,
        naive * 100.0
    );
    assert!(settled < 1e-6, "not settled after 3 s: {settled:e} rad");
    assert!(ours <= baseline + 0.01, "anti-windup overshoot {ours} vs {baseline} without integral");
    assert!(naive > ours + 0.2, "the naive integrator should wind up: {naive} vs {ours}");
}

/// The mirror at the lower limit, joint by joint: saturated low, a step that would push further down is not taken
/// (the integral stays exactly where it was) and a step that pulls back up is (by exactly `−l_i h (q_ref − q)`).
/// Both directions occur below: held under a reference 1 mrad down (the angle gain saturates the torque, and the
/// integral, a hundredth of the limit per step, would take many cycles to reach its own bound), and moving up fast just below the reference
/// (the damping saturates the torque low while the integral error pulls up).
#[test]
fn at_the_lower_limit_the_integrator_stops_pushing_down_and_still_pulls_back() {
    let (_, design) = designed();
    let limit_nm = 0.5;
    let l_i = nalgebra::Matrix6::from_fn(|a, b| design.l_i[(a, b)]);
    let cases = [
        (
            JointState { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::zeros() },
            JointReference { q_rad: Vector6::repeat(-1e-3), qd_rad_per_s: Vector6::zeros() },
        ),
        (
            JointState { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::repeat(20.0) },
            JointReference { q_rad: Vector6::repeat(1e-3), qd_rad_per_s: Vector6::zeros() },
        ),
    ];
    let (mut held, mut pulled) = (0, 0);
    for (measured, reference) in cases {
        let mut ctl = law(&design, limit_nm);
        for cycle in 0..50 {
            let before = ctl.integral_nm();
            let out = ctl.update(&measured, Some(&reference), &Vector6::zeros(), 1.0);
            let step = -(l_i * (reference.q_rad - measured.q_rad)) * design.period_s;
            let z = ctl.integral_nm();
            for j in 0..JOINTS {
                if out.saturation[j] != Saturation::Lower {
                    continue;
                }
                if step[j] < 0.0 {
                    assert_eq!(z[j], before[j], "cycle {cycle} joint {j}: wound further into the lower limit");
                    held += 1;
                } else if step[j] > 0.0 && (before[j] + step[j]).abs() < limit_nm {
                    assert!((z[j] - (before[j] + step[j])).abs() < 1e-15, "cycle {cycle} joint {j}: did not pull back");
                    pulled += 1;
                }
            }
        }
    }
    assert!(held > 100 && pulled > 10, "both directions exercised: {held} held, {pulled} pulled back");
}
