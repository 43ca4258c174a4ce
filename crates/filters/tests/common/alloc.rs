//! The counting global allocator of the `alloc_*` tests (`skelfilt_testkit`, shared by every crate): each
//! allocation and reallocation made by a thread is counted for that thread. A test reads [`allocations`]
//! before and after the hot loop, on the same thread.

pub use skelfilt_testkit::allocations;

#[global_allocator]
static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;
