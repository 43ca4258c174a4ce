//! Fuzz the MCAP reader: any bytes give a motion or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use skelfilt::io::{Format, read_from};

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = read_from(data, Format::Mcap, "fuzz.mcap") {
        assert_eq!(m.positions().len(), m.frames() * m.points() * 3);
    }
});
