//! The whole control cycle (estimator, FK, rendering, gravity compensation, law) allocates nothing: a counting
//! global allocator watches 10 000 cycles of a tool pushed into a wall and pulled out again.
//!
//! Not here: the daemon's loop around the cycle (its own zero-allocation test is in `taud`).

use nalgebra::Vector3;
use tau_cycle::{Cycle, EstimatorKind, VelocityEstimator};
use tau_dynamics::{Dynamics, DynamicsParams};
use tau_haptics::{ContactConfig, ContactMode, Environment, Renderer, Wall};
use tau_kinematics::{Geometry, Kinematics, Pose};
use tau_law::{ControlLaw, Gains};

#[global_allocator]
static GLOBAL: tau_testkit::CountingAllocator = tau_testkit::CountingAllocator;

#[test]
fn ten_thousand_cycles_allocate_nothing() {
    let kin = Kinematics::new(Geometry::g0()).unwrap();
    let ws = kin.geometry().workspace.clone();
    let model = Dynamics::new(kin.clone(), DynamicsParams::default()).unwrap();
    let wall = Wall::new(ws.center_m + Vector3::new(0.01, 0.0, 0.0), -Vector3::x()).unwrap();
    let renderer = Renderer::new(Environment::new(&[wall], &ws).unwrap(), ContactConfig::default()).unwrap();
    let mut gains =
        Gains { l: [[0.0; 12]; 6], l_i: [[0.0; 6]; 6], l_u: [[0.0; 6]; 6], period_s: 1e-3, torque_nm_max: [1.5; 6] };
    for j in 0..6 {
        (gains.l[j][j], gains.l[j][6 + j], gains.l_i[j][j]) = (2.0, 800.0, -2e4);
    }
    let cycle = Cycle::new(model, renderer, ControlLaw::new(&gains).unwrap(), VelocityEstimator::new(100.0, 1e-3));
    run_without_allocating(cycle, &kin);
}

/// The shipped controller: the committed gain file's delay-aware law and the Kalman observer, built as the daemon
/// builds it.
#[test]
fn ten_thousand_cycles_of_the_shipped_controller_allocate_nothing() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tau.toml");
    // As the daemon and the co-simulator load it: the configuration and its hash-checked gain file.
    let setup = tau_setup::Setup::load(&root).expect("configuration and gains");
    let (config, tuning) = (&setup.config, setup.gains.clone());
    assert!(tuning.law.l_u.iter().flatten().any(|v| *v != 0.0), "the shipped design feeds back the previous command");
    let kin = config.kinematics.clone();
    let ws = kin.geometry().workspace.clone();
    let model = Dynamics::new(kin.clone(), config.dynamics.clone()).unwrap();
    let wall = Wall::new(ws.center_m + Vector3::new(0.01, 0.0, 0.0), -Vector3::x()).unwrap();
    let home = kin.geometry().home;
    let cycle = Cycle::build(
        model,
        &[wall],
        ContactConfig::default(),
        &tuning,
        EstimatorKind::Observer,
        &kin.home_joints(),
        &home,
    )
    .expect("cycle");
    run_without_allocating(cycle, &kin);
}

fn run_without_allocating(mut cycle: Cycle, kin: &Kinematics) {
    let home = kin.geometry().home;
    let (mut contacts, mut checksum) = (0, 0.0);
    let ((), allocations) = tau_testkit::count_allocations(|| {
        for i in 0..10_000 {
            // The tool moves back and forth through the wall plane at x = +10 mm (±4 mm, 1 Hz).
            let t = i as f64 * 1e-3;
            let tool = Pose::from_rpy(
                home.position_m + Vector3::new(0.01 + 0.004 * (std::f64::consts::TAU * t).sin(), 0.002, -0.003),
                Vector3::zeros(),
            );
            let q = kin.inverse(&tool, &kin.home_joints()).unwrap();
            let out = cycle.step(&q, 1.0);
            contacts += usize::from(out.mode() == ContactMode::Contact);
            checksum += out.torques_nm.sum();
        }
    });
    assert!(checksum.is_finite());
    assert!(contacts > 1000 && contacts < 9000, "the run visits both modes: {contacts} contact cycles");
    assert_eq!(allocations, 0, "the cycle allocated {allocations} times in 10 000 cycles");
}
