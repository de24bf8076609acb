//! Proof that the rendering cycle does not allocate: a counting global allocator, armed on this thread only,
//! around 10 000 cycles of measurement → collision → contact logic → reference (projection, IK, inverse
//! Jacobian) → control law, along a path through free space, a wall, a corner, releases and the boundary.
//!
//! Not here: what the cycle computes (`tests/haptics`).

mod common;

use nalgebra::Vector6;
use tau_haptics::{ContactConfig, ContactMode, Renderer, WallSet};
use tau_law::{JointReference, JointState};

#[global_allocator]
static GLOBAL: tau_testkit::CountingAllocator = tau_testkit::CountingAllocator;

/// What the path went through, to show the counted cycles covered every branch.
#[derive(Default, Debug)]
struct Coverage {
    contact_cycles: usize,
    corner_cycles: usize,
    boundary_cycles: usize,
    entries: usize,
    releases: usize,
    remaps: usize,
    faults: usize,
}

/// The loop's state: renderer, law, last interaction torque.
struct Loop {
    kin: tau_kinematics::Kinematics,
    renderer: Renderer,
    law: tau_law::ControlLaw,
    interaction_nm: Vector6<f64>,
}

impl Loop {
    fn cycle(&mut self, k: usize, coverage: &mut Coverage) {
        let boundary = WallSet::of(&[2, 3, 4, 5, 6, 7]);
        let gravity_nm = Vector6::new(0.0, 0.12, 0.0, 0.12, 0.0, 0.2);
        let (tcp, twist) = common::scripted(k);
        let Some(m) = common::measure(&self.kin, &tcp, &twist) else {
            coverage.faults += 1;
            return;
        };
        let out = self.renderer.step(&self.kin, &m, &self.interaction_nm);
        if let Some(map) = out.integral_projector {
            coverage.remaps += 1;
            if self.law.remap_integral(&map).is_err() {
                coverage.faults += 1;
            }
        }
        let reference = out.reference.map(|r| JointReference { q_rad: r.q_rad, qd_rad_per_s: r.qd_rad_per_s });
        let measured = JointState { q_rad: m.q_rad, qd_rad_per_s: m.qd_rad_per_s };
        let torques = self.law.update(&measured, reference.as_ref(), &gravity_nm, 1.0);
        self.interaction_nm = torques.interaction_nm;
        coverage.contact_cycles += usize::from(out.mode == ContactMode::Contact);
        coverage.corner_cycles += usize::from(out.contact.len() >= 2);
        coverage.boundary_cycles += usize::from(!out.contact.intersection(boundary).is_empty());
        coverage.entries += out.entered.len();
        coverage.releases += out.released.len();
        coverage.faults += usize::from(out.error.is_some() || torques.fault.is_some());
    }
}

#[test]
fn ten_thousand_cycles_allocate_nothing() {
    let renderer = Renderer::new(common::environment(), ContactConfig::default()).expect("config");
    let mut lp =
        Loop { kin: common::kinematics(), renderer, law: common::control_law(), interaction_nm: Vector6::zeros() };
    let mut coverage = Coverage::default();

    // The counter works: one armed allocation is seen.
    let (probe, seen) = tau_testkit::count_allocations(|| std::hint::black_box(Box::new(1_u64)));
    drop(probe);
    assert_eq!(seen, 1, "the counting allocator missed an allocation");

    // Warm-up: free space and the first contact.
    for k in 0..1500 {
        lp.cycle(k, &mut Coverage::default());
    }
    lp.renderer.reset();
    lp.law.reset();
    lp.interaction_nm = Vector6::zeros();

    let ((), allocations) = tau_testkit::count_allocations(|| {
        for k in 0..10_000 {
            lp.cycle(k, &mut coverage);
        }
    });

    eprintln!("10 000 cycles: {allocations} allocations; {coverage:?}");
    assert_eq!(allocations, 0, "the cycle allocated");
    assert_eq!(coverage.faults, 0, "{coverage:?}");
    assert!(
        coverage.contact_cycles > 3000 && coverage.corner_cycles > 100 && coverage.boundary_cycles > 100,
        "{coverage:?}"
    );
    assert!(coverage.entries >= 3 && coverage.releases >= 3 && coverage.remaps >= 1, "{coverage:?}");
}
