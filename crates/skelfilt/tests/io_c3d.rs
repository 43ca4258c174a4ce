//! C3D point data: parity with ezc3d (and the `c3d` package for the dance file) on every shared C3D file, via
//! fixtures from `scripts/fixtures/gen_c3d.py`, and hand-built files for the processor types, storages,
//! labels, missing conventions and malformed input.

use std::path::{Path, PathBuf};

use serde_json::Value;
use skelfilt::Units;
use skelfilt::io::{self, C3dOptions, IoError, read_c3d_bytes};

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

fn fixtures() -> Vec<Value> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/c3d");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|p| serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap())
        .collect()
}

#[test]
fn every_shared_c3d_matches_its_reference_reader() {
    let fx = fixtures();
    let on_disk = std::fs::read_dir(data_dir().join("formats"))
        .unwrap()
        .chain(std::fs::read_dir(data_dir().join("clean")).unwrap())
        .chain(std::fs::read_dir(data_dir().join("gaps")).unwrap())
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "c3d"))
        .count();
    assert_eq!(fx.len(), on_disk, "one fixture per shared C3D file");
    let mut compared = 0usize;
    for f in &fx {
        let file = f["file"].as_str().unwrap();
        let m = io::read(data_dir().join(file)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(m.frames() as u64, f["frames"].as_u64().unwrap(), "{file}: frames");
        assert_eq!(m.points() as u64, f["points"].as_u64().unwrap(), "{file}: points");
        let labels: Vec<&str> = f["labels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l.as_str().unwrap())
            .collect();
        assert_eq!(m.names(), labels.as_slice(), "{file}: labels");
        assert_eq!(
            Some(m.units()),
            Units::parse(f["units"].as_str().unwrap()),
            "{file}: units"
        );
        let rate = f["rate"].as_f64().unwrap();
        assert!((m.rate().unwrap() - rate).abs() <= 1e-6 * rate, "{file}: rate");
        let missing = (0..m.frames())
            .flat_map(|t| (0..m.points()).map(move |j| (t, j)))
            .filter(|&(t, j)| m.is_missing(t, j))
            .count();
        assert_eq!(
            missing as u64,
            f["missing"].as_u64().unwrap(),
            "{file}: missing count"
        );
        for s in f["samples"].as_array().unwrap() {
            let t = usize::try_from(s[0].as_u64().unwrap()).unwrap();
            let j = usize::try_from(s[1].as_u64().unwrap()).unwrap();
            if s[2].is_null() {
                assert!(
                    m.is_missing(t, j),
                    "{file}: frame {t} point {j} should be missing"
                );
                continue;
            }
            for axis in 0..3 {
                let want = s[2 + axis].as_f64().unwrap();
                let got = m.get(t, j, axis);
                // Both storages: the reference's double to 4 ulp (JSON parsing may be one ulp off).
                // Integer storage is the int16 times the f32 scale in double precision, as in ezc3d.
                let ok = (got - want).abs() <= 4.0 * f64::EPSILON * want.abs();
                assert!(ok, "{file}: frame {t} point {j} axis {axis}: {got} vs {want}");
            }
            compared += 1;
        }
    }
    assert!(compared > 2000, "compared {compared} samples");
}

// ---------------------------------------------------------------------------------------------------------
// Hand-built files.

#[derive(Clone, Copy, PartialEq)]
enum Proc {
    Intel = 84,
    Dec = 85,
    Sgi = 86,
}

struct Spec {
    processor: Proc,
    scale: f32,
    rate: f32,
    units: &'static str,
    labels: Vec<String>,
    model_outputs: Vec<String>,
    analog_per_frame: u16,
    /// frames x points x (x, y, z, residual)
    frames: Vec<Vec<[f32; 4]>>,
}

impl Spec {
    fn simple(processor: Proc, scale: f32) -> Self {
        Self {
            processor,
            scale,
            rate: 100.0,
            units: "mm",
            labels: vec!["A".into(), "B".into()],
            model_outputs: Vec::new(),
            analog_per_frame: 0,
            frames: vec![
                vec![[1.5, -2.25, 300.0, 1.0], [0.0, 0.0, 0.0, 1.0]],
                vec![[10.0, 20.0, 30.0, -1.0], [-7.5, 8.0, 9.25, 2.0]],
                vec![[4.0, 5.0, 6.0, 0.0], [1.0, 2.0, 3.0, 1.0]],
            ],
        }
    }
}

struct Enc(Proc);

impl Enc {
    fn u16(&self, v: u16) -> [u8; 2] {
        if self.0 == Proc::Sgi {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    }
    fn i16(&self, v: i16) -> [u8; 2] {
        self.u16(v.cast_unsigned())
    }
    fn f32(&self, v: f32) -> [u8; 4] {
        match self.0 {
            Proc::Intel => v.to_le_bytes(),
            Proc::Sgi => v.to_be_bytes(),
            Proc::Dec => {
                if v == 0.0 {
                    return [0; 4];
                }
                let c = (v.to_bits() + (2 << 23)).to_le_bytes();
                [c[2], c[3], c[0], c[1]]
            }
        }
    }
}

fn param(out: &mut Vec<u8>, e: &Enc, name: &str, kind: i8, dims: &[u8], data: &[u8]) {
    out.push(u8::try_from(name.len()).unwrap());
    out.push(1); // group POINT
    out.extend_from_slice(name.as_bytes());
    let offset = 2 + 1 + 1 + dims.len() + data.len() + 1;
    out.extend_from_slice(&e.u16(u16::try_from(offset).unwrap()));
    out.push(kind.cast_unsigned());
    out.push(u8::try_from(dims.len()).unwrap());
    out.extend_from_slice(dims);
    out.extend_from_slice(data);
    out.push(0);
}

fn char_array(strings: &[String]) -> (Vec<u8>, Vec<u8>) {
    let w = strings.iter().map(String::len).max().unwrap_or(1).max(1);
    let mut data = Vec::new();
    for s in strings {
        data.extend_from_slice(s.as_bytes());
        data.resize(data.len() + w - s.len(), b' ');
    }
    (
        vec![u8::try_from(w).unwrap(), u8::try_from(strings.len()).unwrap()],
        data,
    )
}

fn build(spec: &Spec) -> Vec<u8> {
    let e = Enc(spec.processor);
    let points = spec.frames.first().map_or(spec.labels.len(), Vec::len);
    let float = spec.scale < 0.0;
    let mut p = vec![0u8, 0, 0, spec.processor as u8];
    p.extend_from_slice(&[5, (-1i8).cast_unsigned()]);
    p.extend_from_slice(b"POINT");
    p.extend_from_slice(&e.u16(3));
    p.push(0);
    param(&mut p, &e, "USED", 2, &[], &e.i16(i16::try_from(points).unwrap()));
    param(&mut p, &e, "SCALE", 4, &[], &e.f32(spec.scale));
    param(&mut p, &e, "RATE", 4, &[], &e.f32(spec.rate));
    param(
        &mut p,
        &e,
        "UNITS",
        -1,
        &[u8::try_from(spec.units.len()).unwrap()],
        spec.units.as_bytes(),
    );
    for (k, chunk) in spec.labels.chunks(255).enumerate() {
        let name = if k == 0 {
            "LABELS".to_owned()
        } else {
            format!("LABELS{}", k + 1)
        };
        let (dims, data) = char_array(chunk);
        param(&mut p, &e, &name, -1, &dims, &data);
    }
    if !spec.model_outputs.is_empty() {
        let (dims, data) = char_array(&spec.model_outputs);
        param(&mut p, &e, "ANGLES", -1, &dims, &data);
    }
    p.extend_from_slice(&[0, 0]); // end of chain
    let param_blocks = p.len().div_ceil(512);
    p[2] = u8::try_from(param_blocks).unwrap();
    p.resize(param_blocks * 512, 0);
    let data_start = 2 + param_blocks;

    let mut h = vec![0u8; 512];
    h[0] = 2;
    h[1] = 0x50;
    h[2..4].copy_from_slice(&e.u16(u16::try_from(points).unwrap()));
    h[4..6].copy_from_slice(&e.u16(spec.analog_per_frame));
    h[6..8].copy_from_slice(&e.u16(1));
    h[8..10].copy_from_slice(&e.u16(u16::try_from(spec.frames.len()).unwrap()));
    h[12..16].copy_from_slice(&e.f32(spec.scale));
    h[16..18].copy_from_slice(&e.u16(u16::try_from(data_start).unwrap()));
    h[20..24].copy_from_slice(&e.f32(spec.rate));

    let mut d = Vec::new();
    for frame in &spec.frames {
        for pt in frame {
            if float {
                for v in pt {
                    d.extend_from_slice(&e.f32(*v));
                }
            } else {
                for v in &pt[..3] {
                    #[expect(clippy::cast_possible_truncation, reason = "test values fit int16")]
                    let i = (v / spec.scale).round() as i16;
                    d.extend_from_slice(&e.i16(i));
                }
                #[expect(clippy::cast_possible_truncation, reason = "test residuals fit int16")]
                d.extend_from_slice(&e.i16(pt[3] as i16));
            }
        }
        for a in 0..spec.analog_per_frame {
            if float {
                d.extend_from_slice(&e.f32(f32::from(a)));
            } else {
                d.extend_from_slice(&e.i16(i16::try_from(a).unwrap()));
            }
        }
    }
    let mut out = h;
    out.extend_from_slice(&p);
    out.extend_from_slice(&d);
    out.resize(out.len().div_ceil(512) * 512, 0);
    out
}

fn read(bytes: &[u8]) -> Result<skelfilt::Motion, IoError> {
    read_c3d_bytes(bytes, "test.c3d", &C3dOptions::default())
}

fn check_simple(m: &skelfilt::Motion, tol: f64) {
    assert_eq!(m.frames(), 3);
    assert_eq!(m.names(), ["A", "B"]);
    assert_eq!(m.units(), Units::Mm);
    assert_eq!(m.rate(), Some(100.0));
    assert_eq!(m.timestamps_ns(), [0, 10_000_000, 20_000_000]);
    let want = [
        [1.5, -2.25, 300.0],
        [-7.5, 8.0, 9.25],
        [4.0, 5.0, 6.0],
        [1.0, 2.0, 3.0],
    ];
    for (k, &(t, j)) in [(0, 0), (1, 1), (2, 0), (2, 1)].iter().enumerate() {
        for (axis, w) in want[k].iter().enumerate() {
            let got = m.get(t, j, axis);
            assert!((got - w).abs() <= tol, "({t},{j},{axis}): {got}");
        }
    }
    assert!(m.is_missing(0, 1), "(0,0,0) is missing");
    assert!(m.is_missing(1, 0), "negative residual is missing");
    assert!(!m.is_missing(2, 0), "zero residual is measured");
}

#[test]
fn all_processor_types_and_storages_decode() {
    for proc in [Proc::Intel, Proc::Dec, Proc::Sgi] {
        check_simple(&read(&build(&Spec::simple(proc, -1.0))).unwrap(), 0.0);
        check_simple(&read(&build(&Spec::simple(proc, 0.25))).unwrap(), 0.0);
        let mut s = Spec::simple(proc, 0.01);
        s.analog_per_frame = 3;
        check_simple(&read(&build(&s)).unwrap(), 0.005);
        let mut s = Spec::simple(proc, -0.1);
        s.analog_per_frame = 5;
        check_simple(&read(&build(&s)).unwrap(), 0.0);
    }
}

#[test]
fn float_storage_is_not_multiplied_by_scale() {
    let m = read(&build(&Spec::simple(Proc::Intel, -0.5))).unwrap();
    assert!((m.get(0, 0, 2) - 300.0).abs() < 1e-12);
}

#[test]
fn zero_points_are_kept_when_asked() {
    let bytes = build(&Spec::simple(Proc::Intel, -1.0));
    let opts = C3dOptions {
        zero_is_missing: false,
        ..C3dOptions::default()
    };
    let m = read_c3d_bytes(&bytes, "t.c3d", &opts).unwrap();
    assert!(!m.is_missing(0, 1));
    assert_eq!(&m.frame(0)[3..6], &[0.0, 0.0, 0.0]);
    assert!(m.is_missing(1, 0), "negative residual stays missing");
}

#[test]
fn more_than_255_points_use_labels2() {
    let n = 300;
    let mut s = Spec::simple(Proc::Intel, -1.0);
    s.labels = (0..n).map(|i| format!("M{i:03}")).collect();
    s.frames = vec![(0..n).map(|i| [i as f32 + 1.0, 2.0, 3.0, 1.0]).collect(); 2];
    let m = read(&build(&s)).unwrap();
    assert_eq!(m.points(), n);
    assert_eq!(m.names()[254], "M254");
    assert_eq!(m.names()[255], "M255");
    assert_eq!(m.names()[299], "M299");
    assert!((m.get(1, 299, 0) - 300.0).abs() < 1e-12);
}

#[test]
fn missing_labels_get_generated_names() {
    let mut s = Spec::simple(Proc::Intel, -1.0);
    s.labels = vec!["A".into()];
    let m = read(&build(&s)).unwrap();
    assert_eq!(m.names(), ["A", "Point2"]);
}

#[test]
fn model_outputs_are_left_out_by_default() {
    let mut s = Spec::simple(Proc::Intel, -1.0);
    s.model_outputs = vec!["B".into()];
    let bytes = build(&s);
    let m = read(&bytes).unwrap();
    assert_eq!(m.names(), ["A"]);
    assert!((m.get(2, 0, 1) - 5.0).abs() < 1e-12);
    let all = read_c3d_bytes(
        &bytes,
        "t.c3d",
        &C3dOptions {
            include_model_outputs: true,
            ..C3dOptions::default()
        },
    )
    .unwrap();
    assert_eq!(all.names(), ["A", "B"]);
}

#[test]
fn units_metres_and_centimetres() {
    let mut s = Spec::simple(Proc::Intel, -1.0);
    s.units = "m";
    assert_eq!(read(&build(&s)).unwrap().units(), Units::M);
    s.units = "cm";
    let m = read(&build(&s)).unwrap();
    assert_eq!(m.units(), Units::Mm);
    assert!((m.get(0, 0, 2) - 3000.0).abs() < 1e-9, "cm converted to mm");
    s.units = "furlong";
    let e = read(&build(&s)).unwrap_err();
    assert!(e.to_string().contains("POINT:UNITS"), "{e}");
}

fn binary_error(bytes: &[u8]) -> (u64, String, String) {
    match read(bytes) {
        Err(IoError::Binary {
            path,
            offset,
            location,
            expected,
            ..
        }) => {
            assert_eq!(path, Path::new("test.c3d"));
            (offset, location, expected)
        }
        other => panic!("expected a binary error, got {other:?}"),
    }
}

#[test]
fn absurd_counts_are_errors_before_allocation() {
    let mut bytes = build(&Spec::simple(Proc::Intel, -1.0));
    // Header last frame 65534: 65534 frames x 2 points do not fit in the file.
    bytes[8..10].copy_from_slice(&65534u16.to_le_bytes());
    let (offset, location, expected) = binary_error(&bytes);
    assert_eq!(location, "point data");
    assert_eq!(offset, 1024, "data start block 3");
    assert!(expected.contains("65534 frames"), "{expected}");

    let mut bytes = build(&Spec::simple(Proc::Intel, -1.0));
    // POINT:USED (first parameter after the group) = 32767 points.
    let used = bytes.windows(4).position(|w| w == b"USED").unwrap();
    let at = used + 4 + 2 + 1 + 1;
    bytes[at..at + 2].copy_from_slice(&32767u16.to_le_bytes());
    let (_, location, expected) = binary_error(&bytes);
    assert_eq!(location, "point data");
    assert!(expected.contains("32767 points"), "{expected}");
}

#[test]
fn a_float_point_count_beyond_16_bits_is_an_error_even_with_no_frames() {
    // Found by fuzzing: POINT:USED stored as a float of 3e9 with zero frames passed the data size check and made
    // up a label for each point until memory ran out.
    let mut bytes = build(&Spec::simple(Proc::Intel, -1.0));
    bytes[6..8].copy_from_slice(&1u16.to_le_bytes()); // first frame 1
    bytes[8..10].copy_from_slice(&0u16.to_le_bytes()); // last frame 0: no frames
    let used = bytes.windows(4).position(|w| w == b"USED").unwrap();
    let next = used + 4; // offset to the next parameter, then type, dimensions, data
    let offset = u16::from_le_bytes([bytes[next], bytes[next + 1]]) + 2;
    bytes[next..next + 2].copy_from_slice(&offset.to_le_bytes());
    bytes[next + 2] = 4; // float
    let data = next + 4;
    bytes.splice(data..data + 2, 3.0e9f32.to_le_bytes());
    // Two bytes longer: drop two bytes of the parameter block's zero padding to keep the data block in place.
    let param_end = 512 * (1 + usize::from(bytes[512 + 2])) + 2;
    assert_eq!(&bytes[param_end - 2..param_end], &[0, 0]);
    bytes.drain(param_end - 2..param_end);
    let (offset, location, expected) = binary_error(&bytes);
    assert_eq!(location, "parameter POINT:USED");
    assert_eq!(offset, u64::try_from(data).unwrap());
    assert!(expected.contains("at most 65535"), "{expected}");
}

#[test]
fn malformed_headers_name_the_position() {
    assert_eq!(binary_error(&[]).1, "header");
    assert_eq!(binary_error(b"PathFileType 4 (X/Y/Z)").0, 0);
    let mut bytes = build(&Spec::simple(Proc::Intel, -1.0));
    bytes[512 + 3] = 99;
    let (offset, location, expected) = binary_error(&bytes);
    assert_eq!((offset, location.as_str()), (515, "parameter section start"));
    assert!(expected.contains("processor type"));
    let mut bytes = build(&Spec::simple(Proc::Intel, -1.0));
    bytes[0] = 200; // parameter block beyond the end
    assert_eq!(binary_error(&bytes).0, 199 * 512);
    let mut s = Spec::simple(Proc::Intel, -1.0);
    s.rate = 0.0;
    let (_, location, _) = binary_error(&build(&s));
    assert_eq!(location, "parameter POINT:RATE");
}

#[test]
fn truncated_real_file_is_an_error_with_offset() {
    let path = data_dir().join("formats/c3dorg_sample01_Eb015pr.c3d");
    let bytes = std::fs::read(&path).unwrap();
    let cut = &bytes[..bytes.len() / 2];
    let e = read_c3d_bytes(cut, &path, &C3dOptions::default()).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("c3dorg_sample01_Eb015pr.c3d") && text.contains("point data"),
        "{text}"
    );
    assert_eq!(e.path(), path);
}
