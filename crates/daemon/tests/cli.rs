//! The `skelfilt` program end to end: `demo` with no files, `info` and `refine` on a shared recording.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn skelfilt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skelfilt"))
        .args(args)
        .output()
        .expect("the skelfilt binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The shared data folder: `SKELFILT_DATA`, or `../shared/data` next to the repository.
fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

fn shared_trc() -> PathBuf {
    let p = data_dir().join("clean/cmu_02_03_run_joints.trc");
    assert!(
        p.is_file(),
        "shared recording missing: {} (set SKELFILT_DATA)",
        p.display()
    );
    p
}

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skelfilt-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn demo_runs_without_files_and_prints_a_table() {
    let out = skelfilt(&["demo"]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "stderr: {}", text(&out.stderr));
    assert!(
        stdout.contains("| method | look-ahead | MPJPE raw (mm) | MPJPE refined (mm) |"),
        "{stdout}"
    );
    let rows: Vec<Vec<&str>> = stdout
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| method"))
        .map(|l| l.split('|').map(str::trim).filter(|c| !c.is_empty()).collect())
        .collect();
    let methods: Vec<&str> = rows.iter().map(|r| r[0]).collect();
    for preset in ["pose2sim", "biomech", "kinect", "mediapipe", "kalman"] {
        assert!(methods.contains(&preset), "{preset} missing from {stdout}");
    }
    for r in &rows {
        let raw: f64 = r[2].parse().unwrap();
        let refined: f64 = r[3]
            .parse()
            .unwrap_or_else(|_| panic!("row {r:?} failed:\n{stdout}"));
        assert!(refined < raw, "{} did not improve: {refined} >= {raw}", r[0]);
    }
    let offline = rows.iter().find(|r| r[0] == "pose2sim").unwrap();
    assert_eq!(offline[1], "offline");
    let causal = rows.iter().find(|r| r[0] == "mediapipe").unwrap();
    assert_eq!(causal[1], "0 frames");
    // Seeded: a second run prints the same errors (everything but the time column).
    let again = text(&skelfilt(&["demo", "--presets", "mediapipe"]).stdout);
    let errors = |s: &str| {
        s.lines()
            .find(|l| l.starts_with("| mediapipe"))
            .and_then(|l| l.rsplitn(3, '|').nth(2))
            .map(str::to_owned)
    };
    assert_eq!(errors(&stdout), errors(&again));
    assert!(errors(&stdout).is_some());
    let bad = skelfilt(&["demo", "--presets", "kalmann"]);
    assert!(!bad.status.success());
    assert!(
        text(&bad.stderr).contains("unknown preset `kalmann`"),
        "{}",
        text(&bad.stderr)
    );
}

#[test]
fn info_describes_the_recording() {
    let trc = shared_trc();
    let out = skelfilt(&["info", trc.to_str().unwrap()]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "stderr: {}", text(&out.stderr));
    let m = skelfilt::io::read(&trc).unwrap();
    assert!(stdout.contains(&format!("frames:    {}", m.frames())), "{stdout}");
    assert!(stdout.contains(&format!("points:    {}", m.points())), "{stdout}");
    assert!(stdout.contains("units:     mm"), "{stdout}");
    assert_eq!(
        stdout
            .lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| point"))
            .count(),
        m.points()
    );
}

#[test]
fn refine_with_a_preset_writes_a_file_that_reads_back() {
    let trc = shared_trc();
    let dir = scratch("preset");
    let out_path = dir.join("refined.trc");
    let flags = dir.join("flags.csv");
    let report = dir.join("report.json");
    let out = skelfilt(&[
        "refine",
        trc.to_str().unwrap(),
        "-o",
        out_path.to_str().unwrap(),
        "--preset",
        "pose2sim",
        "--provenance",
        flags.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "stderr: {}", text(&out.stderr));
    let input = skelfilt::io::read(&trc).unwrap();
    let refined = skelfilt::io::read(&out_path).unwrap();
    assert_eq!(
        (refined.frames(), refined.points()),
        (input.frames(), input.points())
    );
    assert_eq!(refined.names(), input.names());
    // Smoothed, but close to the clean input (a 6 Hz low-pass of a run, in mm).
    assert_ne!(refined.positions(), input.positions());
    let mean_dev = refined
        .positions()
        .iter()
        .zip(input.positions())
        .map(|(a, b)| (a - b).abs())
        .sum::<f64>()
        / input.positions().len() as f64;
    assert!(mean_dev > 0.01 && mean_dev < 20.0, "mean deviation {mean_dev} mm");
    let csv = std::fs::read_to_string(&flags).unwrap();
    assert_eq!(csv.lines().count(), input.frames() + 1);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(header.len(), 2 + 3 * input.points());
    assert!(
        csv.lines().nth(1).unwrap().split(',').skip(2).all(|c| c == "1"),
        "all filtered"
    );
    let json = std::fs::read_to_string(&report).unwrap();
    assert!(json.contains("\"gaps_filled\""), "{json}");
}

#[test]
fn refine_resamples_the_result_with_rate() {
    // The 120 Hz run refined at its own rate, then written at 60 Hz. The file's times are rounded to the
    // microsecond, so 60 Hz grid times fall within a microsecond of every other refined frame: the resampled
    // values are those frames' to well under a micrometre of motion.
    let trc = shared_trc();
    let dir = scratch("rate");
    let (native, halved) = (dir.join("native.csv"), dir.join("halved.csv"));
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "refine",
            trc.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--preset",
            "kalman",
        ];
        args.extend_from_slice(extra);
        let o = skelfilt(&args);
        assert!(o.status.success(), "stderr: {}", text(&o.stderr));
        text(&o.stderr)
    };
    run(&native, &[]);
    let log = run(&halved, &["--rate", "60"]);
    assert!(log.contains("resampled to 60 Hz"), "{log}");
    let (a, b) = (
        skelfilt::io::read(&native).unwrap(),
        skelfilt::io::read(&halved).unwrap(),
    );
    assert!(
        b.frames().abs_diff(a.frames() / 2) <= 1,
        "{} from {}",
        b.frames(),
        a.frames()
    );
    for k in 0..b.frames() {
        let (tb, ta) = (b.timestamps_ns()[k], a.timestamps_ns()[2 * k]);
        assert!((tb - ta).abs() <= 1_000, "frame {k}: {tb} ns against {ta} ns");
        let worst = b
            .frame(k)
            .iter()
            .zip(a.frame(2 * k))
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.01,
            "frame {k} differs from refined frame {} by {worst} mm",
            2 * k
        );
    }
    let bad = skelfilt(&[
        "refine",
        trc.to_str().unwrap(),
        "-o",
        halved.to_str().unwrap(),
        "--preset",
        "kalman",
        "--rate=0",
    ]);
    assert!(!bad.status.success());
    assert!(
        text(&bad.stderr).contains("resampling the result to 0 Hz"),
        "{}",
        text(&bad.stderr)
    );
}

#[test]
fn refine_with_one_filter_and_any_format() {
    let trc = shared_trc();
    let dir = scratch("filter");
    let out_path = dir.join("refined.csv");
    let out = skelfilt(&[
        "refine",
        trc.to_str().unwrap(),
        "-o",
        out_path.to_str().unwrap(),
        "--filter",
        "one_euro",
        "--param",
        "min_cutoff=2",
        "--param",
        "beta=0.1",
    ]);
    assert!(out.status.success(), "stderr: {}", text(&out.stderr));
    let refined = skelfilt::io::read(&out_path).unwrap();
    assert_eq!(refined.frames(), skelfilt::io::read(&trc).unwrap().frames());
    assert!(text(&out.stderr).contains("one_euro"));
}

#[test]
fn refine_errors_name_what_is_wrong() {
    let trc = shared_trc();
    let dir = scratch("errors");
    let out_path = dir.join("x.trc");
    let out = skelfilt(&[
        "refine",
        trc.to_str().unwrap(),
        "-o",
        out_path.to_str().unwrap(),
        "--filter",
        "butterworth",
        "--param",
        "cutof_hz=6",
    ]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("cutof_hz"), "{}", text(&out.stderr));
    let config = dir.join("bad.toml");
    std::fs::write(
        &config,
        "[[stage]]\nkind = \"ema\"\n\n[[stage]]\nkind = \"hampel\"\nwindw = 5\n",
    )
    .unwrap();
    let out = skelfilt(&[
        "refine",
        trc.to_str().unwrap(),
        "-o",
        out_path.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    let stderr = text(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("windw") && stderr.contains("line 6") && stderr.contains("stage 1"),
        "{stderr}"
    );
    assert!(!out_path.exists(), "nothing written on error");
    // A method is required, and presets are checked by name.
    assert!(
        !skelfilt(&["refine", trc.to_str().unwrap(), "-o", out_path.to_str().unwrap()])
            .status
            .success()
    );
    let out = skelfilt(&["refine", trc.to_str().unwrap(), "-o", "y.trc", "--preset", "nope"]);
    assert!(text(&out.stderr).contains("pose2sim"));
}

#[test]
fn refine_writes_c3d_holding_the_same_result_as_trc() {
    let trc = shared_trc();
    let dir = scratch("c3d");
    let run = |out: &Path| {
        let o = skelfilt(&[
            "refine",
            trc.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--preset",
            "pose2sim",
        ]);
        assert!(o.status.success(), "stderr: {}", text(&o.stderr));
    };
    let (c3d_path, trc_path) = (dir.join("refined.c3d"), dir.join("refined.trc"));
    run(&c3d_path);
    run(&trc_path);
    let keep_zeros = skelfilt::io::C3dOptions {
        zero_is_missing: false,
        ..skelfilt::io::C3dOptions::default()
    };
    let c3d = skelfilt::io::read_c3d_with(&c3d_path, &keep_zeros).unwrap();
    let reference = skelfilt::io::read(&trc_path).unwrap();
    assert_eq!(c3d.names(), reference.names());
    assert_eq!(c3d.frames(), reference.frames());
    assert_eq!(c3d.units(), reference.units());
    for (a, b) in c3d.positions().iter().zip(reference.positions()) {
        #[expect(clippy::cast_possible_truncation, reason = "C3D stores f32")]
        let b32 = f64::from(*b as f32);
        assert!(
            a.to_bits() == b32.to_bits() || (a.is_nan() && b.is_nan()),
            "{a} vs {b}"
        );
    }
}
