//! Criterion benches of the nonlinear model: one evaluation of the equations of motion with the solve for the
//! acceleration, the evaluation alone, and one RK4 integration step, at a moving state inside the workspace; the
//! gravity-holding torques (the control cycle's gravity compensation) from the static terms, against the same
//! torques from the whole equations of motion at rest as they were computed before `Dynamics::statics`.
//!
//! Not here: timing assertions (medians go to the report and `docs/modelling.md`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Vector3, Vector6};
use tau_dynamics::{Dynamics, DynamicsError, DynamicsParams, State};
use tau_kinematics::{Geometry, Kinematics, Pose};

fn benches(c: &mut Criterion) {
    let model =
        Dynamics::new(Kinematics::new(Geometry::g0()).expect("G0"), DynamicsParams::default()).expect("defaults");
    let home = model.home();
    let pose = Pose::from_rpy(home.position_m + Vector3::new(0.01, -0.008, 0.012), Vector3::new(0.05, -0.08, 0.1));
    let state = State { platform: pose, twist: Vector6::new(0.05, -0.03, 0.02, 0.5, -0.3, 0.4) };
    let tau = model.equilibrium_torques(&pose).expect("reachable");
    let f = Vector3::new(1.0, 0.0, -2.0);

    c.bench_function("eom_accelerations", |b| {
        b.iter(|| model.accelerations(black_box(&state), black_box(&tau), black_box(&f)))
    });
    c.bench_function("eom_terms_only", |b| b.iter(|| model.equations_of_motion(black_box(&state))));
    c.bench_function("statics_only", |b| b.iter(|| model.statics(black_box(&pose))));
    c.bench_function("equilibrium_torques", |b| b.iter(|| model.equilibrium_torques(black_box(&pose))));
    c.bench_function("equilibrium_torques_from_full_eom", |b| {
        b.iter(|| -> Result<Vector6<f64>, DynamicsError> {
            let eom = model.equations_of_motion(&State::at_rest(*black_box(&pose)))?;
            eom.inverse_jacobian.transpose().lu().solve(&eom.gravity).ok_or(DynamicsError::ParallelSingular)
        })
    });
    c.bench_function("step_rk4", |b| {
        b.iter(|| model.step(black_box(&state), black_box(&tau), black_box(&f), black_box(1e-4)))
    });
}

criterion_group!(dynamics, benches);
criterion_main!(dynamics);
