//! The low-rank sweep of issue 5: windows of 20, 60 and 240 frames, Hankel (time-delay) augmentation off and on,
//! truncated SVD, SVT, SoftImpute and robust PCA, under the survey's four noise types, mean MPJPE over the clean
//! recordings. Writes a markdown report (`docs/lowrank-sweep.md` via `scripts/lowrank_sweep.sh`).
//!
//! Every window is scored on the same frames: the first `max_window` frames of each recording only fill the
//! windows (a sliding-window stage passes measurements through until its window is full), then `scored` frames
//! are scored against the clean recording. Corruption is the eval protocol's (`skelfilt eval`, same seeds).
//!
//! Usage: `cargo run --release -p skelfilt --example lowrank_sweep -- OUT.md [SCORED_FRAMES] [THREADS] [METHODS]`,
//! `METHODS` a comma-separated list of the methods to run, in the order to run them (default: all, as listed in
//! [`METHODS`]); the report lists every method, `-` for cells not run. The environment variables `SWEEP_WINDOWS`
//! and `SWEEP_DEPTHS` (comma-separated, e.g. `240` and `1`) restrict the cells run to those windows and Hankel
//! depths (the warm-up and scored frames stay those of the full sweep, so the cells agree with a full run's).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use skelfilt::eval::case_seed;
use skelfilt::metrics::score;
use skelfilt::noise::{NoiseKind, NoiseParams, corrupt};
use skelfilt::pipeline::Pipeline;
use skelfilt::{Motion, Units};

/// Sliding windows of the sweep.
const WINDOWS: [usize; 3] = [20, 60, 240];
/// Hankel depth when augmentation is on (off: 1).
const HANKEL_DEPTH: usize = 5;
/// Base seed, as `scripts/accuracy.sh`.
const SEED: u64 = 2025;

/// The methods: name and the method's own keys (the window keys are added per cell).
const METHODS: [(&str, &str); 4] = [
    ("tsvd", "kind = \"truncated_svd\"\n"),
    (
        "svt",
        "kind = \"svt\"\ncentre = true\ntau_gd = 1.0\ntolerance = 1e-3\nkeep_observed = true\n",
    ),
    (
        "soft_impute",
        "kind = \"soft_impute\"\ncentre = true\nlambda_gd = 1.0\n",
    ),
    ("rpca", "kind = \"rpca\"\ncentre = true\n"),
];

fn data_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// One cell's config.
fn config(method: &str, window: usize, depth: usize) -> String {
    format!(
        "[[stage]]\n{method}window = {window}\nlag = {}\nhankel_depth = {depth}\n",
        window / 2
    )
}

#[derive(Debug)]
struct Cell {
    method: &'static str,
    window: usize,
    depth: usize,
    noise: NoiseKind,
    mpjpe: Vec<f64>,
    failed: usize,
    seconds: f64,
}

/// The cells to run, in order: the methods of `methods` (comma-separated; all when `None`), restricted to the
/// windows and depths of `SWEEP_WINDOWS` and `SWEEP_DEPTHS` when set.
fn plan(methods: Option<&str>) -> Result<Vec<Mutex<Cell>>, Box<dyn std::error::Error>> {
    let order: Vec<&'static str> = match methods {
        None => METHODS.iter().map(|(m, _)| *m).collect(),
        Some(list) => list
            .split(',')
            .map(|name| {
                METHODS
                    .iter()
                    .find(|(m, _)| *m == name.trim())
                    .map(|(m, _)| *m)
                    .ok_or_else(|| format!("unknown method {name:?}; known: tsvd, svt, soft_impute, rpca"))
            })
            .collect::<Result<_, _>>()?,
    };
    let only = |var: &str| -> Result<Option<Vec<usize>>, std::num::ParseIntError> {
        std::env::var(var)
            .ok()
            .map(|v| v.split(',').map(|x| x.trim().parse()).collect())
            .transpose()
    };
    let (only_windows, only_depths) = (only("SWEEP_WINDOWS")?, only("SWEEP_DEPTHS")?);
    let chosen = |list: &Option<Vec<usize>>, v: usize| list.as_ref().is_none_or(|l| l.contains(&v));
    // Windows outermost, so the cheap small windows finish first; the report is rewritten after every cell.
    let mut cells = Vec::new();
    for &window in WINDOWS.iter().filter(|&&w| chosen(&only_windows, w)) {
        for &method in &order {
            for depth in [1, HANKEL_DEPTH].into_iter().filter(|&d| chosen(&only_depths, d)) {
                for noise in NoiseKind::SURVEY {
                    cells.push(Mutex::new(Cell {
                        method,
                        window,
                        depth,
                        noise,
                        mpjpe: Vec::new(),
                        failed: 0,
                        seconds: 0.0,
                    }));
                }
            }
        }
    }
    Ok(cells)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = args.get(1).map_or("docs/lowrank-sweep.md", String::as_str);
    let scored: usize = args.get(2).map_or(Ok(20), |s| s.parse())?;
    let threads: usize = args.get(3).map_or(Ok(2), |s| s.parse())?;
    let cells = plan(args.get(4).map(String::as_str))?;
    let warmup = WINDOWS[WINDOWS.len() - 1];
    // The scored frames need their look-ahead (half the largest window) after them.
    let frames = warmup + scored + warmup / 2;
    let dir = data_dir().join("clean");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "trc" || e == "c3d"))
        .collect();
    files.sort();
    let mut recordings = Vec::new();
    for f in &files {
        let m = skelfilt::io::read(f)?.to_units(Units::M);
        if m.frames() < frames {
            eprintln!(
                "{}: {} frames, fewer than {frames}: skipped",
                f.display(),
                m.frames()
            );
            continue;
        }
        let name = f
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        recordings.push((name, m.slice_frames(0, frames)));
    }
    let next = Mutex::new(0usize);
    let started = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                loop {
                    let i = {
                        let mut n = next.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                        *n += 1;
                        *n - 1
                    };
                    let Some(cell) = cells.get(i) else { break };
                    run_cell(cell, &recordings, warmup, scored);
                    let done: Vec<Cell> = cells
                        .iter()
                        .filter_map(|c| {
                            let c = c.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                            (c.seconds > 0.0).then(|| c.snapshot())
                        })
                        .collect();
                    let text = report(
                        &done,
                        &recordings,
                        warmup,
                        scored,
                        started.elapsed().as_secs_f64(),
                    );
                    let _ = std::fs::write(out, text);
                }
            });
        }
    });
    let total = started.elapsed().as_secs_f64();
    let cells: Vec<Cell> = cells
        .into_iter()
        .map(|c| c.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner))
        .collect();
    std::fs::write(out, report(&cells, &recordings, warmup, scored, total))?;
    eprintln!("wrote {out} in {total:.0} s");
    Ok(())
}

impl Cell {
    fn snapshot(&self) -> Self {
        Self {
            mpjpe: self.mpjpe.clone(),
            ..*self
        }
    }
}

fn run_cell(cell: &Mutex<Cell>, recordings: &[(String, Motion)], warmup: usize, scored: usize) {
    let (method, window, depth, noise) = {
        let c = cell.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        (c.method, c.window, c.depth, c.noise)
    };
    let keys = METHODS.iter().find(|(m, _)| *m == method).map_or("", |(_, k)| k);
    let start = Instant::now();
    let pipeline = Pipeline::from_toml(&config(keys, window, depth));
    let (mut mpjpe, mut failed) = (Vec::new(), 0);
    // A window of W frames is fed from frame `warmup - W`: it is full exactly when scoring starts.
    let first = warmup - window;
    for (i, (_, truth)) in recordings.iter().enumerate() {
        let noisy = corrupt(truth, noise, &NoiseParams::default(), case_seed(SEED, i, noise));
        let refined = pipeline.as_ref().map_err(ToString::to_string).and_then(|p| {
            p.run_offline(&noisy.slice_frames(first, warmup + scored + window / 2))
                .map_err(|e| e.to_string())
        });
        match refined {
            Ok(r) => {
                let s = score(
                    &r.motion.slice_frames(window, window + scored),
                    &truth.slice_frames(warmup, warmup + scored),
                );
                if s.overall.mpjpe_mm.is_finite() {
                    mpjpe.push(s.overall.mpjpe_mm);
                } else {
                    failed += 1;
                }
            }
            Err(_) => failed += 1,
        }
    }
    let mut c = cell.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    c.mpjpe = mpjpe;
    c.failed = failed;
    c.seconds = start.elapsed().as_secs_f64();
    eprintln!(
        "{method} W={window} d={depth} {}: {:.1} s",
        noise.label(),
        c.seconds
    );
}

fn report(
    cells: &[Cell],
    recordings: &[(String, Motion)],
    warmup: usize,
    scored: usize,
    total: f64,
) -> String {
    let mut s = String::from("# Low-rank sweep: window x Hankel x method x noise\n\n");
    let names: Vec<&str> = recordings.iter().map(|(n, _)| n.as_str()).collect();
    let _ = writeln!(
        s,
        "Generated by `scripts/lowrank_sweep.sh` (`cargo run --release -p skelfilt --example lowrank_sweep`). \
         Mean MPJPE (mm) over the clean recordings of at least {} frames ({}), corrupted as `skelfilt eval` does \
         (seed {SEED}, the survey's noise amplitudes). To keep the run short each recording is cut to its first {} \
         frames and the {scored} frames after the first {warmup} are scored, the same frames for every window; a window of W \
         frames is fed from frame {warmup} - W, so it is full when scoring starts and runs half a window past them (the look-ahead; the corruption is \
         drawn once over all {} frames). Lag (look-ahead) is half the window; Hankel on is depth {HANKEL_DEPTH}. In brackets: \
         recordings on which the method failed (not in the mean); `-`: not run. Wall time {total:.0} s.\n",
        warmup + scored + warmup / 2,
        names.join(", "),
        warmup + scored + warmup / 2,
        warmup + scored + warmup / 2
    );
    s.push_str("Methods (pipeline keys besides `window`, `lag`, `hankel_depth`):\n\n");
    for (m, keys) in METHODS {
        let _ = writeln!(s, "- `{m}`: `{}`", keys.trim().replace('\n', "`, `"));
    }
    s.push('\n');
    s.push_str("| method | window | lag | Hankel | LEJ | HEJ | MK | MKE |\n|---|---:|---:|---|---:|---:|---:|---:|\n");
    for &(method, _) in &METHODS {
        for &window in &WINDOWS {
            for depth in [1, HANKEL_DEPTH] {
                let mut row = format!(
                    "| {method} | {window} | {} | {} |",
                    window / 2,
                    if depth == 1 {
                        "off".to_owned()
                    } else {
                        format!("d = {depth}")
                    }
                );
                for noise in NoiseKind::SURVEY {
                    let cell = cells.iter().find(|c| {
                        c.method == method && c.window == window && c.depth == depth && c.noise == noise
                    });
                    let text = cell.map_or_else(
                        || "-".to_owned(),
                        |c| {
                            let mean = if c.mpjpe.is_empty() {
                                "-".to_owned()
                            } else {
                                format!("{:.2}", c.mpjpe.iter().sum::<f64>() / c.mpjpe.len() as f64)
                            };
                            if c.failed > 0 {
                                format!("{mean} ({})", c.failed)
                            } else {
                                mean
                            }
                        },
                    );
                    let _ = write!(row, " {text} |");
                }
                s.push_str(&row);
                s.push('\n');
            }
        }
    }
    s
}
