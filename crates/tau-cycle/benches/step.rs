//! Criterion bench of one whole control cycle as the daemon runs it, with the shipped controller (the committed
//! gain file's delay-aware law and the Kalman observer): observer update, FK warm start, rendering, gravity
//! compensation, law and clamp; in free space and 0.2 mm into a wall, and there with a 3 × 3 × 3 gain schedule
//! blended every cycle.
//!
//! Not here: timing assertions; the medians are reported in docs/performance.md with this command.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use tau_cycle::{Cycle, EstimatorKind};
use tau_dynamics::Dynamics;
use tau_haptics::{ContactConfig, Wall};
use tau_kinematics::Pose;

fn step(c: &mut Criterion) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tau.toml");
    // As the daemon and the co-simulator load it: the configuration and its hash-checked gain file.
    let setup = tau_setup::Setup::load(&root).expect("configuration and gains");
    let (config, tuning) = (&setup.config, setup.gains.clone());
    let kin = config.kinematics.clone();
    let home = kin.geometry().home;
    let wall = Wall::new(home.position_m + Vector3::new(0.01, 0.0, 0.0), -Vector3::x()).expect("wall");
    let mut scheduled = tuning.clone();
    scheduled.schedule = Some(std::sync::Arc::new(tau_setup::schedule::design(config, 3).expect("schedule")));
    for (name, depth_m, tuning) in [
        ("step_free", -0.002, &tuning),
        ("step_contact_wall", 0.0002, &tuning),
        ("step_contact_wall_scheduled", 0.0002, &scheduled),
    ] {
        let model = Dynamics::new(kin.clone(), config.dynamics.clone()).expect("model");
        let mut cycle = Cycle::build(
            model,
            &[wall],
            ContactConfig::default(),
            tuning,
            EstimatorKind::Observer,
            &kin.home_joints(),
            &home,
        )
        .expect("cycle");
        let tool = Pose::new(home.position_m + Vector3::new(0.01 + depth_m, 0.002, -0.003), home.orientation);
        let q = kin.inverse(&tool, &kin.home_joints()).expect("reachable");
        // Into contact first (the entry threshold is 0.1 mm), then measure the steady cycle.
        for _ in 0..5 {
            cycle.step(&q, 1.0);
        }
        c.bench_function(name, |b| b.iter(|| black_box(cycle.step(black_box(&q), 1.0)).torques_nm));
    }
}

criterion_group!(benches, step);
criterion_main!(benches);
