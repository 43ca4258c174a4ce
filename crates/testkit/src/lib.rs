//! Test support shared by the skelfilt crates: the counting allocator of the no-allocation tests and the
//! deterministic random numbers ([`Lcg`]) of the synthetic-track tests.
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

/// Deterministic random numbers for tests: a 64-bit linear congruential generator (Knuth's MMIX constants),
/// seeded by its state, so every test run draws the same sequence on every machine.
///
/// ```text
/// x_{k+1} = 6364136223846793005 x_k + 1442695040888963407   (mod 2^64)
/// unit      = (x_{k+1} >> 11) / 2^53                     in [0, 1)
/// symmetric = 2 unit - 1                                  in [-1, 1)
/// normal    = sqrt(-2 ln u) cos(2 pi v), u, v two units   (Box & Muller 1958)
/// ```
/// Knuth, *The Art of Computer Programming*, vol. 2, section 3.3.4 (MMIX constants). Not for statistics beyond
/// test noise: the low bits of an LCG are weak, which the `>> 11` drops.
#[derive(Debug, Clone)]
pub struct Lcg(pub u64);

impl Lcg {
    /// Uniform in `[0, 1)`, 53 random bits.
    pub fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        #[expect(clippy::cast_precision_loss, reason = "53 bits fit a double exactly")]
        let x = (self.0 >> 11) as f64;
        x / 9_007_199_254_740_992.0 // 2^53
    }

    /// Uniform in `[-1, 1)`: `2 unit - 1` (exact: scaling by 2 loses no bits).
    pub fn symmetric(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }

    /// Standard normal by the Box-Muller transform of two [`unit`](Self::unit) draws.
    pub fn normal(&mut self) -> f64 {
        let u = self.unit().max(1e-300);
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

#[cfg(test)]
mod lcg_tests {
    use super::Lcg;

    #[test]
    fn lcg_draws_stay_in_range_and_repeat_by_seed() {
        let (mut a, mut b) = (Lcg(7), Lcg(7));
        let mut sum = 0.0;
        for _ in 0..10_000 {
            let (u, s) = (a.unit(), a.symmetric());
            assert!((0.0..1.0).contains(&u));
            assert!((-1.0..1.0).contains(&s));
            assert_eq!(u.to_bits(), b.unit().to_bits());
            assert_eq!(s.to_bits(), b.symmetric().to_bits());
            sum += a.normal();
            let _ = b.normal();
        }
        // Mean of 10,000 standard normals: within 5 standard errors (0.05) of 0.
        assert!((sum / 10_000.0).abs() < 0.05, "mean {}", sum / 10_000.0);
    }
}
