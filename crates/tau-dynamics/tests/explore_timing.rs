#![allow(missing_docs, clippy::print_stdout)]
use std::hint::black_box;
use std::time::Instant;
use nalgebra::{Vector3, Vector6};
use tau_dynamics::*;
use tau_kinematics::{Geometry, Kinematics, Pose};

fn min_ns(mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..200 {
        let t = Instant::now();
        for _ in 0..2000 { f(); }
        best = best.min(t.elapsed().as_nanos() as f64 / 2000.0);
    }
    best
}

#[test]
fn timing() {
    let kin = Kinematics::new(Geometry::g0()).unwrap();
    let model = Dynamics::new(kin.clone(), DynamicsParams::default()).unwrap();
    let home = model.home();
    let pose = Pose::from_rpy(home.position_m + Vector3::new(0.01, -0.008, 0.012), Vector3::new(0.05, -0.08, 0.1));
    let state = State { platform: pose, twist: Vector6::new(0.05, -0.03, 0.02, 0.5, -0.3, 0.4) };
    let tau = model.equilibrium_torques(&pose).unwrap();
    let f = Vector3::new(1.0, 0.0, -2.0);
    let q = kin.inverse(&pose, &kin.home_joints()).unwrap();
    println!("ik        {:.0} ns", min_ns(|| { black_box(kin.inverse(black_box(&pose), &q).ok()); }));
    println!("arms      {:.0} ns", min_ns(|| { black_box(kin.arm_placements(black_box(&q))); }));
    println!("terms     {:.0} ns", min_ns(|| { black_box(model.equations_of_motion(black_box(&state)).ok()); }));
    println!("accel     {:.0} ns", min_ns(|| { black_box(model.accelerations(black_box(&state), &tau, &f).ok()); }));
    println!("step      {:.0} ns", min_ns(|| { black_box(model.step(black_box(&state), &tau, &f, 1e-4).ok()); }));
}
