//! The one clamp: for any inputs and any sequence of cycles, every commanded torque is finite and within
//! `limit_scale · torque_nm_max`, and the integral bound holds.
//!
//! Not here: which inputs are refused (`faults`).

use nalgebra::Vector6;
use proptest::prelude::*;
use tau_law::{ControlLaw, Gains, JOINTS, JointReference, JointState, STATES};

use crate::support::simple_gains;

fn vector(range: f64) -> impl Strategy<Value = Vector6<f64>> {
    prop::array::uniform6(-range..=range).prop_map(Vector6::from)
}

/// Random full gain matrices (not a design: the clamp must hold for any gains).
fn random_gains() -> impl Strategy<Value = Gains> {
    (
        prop::collection::vec(-2e3..=2e3_f64, JOINTS * STATES),
        prop::collection::vec(-2e4..=2e4_f64, JOINTS * JOINTS),
        prop::collection::vec(-2.0..=2.0_f64, JOINTS * JOINTS),
        prop::array::uniform6(0.01..=5.0_f64),
    )
        .prop_map(|(l, l_i, l_u, limits)| Gains {
            l: std::array::from_fn(|r| std::array::from_fn(|c| l[r * STATES + c])),
            l_i: std::array::from_fn(|r| std::array::from_fn(|c| l_i[r * JOINTS + c])),
            l_u: std::array::from_fn(|r| std::array::from_fn(|c| l_u[r * JOINTS + c])),
            period_s: 1e-3,
            torque_nm_max: limits,
        })
}

#[derive(Clone, Debug)]
struct Cycle {
    q: Vector6<f64>,
    qd: Vector6<f64>,
    reference: Option<(Vector6<f64>, Vector6<f64>)>,
    ff: Vector6<f64>,
    limit_scale: f64,
}

fn cycle() -> impl Strategy<Value = Cycle> {
    (vector(1.0), vector(20.0), prop::option::weighted(0.8, (vector(1.0), vector(20.0))), vector(10.0), -0.5..=1.5_f64)
        .prop_map(|(q, qd, reference, ff, limit_scale)| Cycle { q, qd, reference, ff, limit_scale })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn every_torque_is_within_the_scaled_limit(gains in random_gains(), cycles in prop::collection::vec(cycle(), 1..40)) {
        let mut law = ControlLaw::new(&gains).expect("valid");
        let limits = Vector6::from(gains.torque_nm_max);
        for c in &cycles {
            let reference = c.reference.map(|(q_rad, qd_rad_per_s)| JointReference { q_rad, qd_rad_per_s });
            let out = law.update(&JointState { q_rad: c.q, qd_rad_per_s: c.qd }, reference.as_ref(), &c.ff, c.limit_scale);
            prop_assert!(out.fault.is_none());
            let scale = c.limit_scale.clamp(0.0, 1.0);
            for j in 0..JOINTS {
                let limit = scale * limits[j];
                prop_assert!(out.command_nm[j].is_finite());
                prop_assert!(out.command_nm[j].abs() <= limit, "joint {j}: {} > {limit}", out.command_nm[j]);
                prop_assert_eq!(out.interaction_nm[j], out.command_nm[j] - c.ff[j]);
                // In contact the integrator never stores more than the drive can deliver beyond the
                // feed-forward; in free space it is zero.
                let z = law.integral_nm()[j];
                if c.reference.is_some() {
                    prop_assert!((c.ff[j] + z).abs() <= limit + 1e-12 * (1.0 + c.ff[j].abs()), "joint {j}: u_ff + z = {}", c.ff[j] + z);
                } else {
                    prop_assert_eq!(z, 0.0);
                }
            }
        }
    }
}

#[test]
fn limit_scale_scales_the_clamp() {
    let mut law = ControlLaw::new(&simple_gains(2.0)).expect("valid");
    let m = JointState { q_rad: Vector6::zeros(), qd_rad_per_s: Vector6::zeros() };
    let ff = Vector6::repeat(5.0);
    for (scale, expected) in [(0.0, 0.0), (0.25, 0.5), (1.0, 2.0), (3.0, 2.0), (-1.0, 0.0)] {
        let out = law.update(&m, None, &ff, scale);
        assert_eq!(out.command_nm, Vector6::repeat(expected), "limit_scale {scale}");
    }
}
