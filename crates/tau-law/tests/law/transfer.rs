//! Free space, bumpless entry, exit and the integral remapping: what the torque is on the cycles where the
//! contact starts and ends.
//!
//! Not here: the geometry that decides entry and exit (`tau-haptics`).

use nalgebra::{Matrix6, SMatrix, SVector, Vector6};
use tau_law::{ControlLaw, JOINTS, JointReference, JointState, LawFault, STATES, Signal};

use crate::support::{designed, law, simple_gains};

fn state(q: f64, qd: f64) -> JointState {
    JointState {
        q_rad: Vector6::from_fn(|j, _| q * (1.0 + 0.1 * j as f64)),
        qd_rad_per_s: Vector6::from_fn(|j, _| qd * (1.0 - 0.1 * j as f64)),
    }
}

#[test]
fn free_space_commands_the_feedforward_only() {
    let mut ctl = ControlLaw::new(&simple_gains(3.0)).expect("valid");
    let ff = Vector6::new(0.1, -0.4, 0.9, 0.0, 2.0, -1.5);
    for k in 0..50 {
        let out = ctl.update(&state(0.01 * k as f64, 0.3), None, &ff, 1.0);
        assert_eq!(out.command_nm, ff);
        assert_eq!(out.interaction_nm, Vector6::zeros());
        assert!(out.fault.is_none() && !ctl.in_contact());
        assert_eq!(ctl.integral_nm(), Vector6::zeros());
    }
    // A feed-forward beyond the limit is clamped like every other torque.
    let out = ctl.update(&state(0.0, 0.0), None, &Vector6::repeat(7.0), 1.0);
    assert_eq!(out.command_nm, Vector6::repeat(3.0));
}

#[test]
fn entry_adds_only_the_state_feedback_of_the_penetration() {
    // The designed gains; the law first holds a contact long enough to charge its integrator, goes free, then
    // re-enters. At the entry cycle the torque must be exactly u_ff − L (x̃ − x̃_ref): no integral term, no jump
    // from the integral of the previous contact.
    let (_, design) = designed();
    let mut ctl = law(&design, 1e9);
    let ff = Vector6::from_fn(|j, _| 0.2 - 0.05 * j as f64);
    let first = JointReference { q_rad: Vector6::repeat(2e-3), qd_rad_per_s: Vector6::zeros() };
    for _ in 0..200 {
        ctl.update(&state(0.0, 0.0), Some(&first), &ff, 1.0);
    }
    assert!(ctl.integral_nm().amax() > 1e-3, "integrator not charged: {}", ctl.integral_nm().amax());
    let free = ctl.update(&state(0.0, 0.0), None, &ff, 1.0);
    assert_eq!(free.command_nm, ff);
    assert_eq!(ctl.integral_nm(), Vector6::zeros(), "exit must reset the integrator");

    let l = SMatrix::<f64, JOINTS, STATES>::from_fn(|r, c| design.l[(r, c)]);
    let measured = state(1e-3, 0.05);
    // Entry: the reference velocity equals the measured (tangential) velocity, the reference angles differ by
    // the penetration's inverse kinematics.
    let penetration = Vector6::new(2e-4, -1e-4, 5e-5, 0.0, 1e-4, -3e-4);
    let entry = JointReference { q_rad: measured.q_rad - penetration, qd_rad_per_s: measured.qd_rad_per_s };
    let out = ctl.update(&measured, Some(&entry), &ff, 1.0);
    let e: SVector<f64, STATES> = SVector::from_fn(|k, _| if k < JOINTS { 0.0 } else { penetration[k - JOINTS] });
    let expected = ff - l * e;
    let step = (out.command_nm - expected).amax();
    eprintln!("entry torque step: |u − (u_ff − L e)| = {step:.3e} N·m, penetration term {:.3e} N·m", (l * e).amax());
    assert!(step < 1e-12, "entry torque differs from feed-forward + penetration term by {step:e}");

    // With nothing to correct the entry torque is the feed-forward itself.
    let mut ctl = law(&design, 1e9);
    let at_surface = JointReference { q_rad: measured.q_rad, qd_rad_per_s: measured.qd_rad_per_s };
    let out = ctl.update(&measured, Some(&at_surface), &ff, 1.0);
    assert_eq!(out.command_nm, ff);
    assert_eq!(out.interaction_nm, Vector6::zeros());
}

#[test]
fn remapping_the_integral() {
    let mut ctl = ControlLaw::new(&simple_gains(3.0)).expect("valid");
    let r = JointReference { q_rad: Vector6::repeat(1e-3), qd_rad_per_s: Vector6::zeros() };
    for _ in 0..20 {
        ctl.update(&state(0.0, 0.0), Some(&r), &Vector6::zeros(), 1.0);
    }
    let z = ctl.integral_nm();
    assert!(z.amax() > 0.0);
    assert_eq!(ctl.remap_integral(&Matrix6::identity()), Ok(()));
    assert_eq!(ctl.integral_nm(), z);
    let keep_first = Matrix6::from_fn(|a, b| if a == 0 && b == 0 { 1.0 } else { 0.0 });
    assert_eq!(ctl.remap_integral(&keep_first), Ok(()));
    assert_eq!(ctl.integral_nm(), Vector6::new(z[0], 0.0, 0.0, 0.0, 0.0, 0.0));
    assert_eq!(ctl.remap_integral(&Matrix6::repeat(f64::NAN)), Err(LawFault::NonFiniteInput(Signal::IntegralMap)));
    assert_eq!(ctl.integral_nm(), Vector6::zeros());
}

#[test]
fn the_previous_command_is_fed_back_through_l_u_and_forgotten_in_free_space() {
    // Only l_u is non-zero: the torque beyond the feed-forward is −l_u times the last cycle's.
    let mut gains = simple_gains(5.0);
    gains.l = [[0.0; STATES]; JOINTS];
    gains.l_i = [[0.0; JOINTS]; JOINTS];
    gains.l[0][6] = 100.0; // one position gain so that the first contact cycle commands something
    gains.l_u[0][0] = 0.5;
    let mut ctl = ControlLaw::new(&gains).expect("valid");
    let ff = Vector6::repeat(0.2);
    let reference = JointReference { q_rad: Vector6::repeat(0.01), qd_rad_per_s: Vector6::zeros() };
    let rest = state(0.0, 0.0);
    let first = ctl.update(&rest, Some(&reference), &ff, 1.0);
    assert!((first.interaction_nm[0] - 1.0).abs() < 1e-12, "{:?}", first.interaction_nm);
    let second = ctl.update(&rest, Some(&reference), &ff, 1.0);
    assert!((second.interaction_nm[0] - (1.0 - 0.5 * 1.0)).abs() < 1e-12, "{:?}", second.interaction_nm);
    // Free space clears it: the next entry starts as the first did.
    ctl.update(&rest, None, &ff, 1.0);
    let again = ctl.update(&rest, Some(&reference), &ff, 1.0);
    assert_eq!(again.interaction_nm, first.interaction_nm);
}
