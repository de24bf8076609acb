//! The simulation path allocates nothing: a counting global allocator (per thread) around thousands of
//! evaluations and integration steps after warm-up.
//!
//! Not here: timing (the criterion bench).

mod common;

use common::*;
use nalgebra::{Vector3, Vector6};
use tau_dynamics::State;

#[global_allocator]
static GLOBAL: tau_testkit::CountingAllocator = tau_testkit::CountingAllocator;

#[test]
fn evaluation_and_steps_do_not_allocate() {
    let model = model();
    let pose = pose_near_home(&model, [0.01, -0.008, 0.012], [0.05, -0.08, 0.1]);
    let tau = model.equilibrium_torques(&pose).expect("reachable") + Vector6::from_element(0.01);
    let f = Vector3::new(0.5, 0.0, -1.0);
    let mut state = State { platform: pose, twist: Vector6::new(0.02, -0.01, 0.01, 0.2, -0.1, 0.1) };
    state = model.step(&state, &tau, &f, 1e-4).expect("warm-up");
    let (_, allocations) = tau_testkit::count_allocations(|| {
        for _ in 0..5000 {
            state = model.step(&state, &tau, &f, 1e-4).expect("stays in the workspace");
            let eom = model.equations_of_motion(&state).expect("regular");
            std::hint::black_box(eom.twist_rate(&tau, &f).expect("regular"));
        }
        state
    });
    assert_eq!(allocations, 0, "allocations on the simulation path");
}
