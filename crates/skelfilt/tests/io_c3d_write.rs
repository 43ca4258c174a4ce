//! The C3D writer: write then read gives the motion back within `f32` precision (synthetic motions with gaps,
//! units, rates, long names, more than 255 points, more than 65535 frames, and every shared TRC and C3D
//! file), and motions C3D cannot hold are clear errors.

use std::path::{Path, PathBuf};

use skelfilt::io::{self, C3dOptions, Format, IoError, read_c3d_bytes, write_c3d_bytes};
use skelfilt::{Motion, Units};

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// Keep exact `(0, 0, 0)` points: the writer keeps them, so reading back must too.
const KEEP_ZEROS: C3dOptions = C3dOptions {
    include_model_outputs: false,
    zero_is_missing: false,
};

fn round_trip(m: &Motion) -> Motion {
    let bytes = write_c3d_bytes(m, "test.c3d").expect("write");
    if m.frames() <= 65_535 {
        assert_eq!(bytes.len() % 512, 0, "C3D files are whole 512-byte blocks");
    }
    read_c3d_bytes(&bytes, "test.c3d", &KEEP_ZEROS).expect("read back")
}

/// Every coordinate is the `f32` rounding of the original; a point with any `NaN` is missing.
fn assert_same(original: &Motion, back: &Motion, what: &str) {
    assert_eq!(back.frames(), original.frames(), "{what}: frames");
    assert_eq!(back.names(), original.names(), "{what}: names");
    assert_eq!(back.units(), original.units(), "{what}: units");
    let rate = original.effective_rate().unwrap();
    #[expect(clippy::cast_possible_truncation, reason = "C3D stores the rate as f32")]
    let rate32 = f64::from(rate as f32);
    assert_eq!(back.rate(), Some(rate32), "{what}: rate");
    for (k, (a, b)) in original
        .positions()
        .chunks_exact(3)
        .zip(back.positions().chunks_exact(3))
        .enumerate()
    {
        let (t, j) = (k / original.points(), k % original.points());
        if a.iter().any(|v| v.is_nan()) {
            assert!(
                b.iter().all(|v| v.is_nan()),
                "{what}: frame {t} point {j}: {b:?} should be missing"
            );
        } else {
            for (x, y) in a.iter().zip(b) {
                #[expect(clippy::cast_possible_truncation, reason = "C3D float storage")]
                let expected = f64::from(*x as f32);
                assert!(
                    (expected - y).abs() <= 0.0,
                    "{what}: frame {t} point {j}: {y} != f32({x}) = {expected}"
                );
                assert!(
                    (x - y).abs() <= x.abs() * 6e-8,
                    "{what}: frame {t} point {j}: {y} far from {x}"
                );
            }
        }
    }
}

/// A smooth motion with gaps: point `j` is missing at frames where `(t + 3 j) % 7 == 0`, and point 0 is
/// missing for a whole run.
fn synthetic(frames: usize, points: usize, units: Units, rate: f64, names: Vec<String>) -> Motion {
    let mut positions = Vec::with_capacity(frames * points * 3);
    for t in 0..frames {
        for j in 0..points {
            let missing = (t + 3 * j) % 7 == 0 || (j == 0 && (10..25).contains(&t));
            for a in 0..3 {
                let v = 1_234.567_891_234 * ((t as f64) * 0.013 + (j * 3 + a) as f64).sin() + 0.1;
                positions.push(if missing { f64::NAN } else { v });
            }
        }
    }
    Motion::from_rate(positions, frames, names, units, rate).unwrap()
}

fn names(n: usize) -> Vec<String> {
    (0..n).map(|j| format!("Marker_{j}")).collect()
}

#[test]
fn synthetic_motion_with_gaps_round_trips() {
    let mut n = names(5);
    n[2] = "L".to_owned();
    n[3] = "A_rather_long_marker_name_of_more_than_thirty_two_characters".to_owned();
    for (units, rate) in [(Units::Mm, 100.0), (Units::M, 59.94), (Units::Mm, 29.97)] {
        let m = synthetic(120, 5, units, rate, n.clone());
        let back = round_trip(&m);
        assert_same(&m, &back, &format!("{units:?} {rate} Hz"));
        assert!(back.missing_fraction() > 0.1, "the gaps are there");
    }
}

#[test]
fn default_reader_options_also_read_gaps_back() {
    let m = synthetic(40, 3, Units::Mm, 120.0, names(3));
    let bytes = write_c3d_bytes(&m, "x.c3d").unwrap();
    let back = read_c3d_bytes(&bytes, "x.c3d", &C3dOptions::default()).unwrap();
    assert_same(&m, &back, "default options");
}

#[test]
fn a_point_missing_on_one_axis_is_missing_as_a_whole() {
    let mut m = synthetic(10, 2, Units::Mm, 50.0, names(2));
    m.positions_mut()[3 * 2 + 1] = f64::NAN; // frame 1, point 0, y
    let back = round_trip(&m);
    assert!(back.is_missing(1, 0));
    assert!(back.frame(1)[..3].iter().all(|v| v.is_nan()));
    assert!(!back.is_missing(1, 1));
}

#[test]
fn exact_zero_points_are_written_as_present() {
    let m = Motion::from_rate(vec![0.0, 0.0, 0.0, 1.0, 2.0, 3.0], 2, names(1), Units::M, 10.0).unwrap();
    let bytes = write_c3d_bytes(&m, "z.c3d").unwrap();
    let kept = read_c3d_bytes(&bytes, "z.c3d", &KEEP_ZEROS).unwrap();
    assert_eq!(kept.frame(0), &[0.0, 0.0, 0.0]);
    let default = read_c3d_bytes(&bytes, "z.c3d", &C3dOptions::default()).unwrap();
    assert!(
        default.is_missing(0, 0),
        "the default reader treats (0, 0, 0) as not seen"
    );
    assert!(!default.is_missing(1, 0));
}

#[test]
fn more_than_255_points_use_labels2_and_labels3() {
    let m = synthetic(8, 600, Units::Mm, 200.0, names(600));
    let back = round_trip(&m);
    assert_same(&m, &back, "600 points");
    assert_eq!(back.names()[599], "Marker_599");
}

#[test]
fn long_labels_split_into_smaller_parameters() {
    let n: Vec<String> = (0..300).map(|j| format!("{j:0>250}")).collect();
    let m = synthetic(3, 300, Units::Mm, 100.0, n);
    let back = round_trip(&m);
    assert_same(&m, &back, "300 labels of 250 bytes");
}

#[test]
fn more_than_65535_frames_round_trip() {
    let frames = 70_001;
    let m = synthetic(frames, 2, Units::Mm, 1000.0, names(2));
    let bytes = write_c3d_bytes(&m, "long.c3d").unwrap();
    assert_eq!(
        u16::from_le_bytes([bytes[8], bytes[9]]),
        u16::MAX,
        "header last frame saturates"
    );
    let data_start = (usize::from(u16::from_le_bytes([bytes[16], bytes[17]])) - 1) * 512;
    assert_eq!(
        bytes.len(),
        data_start + frames * 2 * 16,
        "no padding after the last frame"
    );
    let back = read_c3d_bytes(&bytes, "long.c3d", &KEEP_ZEROS).unwrap();
    assert_same(&m, &back, "70001 frames");
}

#[test]
fn empty_and_single_frame_motions() {
    let one = Motion::from_rate(vec![1.0, 2.0, 3.0], 1, names(1), Units::Mm, 30.0).unwrap();
    assert_same(&one, &round_trip(&one), "one frame");
    let none = Motion::from_rate(Vec::new(), 0, names(2), Units::Mm, 30.0).unwrap();
    let back = round_trip(&none);
    assert_eq!((back.frames(), back.names()), (0, none.names()));
}

fn unwritable(m: &Motion) -> String {
    match write_c3d_bytes(m, "bad.c3d") {
        Err(IoError::Unwritable { path, reason }) => {
            assert_eq!(path, Path::new("bad.c3d"));
            reason
        }
        other => panic!("expected Unwritable, got {other:?}"),
    }
}

#[test]
fn names_that_are_not_labels_are_errors_not_truncated() {
    for (bad, j) in [
        (String::new(), 1),
        (" padded".to_owned(), 1),
        ("tab\there".to_owned(), 1),
        ("Ünïcode".to_owned(), 1),
        ("x".repeat(256), 1),
    ] {
        let mut n = names(3);
        n[j] = bad.clone();
        let m = synthetic(4, 3, Units::Mm, 100.0, n);
        let reason = unwritable(&m);
        assert!(reason.contains(&format!("point {j}")), "{bad:?}: {reason}");
    }
    let mut n = names(2);
    n[0] = "x".repeat(255);
    assert!(
        write_c3d_bytes(&synthetic(2, 2, Units::Mm, 10.0, n), "ok.c3d").is_ok(),
        "255 bytes fit"
    );
}

#[test]
fn coordinates_beyond_f32_are_errors_naming_frame_and_point() {
    for v in [f64::INFINITY, -1e39] {
        let mut m = synthetic(6, 3, Units::Mm, 100.0, names(3));
        m.positions_mut()[(4 * 3 + 2) * 3 + 1] = v;
        let reason = unwritable(&m);
        assert!(reason.contains("frame 4, point 2"), "{reason}");
    }
}

#[test]
fn variable_frame_rate_and_no_rate_are_errors() {
    let ts = vec![0, 10_000_000, 20_000_000, 45_000_000];
    let m = Motion::from_timestamps(vec![1.0; 12], names(1), Units::Mm, ts, None).unwrap();
    let reason = unwritable(&m);
    assert!(
        reason.contains("frame 3") && reason.contains("constant"),
        "{reason}"
    );
    // Jitter under half a frame is rounding, not a variable rate.
    let ts = vec![1_000, 10_001_000, 19_999_000, 30_000_500];
    let m = Motion::from_timestamps(vec![1.0; 12], names(1), Units::Mm, ts, None).unwrap();
    assert!(write_c3d_bytes(&m, "jitter.c3d").is_ok());
    let m = Motion::from_timestamps(vec![1.0; 3], names(1), Units::Mm, vec![0], None).unwrap();
    assert!(unwritable(&m).contains("frame rate"));
}

#[test]
fn write_picks_c3d_from_the_extension() {
    let m = synthetic(30, 4, Units::M, 120.0, names(4));
    let path = std::env::temp_dir().join(format!("skelfilt_c3d_write_{}.C3D", std::process::id()));
    io::write(&path, &m).unwrap();
    let back = io::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_same(&m, &back, "io::write");
    assert!(Format::C3d.can_write());
}

fn shared_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            shared_files(&p, out);
        } else if matches!(Format::from_path(&p), Some(Format::Trc | Format::C3d)) {
            out.push(p);
        }
    }
}

#[test]
fn every_shared_trc_and_c3d_round_trips_through_c3d() {
    let mut files = Vec::new();
    shared_files(&data_dir(), &mut files);
    files.sort();
    assert!(
        files.len() >= 29,
        "found {} shared TRC and C3D files",
        files.len()
    );
    for p in &files {
        let original = io::read(p).unwrap();
        let back = round_trip(&original);
        assert_same(&original, &back, &p.display().to_string());
    }
}
