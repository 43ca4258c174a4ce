//! MCAP reading and writing: round trips through `write_mcap_bytes`, files with several streams and the
//! refined channel built with the `mcap` crate, and malformed files.
#![cfg(feature = "mcap")]
#![expect(
    clippy::float_cmp,
    reason = "values pass through f32 exactly; the tests check exact equality"
)]

use std::collections::BTreeMap;

use skelfilt::Provenance::{Filled, Filtered, Missing, Predicted};
use skelfilt::io::wire::{
    self, FrameKind, FrameView, MAX_COORDS, MAX_POINTS, MESSAGE_ENCODING, RAW_TYPE_NAME, REFINED_TYPE_NAME,
    RawHeader, SCHEMA_ENCODING,
};
use skelfilt::io::{
    self, Format, IoError, McapOptions, read_mcap_bytes, read_mcap_streams, write_mcap_bytes,
};
use skelfilt::{Motion, Provenance, Units};

const NAME: &str = "test.mcap";

/// A deterministic motion: 4 points moving on curves, a few NaN gaps, confidence.
fn motion(frames: usize, rate: f64) -> Motion {
    let points = 4;
    let mut pos = Vec::with_capacity(frames * points * 3);
    for t in 0..frames {
        for j in 0..points {
            for axis in 0..3 {
                let v = 100.0 * (0.05 * t as f64 + j as f64 + 0.7 * f64::from(axis)).sin() + 17.0 * j as f64;
                let gap = j == 2 && (10..15).contains(&t);
                pos.push(if gap { f64::NAN } else { v });
            }
        }
    }
    let names = ["LASI", "RASI", "LKNE", "RKNE"].map(str::to_owned).to_vec();
    let mut m = Motion::from_rate(pos, frames, names, Units::Mm, rate).unwrap();
    let conf = (0..frames * points).map(|i| (i % 7) as f64 / 8.0).collect();
    m.set_confidence(Some(conf)).unwrap();
    m
}

/// `v` rounded to the wire's `f32`.
#[expect(
    clippy::cast_possible_truncation,
    reason = "the test mirrors the wire's f32 rounding"
)]
fn f32_round(v: f64) -> f64 {
    f64::from(v as f32)
}

fn same(a: f64, b: f64) -> bool {
    (a.is_nan() && b.is_nan()) || a == b
}

#[test]
fn round_trip_keeps_values_names_units_rate_confidence() {
    let m = motion(60, 120.0);
    let bytes = write_mcap_bytes(&m, NAME).unwrap();
    let back = read_mcap_bytes(&bytes, NAME, &McapOptions::default()).unwrap();
    assert_eq!(back.frames(), m.frames());
    assert_eq!(back.names(), m.names());
    assert_eq!(back.units(), Units::Mm);
    assert_eq!(back.rate(), Some(120.0));
    assert_eq!(back.timestamps_ns(), m.timestamps_ns());
    for (i, (&a, &b)) in m.positions().iter().zip(back.positions()).enumerate() {
        assert!(same(f32_round(a), b), "coordinate {i}: {a} -> {b}");
    }
    for (i, (&a, &b)) in m
        .confidence()
        .unwrap()
        .iter()
        .zip(back.confidence().unwrap())
        .enumerate()
    {
        assert!(same(f32_round(a), b), "confidence {i}: {a} -> {b}");
    }
    // NaN in, missing out.
    assert!(back.is_missing(12, 2));
    assert_eq!(back.provenance()[(12 * 4 + 2) * 3], Missing);
    assert_eq!(back.provenance()[0], Provenance::Measured);
}

#[test]
fn variable_rate_keeps_timestamps_and_estimates_median_rate() {
    // 100 Hz with jitter and one dropped frame.
    let ts: Vec<i64> = (0..50_i64)
        .filter(|&t| t != 20)
        .map(|t| t * 10_000_000 + (t % 3) * 1000 + 1_700_000_000_000_000_000)
        .collect();
    let pos: Vec<f64> = (0..ts.len() * 3).map(|i| i as f64 * 0.25).collect();
    let m = Motion::from_timestamps(pos, vec!["nose".into()], Units::M, ts.clone(), None).unwrap();
    let bytes = write_mcap_bytes(&m, NAME).unwrap();
    let back = read_mcap_bytes(&bytes, NAME, &McapOptions::default()).unwrap();
    assert_eq!(back.timestamps_ns(), ts.as_slice());
    assert_eq!(back.rate(), None);
    let rate = back.effective_rate().unwrap();
    assert!((rate - 100.0).abs() < 0.1, "{rate}");
    assert_eq!(back.confidence(), None);
    assert_eq!(back.positions(), m.positions());
}

#[test]
fn read_and_write_pick_mcap_from_the_extension() {
    assert_eq!(Format::from_extension("MCAP"), Some(Format::Mcap));
    assert!(Format::Mcap.can_write());
    let dir = std::env::temp_dir().join(format!("skelfilt-io-mcap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("walk.mcap");
    let m = motion(30, 100.0);
    io::write(&path, &m).unwrap();
    let back = io::read(&path).unwrap();
    assert_eq!(back.frames(), 30);
    assert_eq!(back.names(), m.names());
    // The file is one raw channel with one message per frame in the documented layout.
    let bytes = std::fs::read(&path).unwrap();
    let mut n = 0;
    for (t, msg) in mcap::MessageStream::new(&bytes).unwrap().enumerate() {
        let msg = msg.unwrap();
        assert_eq!(msg.channel.topic, "skelfilt/raw");
        assert_eq!(msg.channel.schema.as_ref().unwrap().name, RAW_TYPE_NAME);
        let f = FrameView::new(FrameKind::Raw, &msg.data).unwrap();
        assert_eq!((f.stream_id(), f.point_count(), f.seq()), (0, 4, t as u64));
        assert_eq!(f.t_ns(), m.timestamps_ns()[t]);
        assert_eq!(msg.log_time, u64::try_from(m.timestamps_ns()[t]).unwrap());
        assert!(f.xyz(3 * 4).is_nan(), "coordinates past point_count are NaN");
        n += 1;
    }
    assert_eq!(n, 30);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A channel to build test files with: (schema name, schema encoding, message encoding, topic, metadata).
struct Chan<'a> {
    schema: &'a str,
    schema_encoding: &'a str,
    message_encoding: &'a str,
    topic: &'a str,
    meta: BTreeMap<String, String>,
}

fn chan<'a>(schema: &'a str, topic: &'a str) -> Chan<'a> {
    Chan {
        schema,
        schema_encoding: SCHEMA_ENCODING,
        message_encoding: MESSAGE_ENCODING,
        topic,
        meta: BTreeMap::new(),
    }
}

/// An MCAP file with `channels` and `messages` (channel index, log time, bytes), in that order.
fn build(channels: &[Chan<'_>], messages: &[(usize, u64, Vec<u8>)]) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::Cursor::new(Vec::new()))
        .unwrap();
    let ids: Vec<u16> = channels
        .iter()
        .map(|c| {
            let s = w
                .add_schema(c.schema, c.schema_encoding, wire::C_HEADER.as_bytes())
                .unwrap();
            w.add_channel(s, c.topic, c.message_encoding, &c.meta).unwrap()
        })
        .collect();
    for (seq, (c, log_time, data)) in messages.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: ids[*c],
            sequence: u32::try_from(seq).unwrap(),
            log_time: *log_time,
            publish_time: *log_time,
        };
        w.write_to_known_channel(&header, data).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// A raw frame whose coordinate `i` is `base + i`.
fn raw(stream_id: u32, points: u32, seq: u64, t_ns: i64, base: f32) -> Vec<u8> {
    let xyz: Vec<f32> = (0..3 * points.min(128)).map(|i| base + i as f32).collect();
    let mut out = Vec::new();
    let header = RawHeader {
        stream_id,
        point_count: points,
        seq,
        t_ns,
    };
    wire::encode_raw(&mut out, &header, &xyz, &[]);
    out
}

/// A refined frame built byte by byte from the documented offsets.
fn refined(stream_id: u32, points: u32, t_ns: i64, xyz: &[f32], provenance: &[u8]) -> Vec<u8> {
    let mut b = vec![0_u8; wire::refined::SIZE];
    b[wire::refined::STREAM_ID..][..4].copy_from_slice(&stream_id.to_le_bytes());
    b[wire::refined::POINT_COUNT..][..4].copy_from_slice(&points.to_le_bytes());
    b[wire::refined::SEQ..][..8].copy_from_slice(&7_u64.to_le_bytes());
    b[wire::refined::T_NS..][..8].copy_from_slice(&t_ns.to_le_bytes());
    b[wire::refined::PROCESSING_NS..][..8].copy_from_slice(&1234_u64.to_le_bytes());
    for i in 0..MAX_COORDS {
        let v = xyz.get(i).copied().unwrap_or(f32::NAN);
        b[wire::refined::XYZ + 4 * i..][..4].copy_from_slice(&v.to_le_bytes());
    }
    for j in 0..MAX_POINTS {
        b[wire::refined::CONFIDENCE + 4 * j..][..4].copy_from_slice(&f32::NAN.to_le_bytes());
        b[wire::refined::PROVENANCE + j] = provenance.get(j).copied().unwrap_or(5);
    }
    b
}

fn mcap_err(r: Result<Motion, IoError>) -> (Option<usize>, String) {
    match r {
        Err(e @ IoError::Mcap { message, .. }) => (message, e.to_string()),
        Err(e) => panic!("expected IoError::Mcap, got {e}"),
        Ok(m) => panic!("expected an error, got {} frames", m.frames()),
    }
}

#[test]
fn streams_are_split_by_channel_and_stream_id() {
    let mut named = chan(RAW_TYPE_NAME, "cam/raw");
    named.meta.insert("point_names".into(), "a\nb".into());
    let channels = [named, chan(REFINED_TYPE_NAME, "cam/refined")];
    let messages = vec![
        (0, 10, raw(0, 2, 0, 1_000, 0.0)),
        (0, 11, raw(3, 1, 0, 5_000, 50.0)),
        (0, 12, raw(0, 2, 1, 2_000, 10.0)),
        (
            1,
            13,
            refined(0, 2, 1_000, &[1.0, 2.0, 3.0, 4.0, f32::NAN, 6.0], &[1, 5]),
        ),
        (0, 14, raw(3, 1, 1, 6_000, 60.0)),
        (
            1,
            15,
            refined(0, 2, 2_000, &[1.5, 2.5, 3.5, 4.5, 5.5, 6.5], &[3, 2]),
        ),
    ];
    let bytes = build(&channels, &messages);

    let all = read_mcap_streams(&bytes, NAME).unwrap();
    let keys: Vec<(FrameKind, u32, usize)> = all
        .iter()
        .map(|s| (s.channel, s.stream_id, s.motion.frames()))
        .collect();
    assert_eq!(
        keys,
        [
            (FrameKind::Raw, 0, 2),
            (FrameKind::Raw, 3, 2),
            (FrameKind::Refined, 0, 2)
        ]
    );
    assert_eq!(all[0].topic, "cam/raw");

    // Two raw streams: the default names them instead of guessing.
    let (at, text) = mcap_err(read_mcap_bytes(&bytes, NAME, &McapOptions::default()));
    assert_eq!(at, None);
    assert!(
        text.contains("test.mcap") && text.contains("streams 0") && text.contains(", 3"),
        "{text}"
    );

    let s3 = read_mcap_bytes(
        &bytes,
        NAME,
        &McapOptions {
            stream: Some(3),
            channel: FrameKind::Raw,
        },
    )
    .unwrap();
    assert_eq!(s3.names(), ["p0"]);
    assert_eq!(s3.timestamps_ns(), [5_000, 6_000]);
    assert_eq!(s3.frame(1), [60.0, 61.0, 62.0]);
    assert_eq!(s3.units(), Units::M);

    let s0 = read_mcap_bytes(
        &bytes,
        NAME,
        &McapOptions {
            stream: Some(0),
            channel: FrameKind::Raw,
        },
    )
    .unwrap();
    assert_eq!(s0.names(), ["a", "b"]);
    assert_eq!(s0.frame(1), [10.0, 11.0, 12.0, 13.0, 14.0, 15.0]);

    let (_, text) = mcap_err(read_mcap_bytes(
        &bytes,
        NAME,
        &McapOptions {
            stream: Some(9),
            channel: FrameKind::Raw,
        },
    ));
    assert!(text.contains("stream 9"), "{text}");

    let r = read_mcap_bytes(
        &bytes,
        NAME,
        &McapOptions {
            stream: None,
            channel: FrameKind::Refined,
        },
    )
    .unwrap();
    assert_eq!(
        r.provenance()[..6],
        [Filtered, Filtered, Filtered, Missing, Missing, Missing]
    );
    assert_eq!(
        r.provenance()[6..],
        [Predicted, Predicted, Predicted, Filled, Filled, Filled]
    );
    assert!(r.positions()[4].is_nan());
    assert_eq!(r.positions()[11], 6.5);
}

#[test]
fn foreign_channels_are_ignored() {
    let mut other = chan("std_msgs/String", "chatter");
    other.schema_encoding = "ros2msg";
    other.message_encoding = "cdr";
    let bytes = build(
        &[other, chan(RAW_TYPE_NAME, "skelfilt/raw")],
        &[
            (0, 1, vec![1, 2, 3]),
            (1, 2, raw(0, 1, 0, 0, 1.0)),
            (1, 3, raw(0, 1, 1, 10, 2.0)),
        ],
    );
    let m = read_mcap_bytes(&bytes, NAME, &McapOptions::default()).unwrap();
    assert_eq!(m.frames(), 2);
}

#[test]
fn malformed_files_name_the_file_and_message() {
    let good = write_mcap_bytes(&motion(20, 50.0), NAME).unwrap();

    // Not MCAP at all.
    let (at, text) = mcap_err(read_mcap_bytes(
        b"PAR1 this is not mcap at all, really not",
        NAME,
        &McapOptions::default(),
    ));
    assert_eq!(at, None);
    assert!(text.starts_with("test.mcap: MCAP container"), "{text}");
    let mut bad_magic = good.clone();
    bad_magic[1] = b'X';
    assert!(matches!(
        read_mcap_bytes(&bad_magic, NAME, &McapOptions::default()),
        Err(IoError::Mcap { .. })
    ));

    // Truncated: every prefix is an error or a shorter motion, never a panic.
    for n in (0..good.len()).step_by(7) {
        match read_mcap_bytes(&good[..n], NAME, &McapOptions::default()) {
            Ok(m) => assert!(m.frames() <= 20),
            Err(e) => assert!(matches!(e, IoError::Mcap { .. }), "prefix {n}: {e}"),
        }
    }

    // Wrong schema encoding and wrong message encoding.
    let mut c = chan(RAW_TYPE_NAME, "skelfilt/raw");
    c.schema_encoding = "protobuf";
    let bytes = build(&[c], &[(0, 99, raw(0, 1, 0, 0, 0.0))]);
    let (at, text) = mcap_err(read_mcap_bytes(&bytes, NAME, &McapOptions::default()));
    assert_eq!(at, Some(0));
    assert!(
        text.contains("message 0") && text.contains("log time 99") && text.contains("protobuf"),
        "{text}"
    );
    let mut c = chan(RAW_TYPE_NAME, "skelfilt/raw");
    c.message_encoding = "json";
    let bytes = build(&[c], &[(0, 1, raw(0, 1, 0, 0, 0.0))]);
    assert!(
        mcap_err(read_mcap_bytes(&bytes, NAME, &McapOptions::default()))
            .1
            .contains("`json`")
    );

    // No channel of ours.
    let bytes = build(&[chan("Other", "x")], &[(0, 1, vec![0; 8])]);
    let (_, text) = mcap_err(read_mcap_bytes(&bytes, NAME, &McapOptions::default()));
    assert!(text.contains("SkelfiltRawFrameV1"), "{text}");

    // Message problems, each at message 2.
    let cases: [(&str, Vec<u8>); 6] = [
        ("2072 bytes", raw(0, 1, 2, 30, 0.0)[..2071].to_vec()),
        ("point_count 1..=128", raw(0, 129, 2, 30, 0.0)),
        ("point_count 1..=128", raw(0, 0, 2, 30, 0.0)),
        ("point_count 1 as before", raw(0, 2, 2, 30, 0.0)),
        ("t_ns after 20", raw(0, 1, 2, 20, 0.0)),
        ("finite coordinates", raw(0, 1, 2, 30, f32::INFINITY)),
    ];
    for (want, third) in cases {
        let msgs = vec![
            (0, 500, raw(0, 1, 0, 10, 0.0)),
            (0, 501, raw(0, 1, 1, 20, 0.0)),
            (0, 502, third),
        ];
        let bytes = build(&[chan(RAW_TYPE_NAME, "skelfilt/raw")], &msgs);
        let (at, text) = mcap_err(read_mcap_bytes(&bytes, NAME, &McapOptions::default()));
        assert_eq!(at, Some(2), "{text}");
        assert!(
            text.contains(want) && text.contains("log time 502 ns") && text.contains("test.mcap"),
            "{text}"
        );
    }

    // Unknown provenance code on the refined channel.
    let bytes = build(
        &[chan(REFINED_TYPE_NAME, "r")],
        &[(0, 7, refined(0, 1, 0, &[1.0, 2.0, 3.0], &[9]))],
    );
    let opts = McapOptions {
        stream: None,
        channel: FrameKind::Refined,
    };
    assert!(
        mcap_err(read_mcap_bytes(&bytes, NAME, &opts))
            .1
            .contains("provenance code")
    );

    // Bad channel metadata.
    let mut c = chan(RAW_TYPE_NAME, "skelfilt/raw");
    c.meta.insert("units".into(), "furlongs".into());
    let bytes = build(&[c], &[(0, 1, raw(0, 1, 0, 0, 0.0))]);
    assert!(
        mcap_err(read_mcap_bytes(&bytes, NAME, &McapOptions::default()))
            .1
            .contains("furlongs")
    );
}

#[test]
fn corrupted_bytes_never_panic() {
    let good = write_mcap_bytes(&motion(40, 60.0), NAME).unwrap();
    let mut state = 0x9E37_79B9_7F4A_7C15_u64;
    for _ in 0..300 {
        let mut b = good.clone();
        for _ in 0..4 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let i = usize::try_from(state % b.len() as u64).unwrap();
            b[i] ^= u8::try_from(state >> 56).unwrap() | 1;
        }
        let _ = read_mcap_bytes(&b, NAME, &McapOptions::default());
        let _ = read_mcap_streams(&b, NAME);
    }
}

#[test]
fn unwritable_motions_are_errors() {
    let one = |pos: Vec<f64>, names: Vec<String>| Motion::from_rate(pos, 1, names, Units::M, 30.0).unwrap();
    let many: Vec<String> = (0..129).map(|j| format!("m{j}")).collect();
    let m = one(vec![0.0; 129 * 3], many);
    assert!(matches!(
        write_mcap_bytes(&m, NAME),
        Err(IoError::Unwritable { .. })
    ));
    let m = one(vec![0.0; 3], vec!["a\nb".into()]);
    assert!(matches!(
        write_mcap_bytes(&m, NAME),
        Err(IoError::Unwritable { .. })
    ));
    let m = one(vec![1e39, 0.0, 0.0], vec!["a".into()]);
    let e = write_mcap_bytes(&m, NAME).unwrap_err();
    assert!(e.to_string().contains("frame 0 point 0 axis 0"), "{e}");
    let m = one(vec![0.0, f64::NEG_INFINITY, 0.0], vec!["a".into()]);
    let e = write_mcap_bytes(&m, NAME).unwrap_err();
    assert!(e.to_string().contains("frame 0 point 0 axis 1"), "{e}");
    // 128 points is the limit and works.
    let max: Vec<String> = (0..128).map(|j| format!("m{j}")).collect();
    let m = one(vec![1.0; 128 * 3], max);
    let back = read_mcap_bytes(
        &write_mcap_bytes(&m, NAME).unwrap(),
        NAME,
        &McapOptions::default(),
    )
    .unwrap();
    assert_eq!(back.points(), 128);
}

#[test]
fn layout_constants_match_the_c_declaration() {
    assert_eq!(wire::raw::SIZE, 2072);
    assert_eq!(wire::refined::SIZE, 2216);
    assert!(wire::C_HEADER.contains("\"SkelfiltRawFrameV1\", 2072 bytes"));
    assert!(wire::C_HEADER.contains("\"SkelfiltRefinedFrameV1\", 2216 bytes"));
    let b = raw(5, 2, 9, -4, 1.0);
    let f = FrameView::new(FrameKind::Raw, &b).unwrap();
    assert_eq!((f.stream_id(), f.point_count(), f.seq(), f.t_ns()), (5, 2, 9, -4));
    assert_eq!((f.xyz(5), f.provenance(0), f.daemon_seq()), (6.0, None, None));
    assert!(f.xyz(6).is_nan() && f.confidence(0).is_nan());
    assert!(FrameView::new(FrameKind::Refined, &b).is_err());
}

/// `motion(frames, rate)` with a second, long gap (point 1, frames 20..50, longer than the preset's 20-frame
/// limit, so it stays missing) besides the short one it already has.
fn motion_with_gaps(frames: usize, rate: f64) -> Motion {
    let mut m = motion(frames, rate);
    for t in 20..50 {
        m.frame_mut(t)[3..6].fill(f64::NAN);
    }
    let pos = m.positions().to_vec();
    let plain: Vec<Provenance> = pos
        .iter()
        .map(|v| if v.is_nan() { Missing } else { Provenance::Measured })
        .collect();
    m.set_provenance(plain).unwrap();
    m
}

#[test]
fn a_refined_motion_keeps_its_provenance_in_the_refined_channel() {
    let input = motion_with_gaps(90, 120.0);
    let refined = skelfilt::pipeline::Pipeline::preset("pose2sim")
        .unwrap()
        .run_offline(&input)
        .unwrap()
        .motion;
    // The test means something only if the pipeline filtered, filled and left a gap.
    for flag in [Filtered, Filled, Missing] {
        assert!(
            refined.provenance().contains(&flag),
            "no {flag:?} in the refined motion"
        );
    }
    let bytes = write_mcap_bytes(&refined, NAME).unwrap();

    let streams = read_mcap_streams(&bytes, NAME).unwrap();
    let keys: Vec<(FrameKind, &str, u32)> = streams
        .iter()
        .map(|s| (s.channel, s.topic.as_str(), s.stream_id))
        .collect();
    assert_eq!(
        keys,
        [
            (FrameKind::Raw, "skelfilt/raw", 0),
            (FrameKind::Refined, "skelfilt/refined", 0)
        ]
    );
    let options = McapOptions {
        stream: None,
        channel: FrameKind::Refined,
    };
    let back = read_mcap_bytes(&bytes, NAME, &options).unwrap();
    assert_eq!(back.provenance(), refined.provenance());
    assert_eq!(back.timestamps_ns(), refined.timestamps_ns());
    assert_eq!(
        (back.names(), back.units(), back.rate()),
        (refined.names(), Units::Mm, Some(120.0))
    );
    for (i, (&a, &b)) in refined.positions().iter().zip(back.positions()).enumerate() {
        assert!(
            (a.is_nan() && b.is_nan()) || f32_round(a).to_bits() == b.to_bits(),
            "coordinate {i}: {a} -> {b}"
        );
    }
    for (&a, &b) in refined
        .confidence()
        .unwrap()
        .iter()
        .zip(back.confidence().unwrap())
    {
        assert!(same(f32_round(a), b));
    }
    // The raw channel holds the same coordinates (what `skelfilt replay` publishes), without provenance.
    let raw = read_mcap_bytes(&bytes, NAME, &McapOptions::default()).unwrap();
    assert_eq!(raw.positions().len(), back.positions().len());
    assert!(
        raw.positions()
            .iter()
            .zip(back.positions())
            .all(|(&a, &b)| same(a, b))
    );
    assert!(!raw.provenance().contains(&Filtered));

    // Messages of both channels carry the frame index and the same times; refined frames count daemon_seq.
    let mut per_channel = [0_u64; 2];
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        let kind = FrameKind::from_type_name(&msg.channel.schema.as_ref().unwrap().name).unwrap();
        let f = FrameView::new(kind, &msg.data).unwrap();
        let t = &mut per_channel[usize::from(kind == FrameKind::Refined)];
        assert_eq!(f.seq(), *t);
        assert_eq!(
            msg.log_time,
            u64::try_from(refined.timestamps_ns()[usize::try_from(*t).unwrap()]).unwrap()
        );
        if kind == FrameKind::Refined {
            assert_eq!((f.daemon_seq(), f.processing_ns()), (Some(*t), Some(0)));
            assert_eq!(
                f.provenance(4),
                Some(Missing.code()),
                "codes past point_count are missing"
            );
        }
        *t += 1;
    }
    assert_eq!(per_channel, [90, 90]);
}

#[test]
fn a_point_with_mixed_flags_is_stored_with_its_largest_present_flag() {
    let pos = vec![1.0, 2.0, 3.0, 4.0, f64::NAN, 6.0, f64::NAN, f64::NAN, f64::NAN];
    let mut m = Motion::from_rate(pos, 1, vec!["a".into(), "b".into(), "c".into()], Units::M, 30.0).unwrap();
    // a: measured, predicted, measured; b: filled, (NaN flagged rejected), filtered; c: all NaN.
    m.set_provenance(vec![
        Provenance::Measured,
        Predicted,
        Provenance::Measured,
        Filled,
        Provenance::Rejected,
        Filtered,
        Missing,
        Missing,
        Missing,
    ])
    .unwrap();
    let bytes = write_mcap_bytes(&m, NAME).unwrap();
    let options = McapOptions {
        stream: None,
        channel: FrameKind::Refined,
    };
    let back = read_mcap_bytes(&bytes, NAME, &options).unwrap();
    assert_eq!(
        back.provenance(),
        [
            Predicted, Predicted, Predicted, Filled, Missing, Filled, Missing, Missing, Missing
        ]
    );
}
