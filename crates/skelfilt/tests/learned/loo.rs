//! Leave-one-out evaluation of the learned stages on the three CMU joint recordings (one 31-point layout):
//! train on two, corrupt the third with each survey noise (seeded), and score `lowdim_kalman` (causal and RTS),
//! `dictionary`, `kalman_cv` and cubic fill with `skelfilt::eval`. Shared by the integration test
//! `tests/learned_models.rs` and the example `examples/learned_models.rs` that writes `docs/learned-models.md`.

use std::path::{Path, PathBuf};

use skelfilt::Motion;
use skelfilt::eval::{EvalConfig, EvalRow, evaluate, pipeline_method, standard_methods};
use skelfilt::pipeline::{
    Components, DictionaryModelParams, KsvdParams, LowDimParams, Pipeline, train_dictionary,
    train_lowdim_kalman,
};

/// The recordings, in leave-one-out order.
pub const FILES: [&str; 3] = [
    "cmu_01_01_joints.trc",
    "cmu_02_01_walk_joints.trc",
    "cmu_02_03_run_joints.trc",
];

/// Energy kept by the PCA subspace of the low-dimensional Kalman models.
pub const ENERGY: f64 = 0.999;

/// The dictionary's K-SVD parameters.
pub const KSVD: KsvdParams = KsvdParams {
    atoms: 48,
    sparsity: 6,
    iterations: 10,
    seed: 1,
    centre: true,
};

/// `$SKELFILT_DATA`, or `../shared/data` next to the repository.
pub fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// The pipelines compared, by name: `(name, TOML)`; `{lowdim}` and `{dict}` stand for the model paths.
pub const LEARNED: [(&str, &str); 4] = [
    (
        "lowdim_kalman",
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{lowdim}\"\nmeasurement_std = 0.058\n",
    ),
    (
        "lowdim_rts",
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{lowdim}\"\nmeasurement_std = 0.058\nsmooth = true\n",
    ),
    (
        "lowdim_rts_fill",
        "[[stage]]\nkind = \"lowdim_kalman\"\nmodel = \"{lowdim}\"\nmeasurement_std = 0.058\nsmooth = true\n\
         keep_observed = true\n",
    ),
    (
        "dictionary",
        "[[stage]]\nkind = \"dictionary\"\nmodel = \"{dict}\"\n",
    ),
];

/// Baselines from the eval catalogue.
pub const BASELINES: [&str; 2] = ["kalman_cv", "fill_cubic"];

/// Runs the leave-one-out evaluation, writing the models into `models` (a folder). Returns the rows of every
/// held-out recording and the subspace rank of each low-dimensional model.
///
/// # Panics
/// If a recording cannot be read or a model cannot be trained (the data is the repository's shared data).
pub fn leave_one_out(models: &Path) -> (Vec<EvalRow>, Vec<(String, usize)>) {
    std::fs::create_dir_all(models).expect("model folder");
    let dir = data_dir().join("clean");
    let motions: Vec<(String, Motion)> = FILES
        .iter()
        .map(|f| {
            let m = skelfilt::io::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
            (f.trim_end_matches(".trc").to_owned(), m)
        })
        .collect();
    let mut rows = Vec::new();
    let mut ranks = Vec::new();
    for held in 0..motions.len() {
        let train: Vec<Motion> = (0..motions.len())
            .filter(|&i| i != held)
            .map(|i| motions[i].1.clone())
            .collect();
        let lowdim = train_lowdim_kalman(
            &train,
            &LowDimParams {
                components: Components::Energy(ENERGY),
                order: 1,
                translation: true,
                rate_hz: 120.0,
            },
        )
        .expect("low-dimensional model");
        ranks.push((motions[held].0.clone(), lowdim.rank()));
        let dict = train_dictionary(
            &train,
            &DictionaryModelParams {
                ksvd: KSVD,
                translation: true,
            },
        )
        .expect("dictionary");
        let lowdim_path = models.join(format!("lowdim_without_{held}.json"));
        let dict_path = models.join(format!("dictionary_without_{held}.json"));
        std::fs::write(&lowdim_path, lowdim.to_json().expect("json")).expect("write model");
        std::fs::write(&dict_path, dict.to_json().expect("json")).expect("write model");
        let names: Vec<String> = BASELINES.iter().map(|s| (*s).to_owned()).collect();
        let mut methods = standard_methods(&names).expect("catalogue");
        for (name, toml) in LEARNED {
            let toml = toml
                .replace("{lowdim}", &lowdim_path.display().to_string())
                .replace("{dict}", &dict_path.display().to_string());
            methods.push(pipeline_method(name, Pipeline::from_toml(&toml).expect("config")));
        }
        let held_out = [motions[held].clone()];
        rows.extend(evaluate(&held_out, &methods, &EvalConfig::default(), |_, _| {}));
    }
    (rows, ranks)
}

/// The MPJPE of `method` on `file` under `noise`.
///
/// # Panics
/// If there is no such row or it failed.
pub fn mpjpe(rows: &[EvalRow], file: &str, noise: &str, method: &str) -> f64 {
    let row = rows
        .iter()
        .find(|r| r.file == file && r.noise == noise && r.method == method)
        .unwrap_or_else(|| panic!("no row {file} {noise} {method}"));
    assert!(row.error.is_none(), "{file} {noise} {method}: {:?}", row.error);
    row.mpjpe_mm
}

/// The table: one row per held-out file and noise, one column per method (MPJPE, mm).
pub fn table(rows: &[EvalRow]) -> String {
    let methods: Vec<&str> = std::iter::once("input")
        .chain(BASELINES)
        .chain(LEARNED.iter().map(|(n, _)| *n))
        .collect();
    let mut out = format!("| held-out file | noise | {} |\n", methods.join(" | "));
    out.push_str("|---|---|");
    out.push_str(&"---:|".repeat(methods.len()));
    out.push('\n');
    for f in FILES {
        let file = f.trim_end_matches(".trc");
        for noise in ["LEJ", "HEJ", "MK", "MKE"] {
            let cells: Vec<String> = methods
                .iter()
                .map(|m| format!("{:.1}", mpjpe(rows, file, noise, m)))
                .collect();
            for part in ["| ", file, " | ", noise, " | ", &cells.join(" | "), " |\n"] {
                out.push_str(part);
            }
        }
    }
    out
}
