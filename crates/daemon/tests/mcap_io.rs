//! MCAP as a file format: a recording written by the recorder of `skelfilt record` reads back through
//! `skelfilt::io` bit for bit; `skelfilt refine` and `skelfilt info` take `.mcap`; a `.mcap` written by
//! `skelfilt refine` is what `skelfilt replay` reads.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use skelfilt::io::wire::FrameKind;
use skelfilt::io::{McapOptions, read_mcap_bytes, read_mcap_streams};
use skelfilt::{Provenance, Units};
use skelfilt_daemon::record::Recorder;
use skelfilt_daemon::replay::read_raw_frames;
use skelfilt_daemon::wire::{RawFrame, RefinedFrame};

fn skelfilt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skelfilt"))
        .args(args)
        .output()
        .expect("the skelfilt binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skelfilt-mcap-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// A raw frame of `stream` with `points` points at step `k`: irregular spacing, a gap, awkward values.
fn raw(stream: u32, points: u32, k: u64) -> RawFrame {
    let mut f = RawFrame {
        stream_id: stream,
        point_count: points,
        seq: k,
        // ~30 Hz with jitter, epoch far from 0 as a real clock gives.
        t_ns: 1_765_000_000_000_000_000
            + i64::try_from(k).unwrap() * 33_333_333
            + i64::try_from(k % 5).unwrap() * 997,
        ..RawFrame::default()
    };
    for i in 0..3 * points as usize {
        #[expect(clippy::cast_possible_truncation, reason = "test values")]
        let v = ((k as f64 * 0.1 + i as f64).sin() * 1.234_567_9e3 + f64::from(stream)) as f32;
        f.xyz[i] = v;
    }
    if (7..10).contains(&k) {
        f.xyz[3..6].fill(f32::NAN);
    }
    for j in 0..points as usize {
        #[expect(clippy::cast_precision_loss, reason = "test values")]
        let c = ((usize::try_from(k).unwrap() + j) % 9) as f32 / 8.0;
        f.confidence[j] = c;
    }
    f
}

fn refined_of(raw: &RawFrame, daemon_seq: u64) -> RefinedFrame {
    let mut r = RefinedFrame {
        stream_id: raw.stream_id,
        point_count: raw.point_count,
        seq: raw.seq,
        t_ns: raw.t_ns,
        processing_ns: 4000 + daemon_seq,
        daemon_seq,
        xyz: raw.xyz,
        confidence: raw.confidence,
        ..RefinedFrame::default()
    };
    for j in 0..raw.point_count as usize {
        let missing = r.xyz[3 * j].is_nan();
        r.provenance[j] = if missing {
            5
        } else {
            u8::try_from((usize::try_from(raw.seq).unwrap() + j) % 4).unwrap()
        };
    }
    r
}

/// What was recorded for one frame: time, coordinates, confidences, provenance codes (refined only).
type Sent<'a> = (i64, &'a [f32], &'a [f32], Option<&'a [u8]>);

fn same_bits(a: f32, b: f64) -> bool {
    #[expect(
        clippy::cast_possible_truncation,
        reason = "f64 from f32 converts back exactly"
    )]
    let b = b as f32;
    (a.is_nan() && b.is_nan()) || a.to_bits() == b.to_bits()
}

#[test]
fn recorder_output_reads_back_bit_equal() {
    let dir = scratch("recorder");
    let path = dir.join("rec.mcap");
    let names: Vec<String> = ["head", "lhand", "rhand"].map(str::to_owned).to_vec();
    let mut rec =
        Recorder::create_with_layout(&path, "skelfilt/raw", "skelfilt/refined", Units::Mm, &names).unwrap();
    let mut raws = Vec::new();
    let mut refs = Vec::new();
    let mut daemon_seq = 0;
    for k in 0..40 {
        for (stream, points) in [(0, 3), (7, 2)] {
            let f = raw(stream, points, k);
            rec.write_raw(&f, 1_000 + k).unwrap();
            raws.push(f);
            let r = refined_of(&f, daemon_seq);
            daemon_seq += 1;
            rec.write_refined(&r, 2_000 + k).unwrap();
            refs.push(r);
        }
    }
    let summary = rec.finish().unwrap();
    assert_eq!((summary.raw, summary.refined), (80, 80));

    let bytes = std::fs::read(&path).unwrap();
    let streams = read_mcap_streams(&bytes, &path).unwrap();
    let keys: Vec<(FrameKind, u32)> = streams.iter().map(|s| (s.channel, s.stream_id)).collect();
    assert_eq!(
        keys,
        [
            (FrameKind::Raw, 0),
            (FrameKind::Raw, 7),
            (FrameKind::Refined, 0),
            (FrameKind::Refined, 7)
        ]
    );
    for s in &streams {
        let m = &s.motion;
        let points = m.points();
        // Names from the recorder's metadata where the count matches, else p0, p1, ...
        if s.stream_id == 0 {
            assert_eq!(m.names(), names.as_slice());
        } else {
            assert_eq!(m.names(), ["p0", "p1"]);
        }
        assert_eq!(m.units(), Units::Mm);
        let sent: Vec<Sent<'_>> = if s.channel == FrameKind::Raw {
            raws.iter()
                .filter(|f| f.stream_id == s.stream_id)
                .map(|f| (f.t_ns, f.coords(), &f.confidence[..points], None))
                .collect()
        } else {
            refs.iter()
                .filter(|f| f.stream_id == s.stream_id)
                .map(|f| {
                    (
                        f.t_ns,
                        f.coords(),
                        &f.confidence[..points],
                        Some(&f.provenance[..points]),
                    )
                })
                .collect()
        };
        assert_eq!(m.frames(), sent.len());
        let conf = m.confidence().expect("confidence recorded");
        for (t, (t_ns, xyz, c, prov)) in sent.iter().enumerate() {
            assert_eq!(m.timestamps_ns()[t], *t_ns);
            for (i, &v) in xyz.iter().enumerate() {
                assert!(
                    same_bits(v, m.frame(t)[i]),
                    "{:?} stream {} frame {t} coord {i}",
                    s.channel,
                    s.stream_id
                );
            }
            for (j, &v) in c.iter().enumerate() {
                assert!(same_bits(v, conf[t * points + j]));
            }
            let flags = &m.provenance()[t * points * 3..(t + 1) * points * 3];
            for j in 0..points {
                let want = match prov {
                    Some(p) => Provenance::from_code(p[j]).unwrap(),
                    None if xyz[3 * j].is_nan() => Provenance::Missing,
                    None => Provenance::Measured,
                };
                assert_eq!(flags[3 * j], want, "frame {t} point {j}");
            }
        }
        // Variable rate is kept in the timestamps; the rate is their median.
        let rate = m.effective_rate().unwrap();
        assert!((rate - 30.0).abs() < 0.01, "{rate}");
    }

    // Two streams on the raw channel: the default asks which one.
    let e = read_mcap_bytes(&bytes, &path, &McapOptions::default()).unwrap_err();
    assert!(
        e.to_string().contains("streams 0") && e.to_string().contains("7 ("),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn refine_and_info_take_mcap_and_write_what_replay_reads() {
    let dir = scratch("cli");
    let rec = dir.join("rec.mcap");
    let mut w = Recorder::create(&rec, "skelfilt/raw", "skelfilt/refined").unwrap();
    for k in 0..90 {
        w.write_raw(&raw(0, 3, k), k).unwrap();
        w.write_raw(&raw(4, 3, k), k).unwrap();
        w.write_refined(&refined_of(&raw(4, 3, k), k), k).unwrap();
    }
    w.finish().unwrap();

    let out = skelfilt(&["info", rec.to_str().unwrap()]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(stdout.contains("streams:   3"), "{stdout}");
    assert!(stdout.contains("| raw | skelfilt/raw | 4 | 90 | 3 |"), "{stdout}");
    assert!(
        stdout.contains("| refined | skelfilt/refined | 4 | 90 | 3 |"),
        "{stdout}"
    );

    // Two raw streams: refine needs --stream, and says which exist.
    let trc = dir.join("s4.trc");
    let (rec_s, trc_s) = (rec.to_str().unwrap(), trc.to_str().unwrap());
    let out = skelfilt(&["refine", rec_s, "-o", trc_s, "--preset", "kalman"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("streams 0"), "{}", text(&out.stderr));
    let out = skelfilt(&[
        "refine", rec_s, "-o", trc_s, "--preset", "kalman", "--stream", "4",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let m = skelfilt::io::read(&trc).unwrap();
    assert_eq!((m.frames(), m.points()), (90, 3));
    let out = skelfilt(&[
        "refine",
        rec_s,
        "-o",
        trc_s,
        "--preset",
        "kalman",
        "--channel",
        "refined",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    // --stream on a TRC input is an error, not ignored.
    let out = skelfilt(&[
        "refine", trc_s, "-o", trc_s, "--preset", "kalman", "--stream", "1",
    ]);
    assert!(!out.status.success());

    // A shared TRC refined into MCAP: replay's reader sees one raw frame per input frame.
    let shared = data_dir().join("clean/cmu_02_03_run_joints.trc");
    assert!(
        shared.is_file(),
        "shared recording missing: {} (set SKELFILT_DATA)",
        shared.display()
    );
    let out_mcap = dir.join("run.mcap");
    let out = skelfilt(&[
        "refine",
        shared.to_str().unwrap(),
        "-o",
        out_mcap.to_str().unwrap(),
        "--preset",
        "kalman",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let input = skelfilt::io::read(&shared).unwrap();
    let frames = read_raw_frames(&out_mcap).unwrap();
    assert_eq!(frames.len(), input.frames());
    assert!(
        frames
            .iter()
            .all(|f| f.frame.point_count as usize == input.points() && f.frame.stream_id == 0)
    );
    let back = skelfilt::io::read(&out_mcap).unwrap();
    assert_eq!(back.names(), input.names());
    assert_eq!(back.timestamps_ns(), input.timestamps_ns());
    // Replay paces by log_time: it starts at 0 and follows the frame times.
    let dt = frames[1].log_time - frames[0].log_time;
    assert_eq!(frames[0].log_time, 0);
    assert_eq!(
        i64::try_from(dt).unwrap(),
        input.timestamps_ns()[1] - input.timestamps_ns()[0]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn refine_to_mcap_keeps_provenance_in_a_refined_channel() {
    let dir = scratch("provenance");
    let input_path = data_dir().join("gaps/btk_gait.trc");
    assert!(
        input_path.is_file(),
        "shared recording missing: {} (set SKELFILT_DATA)",
        input_path.display()
    );
    let out_mcap = dir.join("gait.mcap");
    let flags_csv = dir.join("flags.csv");
    let out = skelfilt(&[
        "refine",
        input_path.to_str().unwrap(),
        "-o",
        out_mcap.to_str().unwrap(),
        "--preset",
        "pose2sim",
        "--provenance",
        flags_csv.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));

    // The same run in-process: what the file must hold.
    let input = skelfilt::io::read(&input_path).unwrap();
    let expected = skelfilt::pipeline::Pipeline::preset("pose2sim")
        .unwrap()
        .run_offline(&input)
        .unwrap()
        .motion;
    for flag in [Provenance::Filtered, Provenance::Filled] {
        assert!(
            expected.provenance().contains(&flag),
            "the run has {flag:?} samples"
        );
    }

    let bytes = std::fs::read(&out_mcap).unwrap();
    let refined = McapOptions {
        stream: None,
        channel: FrameKind::Refined,
    };
    let back = read_mcap_bytes(&bytes, &out_mcap, &refined).unwrap();
    assert_eq!(back.provenance(), expected.provenance(), "provenance identical");
    assert_eq!(back.names(), expected.names());
    assert_eq!(back.timestamps_ns(), expected.timestamps_ns());
    assert_eq!(back.rate(), expected.rate());
    for (i, (&want, &got)) in expected.positions().iter().zip(back.positions()).enumerate() {
        #[expect(clippy::cast_possible_truncation, reason = "the file stores f32")]
        let want = want as f32;
        assert!(same_bits(want, got), "coordinate {i}: {want} -> {got}");
    }
    // The provenance CSV of the same run says the same, code for code.
    let csv = std::fs::read_to_string(&flags_csv).unwrap();
    let codes: Vec<u8> = csv
        .lines()
        .skip(1)
        .flat_map(|l| l.split(',').skip(2).map(|c| c.parse::<u8>().unwrap()))
        .collect();
    let file_codes: Vec<u8> = back.provenance().iter().map(|p| p.code()).collect();
    assert_eq!(codes, file_codes);

    // info lists both channels; refine reads the refined channel; replay reads the raw one.
    let out = skelfilt(&["info", out_mcap.to_str().unwrap()]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let frames = input.frames();
    let points = input.points();
    for channel in ["| raw | skelfilt/raw | 0 |", "| refined | skelfilt/refined | 0 |"] {
        assert!(
            stdout.contains(&format!("{channel} {frames} | {points} |")),
            "{stdout}"
        );
    }
    let again = dir.join("again.trc");
    let out = skelfilt(&[
        "refine",
        out_mcap.to_str().unwrap(),
        "--channel",
        "refined",
        "-o",
        again.to_str().unwrap(),
        "--preset",
        "kalman",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(read_raw_frames(&out_mcap).unwrap().len(), frames);
    std::fs::remove_dir_all(&dir).unwrap();
}
