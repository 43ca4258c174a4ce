//! `skelfilt eval` end to end: the table the program writes equals the library called directly.

use std::path::PathBuf;
use std::process::Command;

use skelfilt::eval::{EvalConfig, evaluate, standard_methods};
use skelfilt::noise::NoiseKind;

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

#[test]
fn eval_table_matches_the_library() {
    let files = [
        data_dir().join("clean/cmu_02_03_run_joints.trc"),
        data_dir().join("clean/opensim_gait2354_walk1.trc"),
    ];
    let out = std::env::temp_dir().join(format!("skelfilt_eval_{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let csv_path = out.join("rows.csv");
    let md_path = out.join("table.md");
    let status = Command::new(env!("CARGO_BIN_EXE_skelfilt"))
        .arg("eval")
        .args(&files)
        .args([
            "--methods",
            "kalman_cv,pose2sim,fill_cubic",
            "--noise",
            "lej,mk",
            "--seed",
            "7",
        ])
        .arg("--csv")
        .arg(&csv_path)
        .arg("--markdown")
        .arg(&md_path)
        .status()
        .expect("run skelfilt eval");
    assert!(status.success());

    let recordings: Vec<(String, skelfilt::Motion)> = files
        .iter()
        .map(|f| {
            (
                f.file_stem().unwrap().to_string_lossy().into_owned(),
                skelfilt::io::read(f).unwrap(),
            )
        })
        .collect();
    let methods = standard_methods(&[
        "kalman_cv".to_owned(),
        "pose2sim".to_owned(),
        "fill_cubic".to_owned(),
    ])
    .unwrap();
    let config = EvalConfig {
        noises: vec![NoiseKind::Lej, NoiseKind::Mk],
        seed: 7,
        ..EvalConfig::default()
    };
    let rows = evaluate(&recordings, &methods, &config, |_, _| {});

    let csv = std::fs::read_to_string(&csv_path).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("file,noise,method,lookahead,mpjpe_mm"));
    assert_eq!(lines.len() - 1, rows.len(), "one CSV row per evaluated case");
    assert_eq!(rows.len(), 2 * 2 * 4);
    for (line, row) in lines[1..].iter().zip(&rows) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(
            (cells[0], cells[1], cells[2]),
            (row.file.as_str(), row.noise.as_str(), row.method.as_str())
        );
        let mpjpe: f64 = cells[4].parse().unwrap();
        assert!(
            (mpjpe - row.mpjpe_mm).abs() <= 1e-9 * row.mpjpe_mm.abs().max(1.0),
            "{line}"
        );
        let coverage: f64 = cells[8].parse().unwrap();
        assert!((coverage - row.coverage).abs() < 1e-12);
    }
    // Filling MK gaps must beat leaving them: coverage of the input is below 1, of cubic filling 1 (interior gaps).
    let mk_input = rows
        .iter()
        .find(|r| r.noise == "MK" && r.method == "input")
        .unwrap();
    let mk_fill = rows
        .iter()
        .find(|r| r.noise == "MK" && r.method == "fill_cubic")
        .unwrap();
    assert!(mk_input.coverage < 0.8 && mk_fill.coverage > mk_input.coverage);
    let md = std::fs::read_to_string(&md_path).unwrap();
    assert!(md.contains("## Mean over recordings") && md.contains("| LEJ | kalman_cv | 0 |"));
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn eval_at_a_rate_scores_the_resampled_recording() {
    // `--rate 50` on a 200 Hz recording: the program's rows equal the library run on the resampled recording,
    // and they differ from the native-rate rows (the per-frame noise is averaged over fewer frames).
    let file = data_dir().join("clean/opensim_core_run_200hz.trc");
    let out = std::env::temp_dir().join(format!("skelfilt_eval_rate_{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let run = |extra: &[&str], name: &str| {
        let csv_path = out.join(name);
        let output = Command::new(env!("CARGO_BIN_EXE_skelfilt"))
            .arg("eval")
            .arg(&file)
            .args(["--methods", "kalman_cv", "--noise", "lej", "--seed", "3"])
            .args(extra)
            .arg("--csv")
            .arg(&csv_path)
            .output()
            .expect("run skelfilt eval");
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let md = String::from_utf8(output.stdout).unwrap();
        let csv = std::fs::read_to_string(&csv_path).unwrap();
        let mpjpe: Vec<f64> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
            .collect();
        (md, mpjpe)
    };
    let (md, at_50) = run(&["--rate", "50"], "rate.csv");
    let (_, native) = run(&[], "native.csv");
    assert!(md.contains("resampled to 50 Hz"), "{md}");

    let truth = skelfilt::io::read(&file).unwrap();
    let resampled = skelfilt::ops::resample::resample(&truth, 50.0).unwrap();
    assert_eq!(resampled.rate(), Some(50.0));
    assert!(resampled.frames() * 4 <= truth.frames() + 3 && resampled.frames() * 4 + 4 >= truth.frames());
    let methods = standard_methods(&["kalman_cv".to_owned()]).unwrap();
    let config = EvalConfig {
        noises: vec![NoiseKind::Lej],
        seed: 3,
        ..EvalConfig::default()
    };
    let rows = evaluate(
        &[("opensim_core_run_200hz".to_owned(), resampled)],
        &methods,
        &config,
        |_, _| {},
    );
    assert_eq!(at_50.len(), rows.len());
    for (got, row) in at_50.iter().zip(&rows) {
        assert!(
            (got - row.mpjpe_mm).abs() <= 1e-9 * row.mpjpe_mm.max(1.0),
            "{got} vs {}",
            row.mpjpe_mm
        );
    }
    // The filter's row (not the input's, whose noise is the same at any rate) moves with the rate.
    assert!(
        (at_50[1] - native[1]).abs() > 1.0,
        "50 Hz {} vs native {}",
        at_50[1],
        native[1]
    );

    let bad = Command::new(env!("CARGO_BIN_EXE_skelfilt"))
        .arg("eval")
        .arg(&file)
        .args(["--methods", "kalman_cv", "--rate=-5"])
        .output()
        .expect("run skelfilt eval");
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("opensim_core_run_200hz.trc") && err.contains("-5"),
        "{err}"
    );
    std::fs::remove_dir_all(&out).ok();
}
