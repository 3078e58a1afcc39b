//! Test support shared by the workspace's zero-allocation tests (SPEC.md §1, §8), and by the
//! fuzz tests: the TOML mutator of the loaders' ([`toml_mutation`]) and the driver protocol's
//! frame layout read apart from the decoder ([`protocol`]).
//!
//! A test binary installs the counting allocator as its global allocator and measures the
//! allocations its own thread makes over the code under test:
//!
//! ```text
//! #[global_allocator]
//! static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;
//!
//! let (n, _) = ballbot_testkit::allocations_during(|| controller.step(&input));
//! assert_eq!(n, 0);
//! ```
//!
//! The count is per thread, so the test harness's other threads (parallel tests, a log
//! writer) never disturb a measurement.

pub mod protocol;
pub mod toml_mutation;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn bump() {
    // During thread teardown the slot may be gone: such allocations are not the test's.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

/// `System`, counting every allocation, zeroed allocation and reallocation of each thread.
pub struct CountingAllocator;

// SAFETY: every call forwards to `System` with the caller's arguments unchanged.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations this thread has made so far (only counted where `CountingAllocator` is the
/// global allocator).
pub fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

/// Run `f` and return how many allocations this thread made in it, with its result.
pub fn allocations_during<R>(f: impl FnOnce() -> R) -> (u64, R) {
    let before = allocations();
    let r = f();
    (allocations() - before, r)
}
