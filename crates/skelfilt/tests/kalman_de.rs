//! The Kalman + differential evolution stage (`kind = "kalman_de"`, Das et al.) on the CMU joints with their
//! known bones: it must lower the bone-length error of the plain Kalman filter it starts from, without
//! losing position accuracy, and be reproducible (seeded).

use std::path::{Path, PathBuf};

use skelfilt::metrics::score;
use skelfilt::noise::{NoiseKind, NoiseParams, corrupt};
use skelfilt::ops::bones::parse_bone_list;
use skelfilt::pipeline::Pipeline;
use skelfilt::{Motion, Units};

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// `cmu_01_01_joints.trc` (31 joints, 120 Hz, constant bone lengths) with its bones, in metres, 300 frames.
fn cmu() -> Motion {
    let dir = data_dir().join("clean");
    let mut m = skelfilt::io::read(dir.join("cmu_01_01_joints.trc")).expect("CMU joints TRC");
    let list = std::fs::read_to_string(dir.join("cmu_joints.bones")).expect("cmu_joints.bones");
    m.set_bones_by_name(&parse_bone_list(&list).expect("bone list"))
        .expect("bones match the joints");
    m.slice_frames(0, 300).to_units(Units::M)
}

const KALMAN: &str = "[[stage]]\nkind = \"kalman\"\norder = 1\nmeasurement_std = 0.058\nbandwidth_hz = 8\n";
const KALMAN_DE: &str =
    "[[stage]]\nkind = \"kalman_de\"\norder = 1\nmeasurement_std = 0.058\nbandwidth_hz = 8\n";

#[test]
fn differential_evolution_lowers_the_bone_length_error_of_the_kalman_filter() {
    let truth = cmu();
    let noisy = corrupt(&truth, NoiseKind::Lej, &NoiseParams::default(), 7);
    let run = |cfg: &str| {
        Pipeline::from_toml(cfg)
            .expect("config parses")
            .run_offline(&noisy)
            .expect("pipeline runs")
            .motion
    };
    let plain = run(KALMAN);
    let de = run(KALMAN_DE);
    let (sp, sd) = (score(&plain, &truth), score(&de, &truth));
    let (bp, bd) = (
        sp.bone_length_mm.expect("bones"),
        sd.bone_length_mm.expect("bones"),
    );
    assert!(bd < 0.8 * bp, "bone-length error: DE {bd} mm vs Kalman {bp} mm");
    assert!(
        sd.overall.mpjpe_mm < 1.05 * sp.overall.mpjpe_mm,
        "MPJPE: DE {} mm vs Kalman {} mm",
        sd.overall.mpjpe_mm,
        sp.overall.mpjpe_mm
    );
    // Seeded: the same input gives the same output, bit for bit.
    let again = run(KALMAN_DE);
    assert!(
        de.positions()
            .iter()
            .zip(again.positions())
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
}

#[test]
fn kalman_de_without_bones_is_an_error_naming_the_stage() {
    let mut m = cmu();
    m.set_bones_by_name::<&str>(&[]).expect("no bones");
    let err = Pipeline::from_toml(KALMAN_DE)
        .expect("config parses")
        .run_offline(&m)
        .expect_err("no bones");
    let msg = err.to_string();
    assert!(msg.contains("kalman_de") && msg.contains("no bones"), "{msg}");
}
