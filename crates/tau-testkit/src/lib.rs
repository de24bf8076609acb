//! Test support shared by the workspace: [`CountingAllocator`], the global allocator behind every zero-allocation
//! test. It forwards to the system allocator and, on threads that armed it, counts every allocation,
//! reallocation and free.
//!
//! A test binary installs it with
//! `#[global_allocator] static GLOBAL: tau_testkit::CountingAllocator = tau_testkit::CountingAllocator;`
//! and wraps the code under test in [`count_allocations`] (or, on a thread it does not own, [`arm`] … [`events`]).
//!
//! Not here: anything linked into a non-test binary.

#![allow(unsafe_code)] // `unsafe impl GlobalAlloc`, forwarding to `System`; nothing else is unsafe.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static EVENTS: Cell<u64> = const { Cell::new(0) };
}

/// Counts one event if this thread armed the counter. Uses only `const`-initialised thread-locals without
/// destructors, which never allocate (and `try_with` cannot fail into a panic during thread teardown).
fn count() {
    let _ = ARMED.try_with(|armed| {
        if armed.get() {
            let _ = EVENTS.try_with(|e| e.set(e.get() + 1));
        }
    });
}

/// A global allocator that counts allocations, reallocations and frees on armed threads.
pub struct CountingAllocator;

// SAFETY: every method forwards its arguments unchanged to `System`, which upholds the `GlobalAlloc` contract;
// the counting touches only const-initialised thread-locals.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded as received.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded as received.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded as received.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        count();
        // SAFETY: forwarded as received.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Starts counting on this thread, from zero.
pub fn arm() {
    EVENTS.with(|e| e.set(0));
    ARMED.with(|a| a.set(true));
}

/// Stops counting on this thread.
pub fn disarm() {
    ARMED.with(|a| a.set(false));
}

/// Events counted on this thread since [`arm`].
pub fn events() -> u64 {
    EVENTS.with(Cell::get)
}

/// Runs `f` with the counter armed on this thread; returns its result and the number of allocation events.
/// Only counts when [`CountingAllocator`] is the binary's global allocator.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, u64) {
    arm();
    let result = f();
    disarm();
    (result, events())
}
