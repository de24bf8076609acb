//! Validation of the linear model against the nonlinear one (thesis §4.1.2): the same torque pulse on joint 6
//! (the most loaded joint) from the same equilibrium, at two sizes, and the joint-angle error over time.
//!
//! Not here: the linearization's own checks (`linearization.rs`).

mod common;

use common::*;
use tau_dynamics::{LinearizeOptions, Pulse, ValidationReport, linearize, validate_linear};

fn run(magnitude_nm: f64) -> ValidationReport {
    let model = model();
    let lin = linearize(&model, &model.home(), &LinearizeOptions::default()).expect("home is an equilibrium");
    // 20 ms pulse, 0.2 s horizon, 0.1 ms steps.
    let report = validate_linear(&model, &lin, &Pulse::on_joint(6, magnitude_nm, 0.02, 0.2, 1e-4))
        .expect("stays in the workspace");
    eprintln!(
        "pulse {magnitude_nm} N·m on joint 6, 20 ms, 0.2 s: max error {:.3e} rad, RMS {:.3e} rad, response {:.3e} rad, relative {:.3e}",
        report.max_error_rad,
        report.rms_error_rad,
        report.max_response_rad,
        report.relative_error()
    );
    report
}

#[test]
fn linear_model_holds_for_small_pulses_and_degrades_with_size() {
    let small = run(0.01);
    let large = run(0.1);
    assert_eq!(small.time_s.len(), 2001);
    assert_eq!(small.q_nonlinear_rad.len(), small.q_linear_rad.len());
    assert!(small.rms_error_rad <= small.max_error_rad);
    // Small pulse (5 % of joint 6's holding torque): the linear model is within 0.5 % of the response.
    assert!(small.relative_error() < 5e-3, "{:e}", small.relative_error());
    // The error is second order in the pulse: ten times the pulse gives about a hundred times the error
    // (asserted: more than 30 times), and the relative error grows with the pulse.
    let growth = large.max_error_rad / small.max_error_rad;
    assert!(growth > 30.0, "error growth {growth}");
    assert!(large.relative_error() > 5.0 * small.relative_error());
    // Both start at the same equilibrium.
    assert_eq!(small.q_nonlinear_rad[0], small.q_linear_rad[0]);
}

#[test]
fn bad_pulses_are_rejected() {
    let model = model();
    let lin = linearize(&model, &model.home(), &LinearizeOptions::default()).expect("equilibrium");
    for pulse in [
        Pulse::on_joint(6, 0.01, 0.02, 0.2, 0.0),
        Pulse::on_joint(6, f64::NAN, 0.02, 0.2, 1e-4),
        Pulse::on_joint(6, 0.01, 0.02, 0.0, 1e-4),
    ] {
        assert!(matches!(
            validate_linear(&model, &lin, &pulse),
            Err(tau_dynamics::DynamicsError::InvalidArgument { .. })
        ));
    }
}
