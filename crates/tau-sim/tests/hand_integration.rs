//! The plant integrates a moving, damped hand to the scheme's fourth order: the hand's force is evaluated at every
//! RK4 stage at the stage's time and TCP, a force step at a step boundary belongs to the next step, and the
//! target's velocity is the first segment's from the first waypoint on. Held over each step, as it was, the
//! error shrank only in proportion to the step (10 steps per 1 ms period differed from 40 by 1.8e-4 rad in the
//! release scenario). And [`substeps_for`]'s choice of the step.

use nalgebra::Vector6;
use tau_dynamics::{Dynamics, DynamicsParams, State};
use tau_kinematics::{Geometry, Kinematics};
use tau_sim::{ForceProfile, Hand, Plant, PlantSettings, Realism, SpringHand, Trajectory, substeps_for};

fn model() -> Dynamics {
    Dynamics::new(Kinematics::new(Geometry::g0()).unwrap(), DynamicsParams::default()).unwrap()
}

/// A hand that grips the tool with a spring and damper and drags it along waypoints from t = 0, and pushes with a
/// 5 N step at 0.1 s (on a period boundary).
fn hand(model: &Dynamics) -> Hand {
    let home = model.tcp_pose(&model.home()).position_m;
    let at = |t: f64, dx: f64, dy: f64| [t, home.x + dx, home.y + dy, home.z];
    Hand {
        force: vec![ForceProfile::Step { force_n: [0.0, 0.0, -5.0], at_s: 0.1 }],
        spring: Some(SpringHand {
            stiffness_n_per_m: 1000.0,
            damping_n_s_per_m: 20.0,
            target: Trajectory { waypoints: vec![at(0.0, 0.0, 0.0), at(0.1, 0.01, 0.0), at(0.2, 0.01, 0.01)] },
        }),
    }
}

/// The joint angles after 0.25 s of holding torques, with `substeps` RK4 steps per 1 ms period.
fn joints_after(substeps: u32) -> Vector6<f64> {
    let model = model();
    let hand = hand(&model);
    let hold = model.equilibrium_torques(&model.home()).unwrap();
    let settings = PlantSettings {
        period_s: 1e-3,
        substeps,
        counts_per_rev: [81_920.0; 6],
        torque_nm_max: [1.5; 6],
        realism: Realism { quantization: false, transport_delay: false, torque_saturation: false },
    };
    let mut plant = Plant::new(model.clone(), settings, State::at_rest(model.home()), hand);
    for _ in 0..250 {
        plant.advance(&hold).unwrap();
    }
    plant.joints().unwrap().0
}

#[test]
fn a_moving_damped_hand_is_integrated_to_fourth_order() {
    let reference = joints_after(40);
    let (one, two) = ((joints_after(1) - reference).amax(), (joints_after(2) - reference).amax());
    eprintln!("joint error against 40 steps per period: 1 step {one:.3e} rad, 2 steps {two:.3e} rad");
    // Order 4 halves the step for 1/16 of the error; first order would give 1/2.
    assert!(two < one / 10.0, "halving the step: {one:e} -> {two:e}");
    // And one step per period is far below one encoder count (7.7e-5 rad).
    assert!(one < 1e-7, "{one:e}");
    let moved = (reference - model().joints(&model().home()).unwrap()).amax();
    assert!(moved > 1e-2, "the hand moved the tool: {moved:e} rad");
}

#[test]
fn the_step_is_one_period_up_to_1_ms_and_finer_for_a_stiff_or_damped_hand() {
    let grip = |k: f64, c: f64| Hand {
        force: vec![],
        spring: Some(SpringHand {
            stiffness_n_per_m: k,
            damping_n_s_per_m: c,
            target: Trajectory { waypoints: vec![] },
        }),
    };
    assert_eq!(substeps_for(1e-3, 1, &Hand::default()), 1);
    assert_eq!(substeps_for(5e-4, 1, &grip(1000.0, 20.0)), 1);
    assert_eq!(substeps_for(2e-3, 1, &Hand::default()), 2, "the step stays at or below 1 ms");
    assert_eq!(substeps_for(1e-3, 7, &Hand::default()), 7, "what the scenario asks for, if more");
    assert_eq!(substeps_for(1e-3, 1, &grip(1e6, 0.0)), 10, "√(1e4 / 1e6) of 1 ms");
    assert_eq!(substeps_for(1e-3, 1, &grip(1e5, 1e3)), 10, "100 / 1e3 of 1 ms");
    assert_eq!(substeps_for(1e-3, 1, &grip(1e4, 100.0)), 1, "the reference hand itself");
}
