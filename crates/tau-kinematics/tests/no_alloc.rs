//! The loop-facing kinematics (IK, warm-started FK with its health report, Jacobians) allocate nothing: a
//! counting global allocator watches 10 000 cycles of a moving pose.
//!
//! Not here: the whole control cycle's allocation test (it lives with the daemon's loop).

use nalgebra::Vector3;
use tau_kinematics::{Geometry, Kinematics, Pose};

#[global_allocator]
static GLOBAL: tau_testkit::CountingAllocator = tau_testkit::CountingAllocator;

#[test]
fn ten_thousand_cycles_allocate_nothing() {
    let kin = Kinematics::new(Geometry::g0()).unwrap();
    let home = kin.geometry().home;
    let mut previous = home;
    let mut q = kin.home_joints();
    let mut checksum = 0.0;
    let ((), allocations) = tau_testkit::count_allocations(|| {
        for i in 0..10_000 {
            let t = i as f64 * 1e-3;
            let pose = Pose::from_rpy(
                home.position_m + Vector3::new(0.02 * (3.0 * t).sin(), 0.02 * (2.0 * t).cos() - 0.02, 0.015 * t.sin()),
                Vector3::new(0.1 * t.sin(), -0.1 * (0.5 * t).sin(), 0.05),
            );
            q = kin.inverse(&pose, &q).unwrap();
            let fk = kin.forward(&q, &previous).unwrap();
            checksum += fk.residual_m + kin.inverse_jacobian(&fk.tcp, &q).unwrap()[(0, 0)];
            previous = fk.tcp;
        }
    });
    assert!(checksum.is_finite());
    assert_eq!(allocations, 0, "the kinematics allocated {allocations} times in 10 000 cycles");
}
