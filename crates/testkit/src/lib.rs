//! Test support shared by the skelfilt crates.
//!
//! [`CountingAllocator`] is the global allocator of every no-allocation test (`alloc_*.rs`,
//! `pipeline_alloc.rs`, `serve_alloc.rs`, ...). It counts each allocation and reallocation made by a thread,
//! for that thread only (so the test harness's own threads, printing results or running other tests, do not
//! count), keeps the thread's live bytes, and forwards every call unchanged to the system allocator. A test
//! installs it and reads [`allocations`] before and after its hot loop, on the same thread:
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;
//!
//! let before = skelfilt_testkit::allocations();
//! hot_loop();
//! assert_eq!(skelfilt_testkit::allocations() - before, 0);
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // Const-initialised and destructor-free: reading them never allocates, so the allocator may use them.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static LIVE_BYTES: Cell<i64> = const { Cell::new(0) };
}

/// Allocations and reallocations made by the current thread so far.
#[must_use]
pub fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// Bytes allocated minus bytes freed by the current thread so far (negative when it frees memory that another
/// thread allocated).
#[must_use]
pub fn live_bytes() -> i64 {
    LIVE_BYTES.with(Cell::get)
}

fn record(bytes: i64, allocations: u64) {
    // `try_with`: the slots may be gone while a thread is being torn down; such calls are not counted.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + allocations));
    let _ = LIVE_BYTES.try_with(|c| c.set(c.get() + bytes));
}

fn signed(n: usize) -> i64 {
    i64::try_from(n).unwrap_or(i64::MAX)
}

/// A global allocator that counts, per thread, then forwards to [`System`]. Install it with
/// `#[global_allocator]` in a test binary.
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAllocator;

#[expect(
    unsafe_code,
    reason = "a global allocator must implement the unsafe GlobalAlloc trait; it only forwards to System"
)]
// SAFETY: every call is forwarded unchanged to the system allocator; only thread-local counters are added.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        record(signed(layout.size()), 1);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        record(signed(layout.size()), 1);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        record(-signed(layout.size()), 0);
        // SAFETY: `ptr` was allocated by `System` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        record(signed(new_size) - signed(layout.size()), 1);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[cfg(test)]
mod tests {
    #[global_allocator]
    static GLOBAL: super::CountingAllocator = super::CountingAllocator;

    #[test]
    fn counts_this_threads_allocations_and_live_bytes() {
        let (before, live_before) = (super::allocations(), super::live_bytes());
        let v: Vec<u8> = Vec::with_capacity(1000);
        assert_eq!(super::allocations() - before, 1);
        assert_eq!(super::live_bytes() - live_before, 1000);
        drop(v);
        assert_eq!(super::live_bytes(), live_before);
        // Another thread's allocations are not counted here.
        let before = super::allocations();
        std::thread::spawn(|| drop(Vec::<u64>::with_capacity(64)))
            .join()
            .unwrap();
        let spawned = super::allocations() - before;
        let before = super::allocations();
        std::thread::spawn(|| drop(Vec::<u64>::with_capacity(64)))
            .join()
            .unwrap();
        // Spawning allocates on this thread (the same amount each time); the child's Vec is not counted.
        assert_eq!(super::allocations() - before, spawned);
    }
}
