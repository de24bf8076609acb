//! Criterion benches of the loop's kinematics: IK (closed form), FK warm-started from the previous cycle's pose
//! (1 ms of motion away at 0.1 m/s and 1 rad/s), and the Jacobians.
//!
//! Not here: timing assertions (medians are reported in `docs/performance.md`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use tau_kinematics::{Geometry, Kinematics, Pose};

fn benches(c: &mut Criterion) {
    let kin = Kinematics::new(Geometry::g0()).expect("G0");
    let home = kin.geometry().home;
    // A pose inside the cube and the pose one 1 ms cycle earlier (0.1 m/s, 1 rad/s).
    let pose = Pose::from_rpy(home.position_m + Vector3::new(0.01, -0.008, 0.012), Vector3::new(0.05, -0.08, 0.1));
    let previous = Pose::new(
        pose.position_m - Vector3::new(1e-4, 0.0, 0.0),
        UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, -1e-3)) * pose.orientation,
    );
    let q = kin.inverse(&pose, &kin.home_joints()).expect("reachable");

    c.bench_function("ik_closed_form", |b| b.iter(|| kin.inverse(black_box(&pose), black_box(&q))));
    c.bench_function("fk_warm_start_1ms", |b| b.iter(|| kin.forward(black_box(&q), black_box(&previous))));
    c.bench_function("fk_cold_start_home", |b| b.iter(|| kin.forward(black_box(&q), black_box(&home))));
    c.bench_function("jacobians_forward", |b| b.iter(|| kin.forward_jacobian(black_box(&pose), black_box(&q))));
    c.bench_function("jacobians_inverse", |b| b.iter(|| kin.inverse_jacobian(black_box(&pose), black_box(&q))));
}

criterion_group!(kinematics, benches);

/// Reference costs of the decompositions the loop avoids (why the condition number is not on its path).
fn decompositions(c: &mut Criterion) {
    let m = nalgebra::Matrix6::<f64>::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 + if i == j { 10.0 } else { 0.0 });
    let g = m.transpose() * m;
    c.bench_function("nalgebra_symmetric_eigenvalues_6x6", |b| b.iter(|| black_box(&g).symmetric_eigenvalues()));
    c.bench_function("nalgebra_singular_values_6x6", |b| b.iter(|| black_box(&m).singular_values()));
    c.bench_function("nalgebra_lu_inverse_6x6", |b| b.iter(|| black_box(&m).lu().try_inverse()));
}
criterion_group!(reference, decompositions);
criterion_main!(kinematics, reference);
