//! Helpers shared by the test binaries of this crate (each includes them with `mod common;`).

pub mod alloc;
