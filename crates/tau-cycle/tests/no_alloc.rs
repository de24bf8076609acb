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
    let _ = run_without_allocating(cycle, &kin);
}

/// The shipped controller: the committed gain file's delay-aware law and the Kalman observer, built as the daemon
/// builds it.
#[test]
fn ten_thousand_cycles_of_the_shipped_controller_allocate_nothing() {
    let (setup, cycle) = shipped_cycle(None);
    assert!(
        setup.gains.law.l_u.iter().flatten().any(|v| *v != 0.0),
        "the shipped design feeds back the previous command"
    );
    let _ = run_without_allocating(cycle, &setup.config.kinematics);
}

/// The shipped controller with a gain schedule (3 × 3 × 3 designs over the workspace box) blended every cycle at
/// the measured position: the blend allocates nothing either.
#[test]
fn ten_thousand_scheduled_cycles_allocate_nothing() {
    let (setup, cycle) = shipped_cycle(Some(3));
    let cycle = run_without_allocating(cycle, &setup.config.kinematics);
    // The blend was in force: away from the operating point the gains are not the operating point's.
    let designed = nalgebra::Matrix6::from_fn(|r, c| setup.gains.law.l[r][6 + c]);
    let change = (cycle.law().designed_angle_gain_nm_per_rad() - designed).norm() / designed.norm();
    assert!(change > 1e-4, "the scheduled gains stayed the operating point's (relative change {change:.2e})");
}

/// The committed configuration and gains, as the daemon and the co-simulator load them, and the wall cycle built
/// from them (with a freshly designed schedule of `schedule` points per axis).
fn shipped_cycle(schedule: Option<u32>) -> (tau_setup::Setup, Cycle) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tau.toml");
    let setup = tau_setup::Setup::load(&root).expect("configuration and gains");
    let mut tuning = setup.gains.clone();
    if let Some(points) = schedule {
        let designed = tau_setup::schedule::design(&setup.config, points).expect("schedule");
        tuning.schedule = Some(std::sync::Arc::new(designed));
    }
    let kin = setup.config.kinematics.clone();
    let ws = kin.geometry().workspace.clone();
    let model = Dynamics::new(kin.clone(), setup.config.dynamics.clone()).unwrap();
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
    (setup, cycle)
}

fn run_without_allocating(mut cycle: Cycle, kin: &Kinematics) -> Cycle {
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
    cycle
}
