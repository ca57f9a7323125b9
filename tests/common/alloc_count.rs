//! A global allocator that counts each thread's allocations (reallocations included), for the
//! tests that check a path does not allocate: the plant's tick, the real-time loop, the
//! transports, the lockstep bench and the FMU. A test binary installs it with
//! `#[global_allocator] static ALLOC: common::alloc_count::Counting = common::alloc_count::Counting;`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

pub struct Counting;

thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards every call to System unchanged; the thread-local is a const-initialised Cell
// with no destructor, so touching it does not allocate (no recursion into the allocator) and
// works during thread teardown too.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as ours.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as ours.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as ours.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// How many allocations the calling thread has made so far.
pub fn allocations() -> u64 {
    COUNT.with(Cell::get)
}

/// Runs `f` and returns how many allocations this thread made meanwhile.
pub fn allocations_in(f: impl FnOnce()) -> u64 {
    let before = allocations();
    f();
    allocations() - before
}
