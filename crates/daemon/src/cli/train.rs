//! `skelfilt train FILES... --method lowdim-kalman|dictionary -o MODEL.json`: fit a learned model on clean
//! recordings (one point layout, converted to metres) for the `lowdim_kalman` and `dictionary` stages.

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use clap::{Args, ValueEnum};
use skelfilt::pipeline::{
    Components, DictionaryModelParams, KsvdParams, LowDimParams, train_dictionary, train_lowdim_kalman,
};

/// The kind of model to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TrainMethod {
    /// Low-dimensional Kalman model: PCA subspace, process noise, residual variance (`kind = "lowdim_kalman"`).
    LowdimKalman,
    /// K-SVD dictionary for masked OMP coding (`kind = "dictionary"`).
    Dictionary,
}

/// Arguments of `skelfilt train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Clean recordings or folders of them (TRC, C3D, CSV), all with the same points.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// What to fit.
    #[arg(long, value_enum)]
    pub method: TrainMethod,
    /// Where to write the model (JSON).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Low-dimensional Kalman: principal components to keep (instead of `--energy`).
    #[arg(long, conflicts_with = "energy")]
    pub rank: Option<usize>,
    /// Low-dimensional Kalman: keep the fewest components reaching this fraction of the variance.
    #[arg(long, default_value_t = 0.999)]
    pub energy: f64,
    /// Low-dimensional Kalman: 0 (random walk) or 1 (constant velocity) per component.
    #[arg(long, default_value_t = 1)]
    pub order: usize,
    /// Do not model the translation separately (the subspace then holds absolute positions).
    #[arg(long)]
    pub no_translation: bool,
    /// Dictionary: number of atoms.
    #[arg(long, default_value_t = 48)]
    pub atoms: usize,
    /// Dictionary: shape atoms per frame (the 3 translation atoms come on top).
    #[arg(long, default_value_t = 6)]
    pub sparsity: usize,
    /// Dictionary: K-SVD iterations.
    #[arg(long, default_value_t = 10)]
    pub iterations: usize,
    /// Dictionary: seed of the initial atoms.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Runs `skelfilt train`.
///
/// # Errors
/// Unreadable recordings, recordings of different layouts or rates, a failed fit, an unwritable output.
pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    let files = super::eval::expand(&args.files)?;
    if files.is_empty() {
        bail!("no recordings (TRC, C3D, CSV) found in the given paths");
    }
    let recordings: Vec<_> = super::eval::load(&files, None, None)?
        .into_iter()
        .map(|(_, m)| m)
        .collect();
    let frames: usize = recordings.iter().map(skelfilt::Motion::frames).sum();
    let (json, summary) = match args.method {
        TrainMethod::LowdimKalman => {
            let params = LowDimParams {
                components: args
                    .rank
                    .map_or(Components::Energy(args.energy), Components::Rank),
                order: args.order,
                translation: !args.no_translation,
                rate_hz: 120.0,
            };
            let model =
                train_lowdim_kalman(&recordings, &params).context("fitting the low-dimensional model")?;
            let summary = format!(
                "low-dimensional Kalman model: {} points, rank {} ({:.2} % of the variance), order {}",
                model.dim() / 3,
                model.rank(),
                100.0 * model.energy(),
                model.order()
            );
            (model.to_json()?, summary)
        }
        TrainMethod::Dictionary => {
            let params = DictionaryModelParams {
                ksvd: KsvdParams {
                    atoms: args.atoms,
                    sparsity: args.sparsity,
                    iterations: args.iterations,
                    seed: args.seed,
                    centre: true,
                },
                translation: !args.no_translation,
            };
            let model = train_dictionary(&recordings, &params).context("training the dictionary")?;
            let summary = format!(
                "dictionary: {} points, {} atoms, {} per frame",
                model.dictionary().dim() / 3,
                model.dictionary().atoms(),
                model.sparsity()
            );
            (model.to_json()?, summary)
        }
    };
    std::fs::write(&args.output, json).with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{summary}; trained on {frames} frames of {} recordings; wrote {}",
        recordings.len(),
        args.output.display()
    );
    Ok(())
}
