//! Proof that the rendering cycle does not allocate: a counting global allocator, armed on this thread only,
//! around 10 000 cycles of measurement → collision → contact logic → reference (projection, IK, inverse
//! Jacobian) → control law, along a path through free space, a wall, a corner, releases and the boundary.
//!
//! The only `unsafe` in the crate's tests is the allocator below, which delegates to the system allocator.
//!
//! Not here: what the cycle computes (`tests/haptics`).

#![allow(unsafe_code)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Vector6;
use tau_haptics::{ContactConfig, Mode, Renderer, WallSet};
use tau_law::{JointReference, JointState};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if ARMED.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: every method forwards its arguments unchanged to `System`, which upholds the `GlobalAlloc` contract.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        let reference = out.reference.map(|r| JointReference { q_rad: r.q_rad, q_dot_rad_s: r.q_dot_rad_s });
        let measured = JointState { q_rad: m.q_rad, q_dot_rad_s: m.q_dot_rad_s };
        let torques = self.law.update(&measured, reference.as_ref(), &gravity_nm, 1.0);
        self.interaction_nm = torques.interaction_nm;
        coverage.contact_cycles += usize::from(out.mode == Mode::Contact);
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
    ARMED.with(|a| a.set(true));
    let probe = std::hint::black_box(Box::new(1_u64));
    ARMED.with(|a| a.set(false));
    drop(probe);
    assert_eq!(ALLOCATIONS.swap(0, Ordering::Relaxed), 1, "the counting allocator missed an allocation");

    // Warm-up: free space and the first contact.
    for k in 0..1500 {
        lp.cycle(k, &mut Coverage::default());
    }
    lp.renderer.reset();
    lp.law.reset();
    lp.interaction_nm = Vector6::zeros();

    ARMED.with(|a| a.set(true));
    for k in 0..10_000 {
        lp.cycle(k, &mut coverage);
    }
    ARMED.with(|a| a.set(false));
    let allocations = ALLOCATIONS.load(Ordering::Relaxed);

    eprintln!("10 000 cycles: {allocations} allocations; {coverage:?}");
    assert_eq!(allocations, 0, "the cycle allocated");
    assert_eq!(coverage.faults, 0, "{coverage:?}");
    assert!(
        coverage.contact_cycles > 3000 && coverage.corner_cycles > 100 && coverage.boundary_cycles > 100,
        "{coverage:?}"
    );
    assert!(coverage.entries >= 3 && coverage.releases >= 3 && coverage.remaps >= 1, "{coverage:?}");
}
