//! The simulation path allocates nothing: a counting global allocator (per thread) around thousands of
//! evaluations and integration steps after warm-up.
//!
//! Not here: timing (the criterion bench).

#![allow(unsafe_code)] // The counting allocator forwards to `System`; nothing else is unsafe.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use common::*;
use nalgebra::{Vector3, Vector6};
use tau_dynamics::State;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

struct Counting;

// SAFETY: forwards every call unchanged to the system allocator; the counter is a const-initialised
// thread-local `Cell`, which needs no allocation.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

#[test]
fn evaluation_and_steps_do_not_allocate() {
    let model = model();
    let pose = pose_near_home(&model, [0.01, -0.008, 0.012], [0.05, -0.08, 0.1]);
    let tau = model.equilibrium_torques(&pose).expect("reachable") + Vector6::from_element(0.01);
    let f = Vector3::new(0.5, 0.0, -1.0);
    let mut state = State { platform: pose, twist: Vector6::new(0.02, -0.01, 0.01, 0.2, -0.1, 0.1) };
    state = model.step(&state, &tau, &f, 1e-4).expect("warm-up");
    let before = ALLOCATIONS.with(Cell::get);
    for _ in 0..5000 {
        state = model.step(&state, &tau, &f, 1e-4).expect("stays in the workspace");
        let eom = model.equations_of_motion(&state).expect("regular");
        std::hint::black_box(eom.twist_rate(&tau, &f).expect("regular"));
    }
    let after = ALLOCATIONS.with(Cell::get);
    assert_eq!(after - before, 0, "allocations on the simulation path");
}
