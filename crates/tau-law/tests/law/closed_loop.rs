//! The sign convention end to end: gains from `tau_control::design_lqi` on a TAU-like plant, the runtime law
//! in closed loop on the sampled plant (Φ, Γ).
//!
//! Not here: saturation (`anti_windup`), entry and exit (`transfer`).

use nalgebra::{DVector, SVector, Vector6};
use tau_law::{ControlLaw, Gains, JOINTS, JointReference};

use crate::support::{designed, gains, law};

/// No saturation in these tests.
const NO_LIMIT_NM: f64 = 1e9;

#[test]
fn law_reproduces_the_design_convention_cycle_by_cycle() {
    // Regulation from an initial offset, reference 0: the runtime law (integral kept as z = −l_i i) must give the
    // torques of the design's own law u = −L x̃ − l_i i, i_{t+1} = i_t + h (r_t − q_t), at every cycle.
    let (mut plant, design) = designed();
    let mut ctl = law(&design, NO_LIMIT_NM);
    plant.x = SVector::from_fn(|k, _| if k < JOINTS { 0.02 * (k as f64 - 2.0) } else { 0.01 * (1.0 + k as f64) });
    let mut x = DVector::from_column_slice(plant.x.as_slice());
    let mut i = DVector::zeros(JOINTS);
    let zero = JointReference { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::zeros() };
    let mut worst = 0.0_f64;
    for _ in 0..500 {
        let u_design = -(&design.l * &x) - &design.l_i * &i;
        let out = ctl.update(&plant.measured(), Some(&zero), &Vector6::zeros(), 1.0);
        assert!(out.fault.is_none());
        let scale = 1.0 + u_design.amax();
        for j in 0..JOINTS {
            worst = worst.max((out.command_nm[j] - u_design[j]).abs() / scale);
        }
        i += -x.rows(JOINTS, JOINTS) * design.period_s;
        plant.step(&out.command_nm);
        x = DVector::from_column_slice(plant.x.as_slice());
    }
    eprintln!("runtime law vs design law over 500 cycles: max relative torque difference {worst:.3e}");
    assert!(worst < 1e-9, "runtime law departs from the design convention by {worst:e}");
}

/// Runs the closed loop with a constant joint reference, a constant load torque `load_nm` acting on the plant
/// and a feed-forward `feedforward_nm`; returns the final plant and law.
fn run_step(
    ctl: &mut ControlLaw,
    reference: &Vector6<f64>,
    load_nm: &Vector6<f64>,
    ff: &Vector6<f64>,
    cycles: usize,
) -> (Vector6<f64>, Vector6<f64>) {
    let (mut plant, _) = designed();
    let r = JointReference { q_rad: *reference, qd_rad_per_s: Vector6::zeros() };
    for _ in 0..cycles {
        let out = ctl.update(&plant.measured(), Some(&r), ff, 1.0);
        assert!(out.fault.is_none());
        plant.step(&(out.command_nm - load_nm));
    }
    (plant.q(), plant.qd())
}

#[test]
fn step_reference_is_tracked_with_zero_steady_state_error() {
    let (_, design) = designed();
    let reference = Vector6::from_fn(|j, _| 0.01 * (j as f64 - 2.5));
    // A gravity-like load that the feed-forward compensates only to 80 %: the integrator takes the rest.
    let load_nm = Vector6::from_fn(|j, _| 0.3 * (1.0 + j as f64 * 0.1));
    let ff = load_nm * 0.8;
    let mut ctl = law(&design, NO_LIMIT_NM);
    let (q, qd) = run_step(&mut ctl, &reference, &load_nm, &ff, 3000);
    let error = (q - reference).amax();
    eprintln!("step of up to 0.025 rad with a 20 % feed-forward error: max |q − q_ref| after 3 s = {error:.3e} rad");
    assert!(error < 1e-9, "steady-state error {error:e} rad");
    assert!(qd.amax() < 1e-9, "still moving: {:e} rad/s", qd.amax());
    // At rest the integral torque supplies exactly the uncompensated load.
    let integral_error = (ctl.integral_nm() - (load_nm - ff)).amax();
    assert!(integral_error < 1e-7, "integral torque off by {integral_error:e} N·m");
}

#[test]
fn the_opposite_integral_sign_does_not_track() {
    // Sensitivity check of the test above: with l_i negated (i accumulating q − r instead of r − q) the same loop
    // does not converge, so the convergence above really depends on matching design_lqi's convention.
    let (_, design) = designed();
    let mut flipped: Gains = gains(&design, NO_LIMIT_NM);
    for row in &mut flipped.l_i {
        for v in row.iter_mut() {
            *v = -*v;
        }
    }
    let mut ctl = ControlLaw::new(&flipped).expect("valid gains");
    let reference = Vector6::repeat(0.01);
    let (q, _) = run_step(&mut ctl, &reference, &Vector6::zeros(), &Vector6::zeros(), 3000);
    let error = (q - reference).amax();
    assert!(!(error < 1e-3), "flipped integral sign still converged (error {error:e})");
    // And the design's closed loop is what we expect: stable, so the flip, not the plant, is the cause.
    assert!(design.spectral_radius < 1.0);
}
