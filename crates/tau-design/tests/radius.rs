//! The spectral radius a loaded gain set is checked by (`gains_spectral_radius`, recomputed from the gains on the
//! model's own linearization) is the one the design reported, with a transport delay and without; the loop it
//! closes with the other delay assumption is a different one.

use std::path::Path;

#[test]
fn the_radius_recomputed_from_the_gains_is_the_designs_with_and_without_a_delay() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tau.toml");
    let config = tau_config::Config::load(&path).unwrap();
    let model = tau_design::model(&config).unwrap();
    let home = model.platform_pose(&config.kinematics.geometry().home);
    // The shipped weights, and a stiffer design (torque 1e4 times cheaper) whose fast modes, which the delay
    // moves, set the radius (at the shipped weights the integral's slow mode does, with a delay and without).
    let shipped = tau_design::Weights::of(&config);
    let stiff = tau_design::Weights { r_torque: shipped.r_torque * 1e-4, r_torque_rate: 0.0, ..shipped };
    for (weights, delay) in [(shipped, 0), (stiff, 0), (stiff, 1)] {
        let weights = weights.with_delay(delay);
        let d = tau_design::design_at(&model, &home, &weights).unwrap();
        let radius = |delay| {
            tau_design::gains_spectral_radius(&d.linear, weights.period_s, &d.lqi.l, &d.lqi.l_i, &d.lqi.l_u, delay)
                .unwrap()
        };
        let (own, other) = (radius(delay), radius(1 - delay));
        assert!((own - d.lqi.spectral_radius).abs() < 1e-9, "delay {delay}: {own} vs {}", d.lqi.spectral_radius);
        eprintln!("delay {delay}, r_torque {}: radius {own}, with the other delay {other}", weights.r_torque);
        assert!((other - own).abs() > 1e-6, "delay {delay}: the other assumption closes another loop: {other}");
        assert!(own < tau_design::spectral_radius_max(weights.period_s), "delay {delay}: {own}");
    }
}
