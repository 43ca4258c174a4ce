//! TRC: reading the shared files' quirks, bit-exact write/read round trips, and errors with line and field.

use std::path::{Path, PathBuf};

use skelfilt::io::{self, IoError, read_trc_str, write_trc_string};
use skelfilt::{Motion, Units};

fn data(rel: &str) -> PathBuf {
    std::env::var_os("SKELFILT_DATA")
        .map_or_else(
            || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
            PathBuf::from,
        )
        .join(rel)
}

fn same_bits(a: &Motion, b: &Motion) {
    assert_eq!(a.frames(), b.frames());
    assert_eq!(a.names(), b.names());
    assert_eq!(a.units(), b.units());
    assert_eq!(a.rate(), b.rate());
    assert_eq!(a.timestamps_ns(), b.timestamps_ns());
    for (i, (x, y)) in a.positions().iter().zip(b.positions()).enumerate() {
        assert!(
            x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()),
            "value {i}: {x:e} vs {y:e}"
        );
    }
    assert_eq!(a.provenance(), b.provenance());
}

fn tricky_motion() -> Motion {
    let names = vec!["R.Knee".to_owned(), "left hip".to_owned(), "Ω".to_owned()];
    let mut pos = Vec::new();
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    for i in 0..5 * 3 * 3 {
        // xorshift: arbitrary bit patterns of finite doubles over many magnitudes
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let v = f64::from_bits(x);
        pos.push(match i % 9 {
            0 => f64::NAN,
            1 => -0.0,
            2 => 1e-300,
            3 => 123_456.789_012_345_67,
            _ if v.is_finite() => v,
            _ => 0.1,
        });
    }
    Motion::from_rate(pos, 5, names, Units::M, 59.94).unwrap()
}

#[test]
fn write_then_read_is_bit_exact() {
    let m = tricky_motion();
    let text = write_trc_string(&m, "tricky.trc").unwrap();
    assert!(text.contains("\tNaN"), "missing written as NaN");
    let back = read_trc_str(&text, "tricky.trc").unwrap();
    same_bits(&m, &back);
}

#[test]
fn write_then_read_through_a_file() {
    let dir = std::env::temp_dir().join(format!("skelfilt-io-trc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("out.trc");
    let m = tricky_motion();
    io::write(&path, &m).unwrap();
    let back = io::read(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    same_bits(&m, &back);
}

#[test]
fn real_files_round_trip_bit_exact() {
    for rel in [
        "formats/opensim_nans_with_spaces.trc",
        "formats/opensim_blanks_for_missing.trc",
        "clean/opensim_rajagopal_run.trc",
        "markerless/pose2sim_balancing_raw.trc",
    ] {
        let m = io::read(data(rel)).unwrap();
        let back = read_trc_str(&write_trc_string(&m, rel).unwrap(), rel).unwrap();
        same_bits(&m, &back);
    }
}

#[test]
fn nan_text_and_padding_are_read() {
    let m = io::read(data("formats/opensim_nans_with_spaces.trc")).unwrap();
    assert_eq!(m.names()[0], "LASI");
    assert!(m.is_missing(0, 0), "`       NaN` is missing");
    assert_eq!(&m.frame(0)[3..6], &[1_009.526_917, 1_016.496_277, -198.410_294]);
    assert_eq!(m.units(), Units::Mm);
}

#[test]
fn blank_fields_are_missing() {
    let m = io::read(data("formats/opensim_blanks_for_missing.trc")).unwrap();
    assert!(
        (0..m.points()).all(|j| m.is_missing(0, j)),
        "first row is all blanks"
    );
    assert!(m.missing_fraction() > 0.5);
    assert!(m.positions().iter().any(|v| v.is_finite()));
}

#[test]
fn time_column_gives_timestamps() {
    let m = io::read(data("clean/opensim_rajagopal_run.trc")).unwrap();
    assert_eq!(m.timestamps_ns()[0], 230_000_000, "first Time is 0.23 s");
    assert_eq!(m.timestamps_ns()[1], 240_000_000);
    assert_eq!(m.rate(), Some(100.0));
}

const SMALL: &str = "PathFileType 4 (X/Y/Z) small.trc
DataRate CameraRate NumFrames NumMarkers Units
50 50 3 2 m
Frame# Time A B
X1 Y1 Z1 X2 Y2 Z2
1 0.00 1 2 3 0 0 0
2 0.02 4 5 6 nan nan nan
3 0.04 7 8 9 1e-3 -2 3.5
";

#[test]
fn space_separated_file_reads() {
    let m = read_trc_str(SMALL, "small.trc").unwrap();
    assert_eq!(m.names(), ["A", "B"]);
    assert_eq!(m.units(), Units::M);
    assert_eq!(m.timestamps_ns(), [0, 20_000_000, 40_000_000]);
    assert_eq!(m.frame(2), &[7.0, 8.0, 9.0, 1e-3, -2.0, 3.5]);
    assert!(!m.is_missing(0, 1), "(0,0,0) is kept as measured in TRC");
    assert!(m.is_missing(1, 1));
}

#[test]
fn non_increasing_time_falls_back_to_data_rate() {
    let text = SMALL.replace("3 0.04", "3 0.02");
    let m = read_trc_str(&text, "small.trc").unwrap();
    assert_eq!(m.timestamps_ns(), [0, 20_000_000, 40_000_000]);
    let text = SMALL.replace("1 0.00", "1 ");
    // A row without its time now lacks a field: that is an error, not a fallback.
    assert!(read_trc_str(&text, "small.trc").is_err());
}

fn text_error(text: &str) -> (usize, usize, String) {
    match read_trc_str(text, "bad.trc") {
        Err(IoError::Text {
            path,
            line,
            field,
            expected,
            ..
        }) => {
            assert_eq!(path, Path::new("bad.trc"));
            (line, field, expected)
        }
        other => panic!("expected a text error, got {other:?}"),
    }
}

#[test]
fn errors_name_line_and_field() {
    let (line, field, expected) = text_error(&SMALL.replace("4 5 6", "4 five 6"));
    assert_eq!((line, field), (7, 4));
    assert!(expected.contains("number"));
    let (line, field, _) = text_error(&SMALL.replace("7 8 9 1e-3 -2 3.5", "7 8 9 1e-3"));
    assert_eq!((line, field), (8, 7), "short row");
    let (line, field, expected) = text_error(&SMALL.replace("50 50 3 2 m", "50 50 4 2 m"));
    assert_eq!((line, field), (3, 3));
    assert!(expected.contains("NumFrames"), "{expected}");
    let (line, field, _) = text_error(&SMALL.replace("50 50 3 2 m", "50 50 3 2 furlong"));
    assert_eq!((line, field), (3, 5));
    let (line, field, _) = text_error(&SMALL.replace("50 50 3 2 m", "-50 50 3 2 m"));
    assert_eq!((line, field), (3, 1));
    assert_eq!(text_error(&SMALL.replace("PathFileType", "Hello")).0, 1);
    assert_eq!(text_error(&SMALL.replace("Frame# Time", "Frames Time")).0, 4);
    assert_eq!(text_error(&SMALL.replace("X1 Y1", "1 Y1")).0, 5);
    let (line, _, expected) = text_error("PathFileType 4\nDataRate\n50\n");
    assert_eq!(line, 4);
    assert!(expected.contains("names row"), "{expected}");
    let (_, _, expected) = text_error(&SMALL.replace("1 2 3 0 0 0", "1 2 inf 0 0 0"));
    assert!(expected.contains("number"));
}

#[test]
fn truncated_real_file_is_an_error() {
    let path = data("clean/opensim_gait2354_walk1.trc");
    let text = std::fs::read_to_string(&path).unwrap();
    // Cut after a complete row: too few rows for NumFrames.
    let cut = &text[..=text[..text.len() / 2].rfind('\n').unwrap()];
    let e = read_trc_str(cut, &path).unwrap_err();
    assert!(matches!(e, IoError::Text { line: 3, .. }), "{e}");
    assert!(e.to_string().contains("opensim_gait2354_walk1.trc"));
    // Cut inside a row: that row is short.
    let cut = &text[..text.len() / 2];
    assert!(matches!(read_trc_str(cut, &path), Err(IoError::Text { .. })));
}

#[test]
fn unwritable_motions_are_errors() {
    let bad_name = Motion::from_rate(vec![0.0; 3], 1, vec!["a\tb".into()], Units::Mm, 10.0).unwrap();
    assert!(matches!(
        write_trc_string(&bad_name, "x.trc"),
        Err(IoError::Unwritable { .. })
    ));
    let inf = Motion::from_rate(
        vec![f64::INFINITY, 0.0, 0.0],
        1,
        vec!["a".into()],
        Units::Mm,
        10.0,
    )
    .unwrap();
    assert!(matches!(
        write_trc_string(&inf, "x.trc"),
        Err(IoError::Unwritable { .. })
    ));
    // C3D labels are printable ASCII: a tab is refused, not silently replaced.
    let e = io::write("motion.c3d", &bad_name).unwrap_err();
    assert!(matches!(e, IoError::Unwritable { .. }), "{e}");
    let e = io::write("motion.xyz", &bad_name).unwrap_err();
    assert!(matches!(e, IoError::UnknownFormat { .. }), "{e}");
    assert!(matches!(
        io::read("motion.xyz"),
        Err(IoError::UnknownFormat { .. })
    ));
    assert!(matches!(io::read("/nonexistent/x.trc"), Err(IoError::Os { .. })));
}
