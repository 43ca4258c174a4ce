//! `skelfilt train`: fits both model kinds on the CMU joint recordings, and the written model runs in
//! `skelfilt eval`; recordings with different point layouts are refused with the names.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn skelfilt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skelfilt"))
        .args(args)
        .output()
        .expect("run skelfilt")
}

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

fn clean(name: &str) -> String {
    data_dir().join("clean").join(name).display().to_string()
}

#[test]
fn trains_both_models_and_eval_runs_them() {
    let dir = std::env::temp_dir().join(format!("skelfilt-train-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (run, walk) = (
        clean("cmu_02_03_run_joints.trc"),
        clean("cmu_02_01_walk_joints.trc"),
    );
    for (method, file) in [("lowdim-kalman", "lowdim.json"), ("dictionary", "dict.json")] {
        let out = dir.join(file).display().to_string();
        let o = skelfilt(&[
            "train",
            &run,
            "--method",
            method,
            "-o",
            &out,
            "--atoms",
            "24",
            "--iterations",
            "4",
        ]);
        assert!(
            o.status.success(),
            "{method}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let text = std::fs::read_to_string(&out).expect("model written");
        assert!(text.contains("\"lhipjoint\""), "the model names its points");
    }
    let config = dir.join("lowdim.toml");
    let model = dir.join("lowdim.json").display().to_string();
    std::fs::write(
        &config,
        format!("[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{model}\"\nmeasurement_std = 0.058\n"),
    )
    .expect("write config");
    let config = config.display().to_string();
    let o = skelfilt(&["eval", &walk, "--noise", "lej", "--config", &config]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("| lowdim |"), "{table}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn recordings_of_different_layouts_are_refused() {
    let out = std::env::temp_dir().join(format!("skelfilt-train-bad-{}.json", std::process::id()));
    let out = out.display().to_string();
    let o = skelfilt(&[
        "train",
        &clean("cmu_02_03_run_joints.trc"),
        &clean("opensim_gait2354_walk1.trc"),
        "--method",
        "lowdim-kalman",
        "-o",
        &out,
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("different point layout") && err.contains("lhipjoint"),
        "{err}"
    );
    assert!(!Path::new(&out).exists());
}
