//! The loop-facing kinematics (IK, warm-started FK with its health report, Jacobians) allocate nothing: a
//! counting global allocator watches 10 000 cycles of a moving pose.
//!
//! Not here: the whole control cycle's allocation test (it lives with the daemon's loop).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Vector3;
use tau_kinematics::{Geometry, Kinematics, Pose};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

#[allow(unsafe_code)]
// SAFETY: forwards to the system allocator; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ten_thousand_cycles_allocate_nothing() {
    let kin = Kinematics::new(Geometry::g0()).unwrap();
    let home = kin.geometry().home;
    let mut previous = home;
    let mut q = kin.home_joints();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut checksum = 0.0;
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
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(checksum.is_finite());
    assert_eq!(after - before, 0, "the kinematics allocated {} times in 10 000 cycles", after - before);
}
