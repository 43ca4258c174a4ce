//! `skelfilt eval`: every method x every noise type x every recording, as markdown, CSV and JSON, with optional
//! PNG plots of raw, corrupted and refined trajectories of one point.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::Args;
use plotters::prelude::*;
use skelfilt::Motion;
use skelfilt::eval::{
    EvalConfig, EvalRow, case_seed, csv, evaluate, markdown_table, standard_methods, summary_table,
};
use skelfilt::noise::{NoiseKind, corrupt};

/// Arguments of `skelfilt eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Recordings or folders of recordings (TRC, C3D, CSV); default: `$SKELFILT_DATA/clean` or `../shared/data/clean`.
    pub files: Vec<PathBuf>,
    /// Methods to run, comma-separated (default: the whole catalogue, or none when `--config` is given; `--list`
    /// shows the catalogue).
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Noise kinds, comma-separated: `lej`, `hej`, `mk`, `mke`, `occlusion`, `frame_drop`, `swap` (default: the
    /// survey's four).
    #[arg(long, value_delimiter = ',')]
    pub noise: Vec<String>,
    /// Base seed of the corruptions.
    #[arg(long, default_value_t = 2025)]
    pub seed: u64,
    /// Resample every recording to this frame rate (Hz) before corrupting it: a cubic spline through each run of
    /// measured samples, gaps kept, no anti-alias filter (`skelfilt::ops::resample`). The survey's protocol runs
    /// at 50 Hz; per-frame noise is easier to average away at a higher rate, so scores depend on it.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Use at most this many frames of each recording (from the start, after `--rate`).
    #[arg(long)]
    pub max_frames: Option<usize>,
    /// Write the markdown report here (default: standard output).
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Write every row as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write every row as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write PNG plots of one point's trajectories into this folder.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Point plotted with `--plot` (name; default: the first point).
    #[arg(long)]
    pub point: Option<String>,
    /// Extra methods: pipeline config files (TOML), each named by its file stem.
    #[arg(long = "config")]
    pub configs: Vec<PathBuf>,
    /// List the method catalogue and exit.
    #[arg(long)]
    pub list: bool,
}

/// The default recordings folder.
pub fn default_dir() -> PathBuf {
    std::env::var_os("SKELFILT_DATA")
        .map_or_else(|| PathBuf::from("../shared/data"), PathBuf::from)
        .join("clean")
}

fn is_recording(p: &Path) -> bool {
    matches!(
        p.extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref(),
        Some("trc" | "c3d" | "csv")
    )
}

/// Expands folders into their recordings (sorted), keeping files as given.
///
/// # Errors
/// If a folder cannot be read or a path does not exist.
pub fn expand(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading folder {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| is_recording(f))
                .collect();
            files.sort();
            out.extend(files);
        } else if p.exists() {
            out.push(p.clone());
        } else {
            bail!("{}: no such file or folder", p.display());
        }
    }
    Ok(out)
}

/// Sets the bones of `motion` from a `*.bones` file beside it whose point names all exist in the motion (lines
/// `parent child`, `#` comments). Returns the bones file used.
pub fn attach_bones(motion: &mut Motion, path: &Path) -> Option<PathBuf> {
    let dir = path.parent()?;
    let mut candidates: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|f| f.extension().is_some_and(|e| e == "bones"))
        .collect();
    candidates.sort();
    for c in candidates {
        let Ok(text) = std::fs::read_to_string(&c) else {
            continue;
        };
        let pairs: Vec<(String, String)> = text
            .lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty())
            .filter_map(|l| {
                let mut it = l.split_whitespace();
                Some((it.next()?.to_owned(), it.next()?.to_owned()))
            })
            .collect();
        if !pairs.is_empty() && motion.set_bones_by_name(&pairs).is_ok() {
            return Some(c);
        }
    }
    None
}

/// Loads the recordings, named by file stem, with bones where a bones file fits.
///
/// Each recording is resampled to `rate` Hz first when given (`skelfilt::ops::resample`).
///
/// # Errors
/// If a recording cannot be read or resampled (a rate that is not finite and positive, or too high).
pub fn load(
    files: &[PathBuf],
    rate: Option<f64>,
    max_frames: Option<usize>,
) -> anyhow::Result<Vec<(String, Motion)>> {
    let mut out = Vec::new();
    for f in files {
        let mut m = skelfilt::io::read(f)?;
        if let Some(r) = rate {
            m = skelfilt::ops::resample::resample(&m, r)
                .with_context(|| format!("resampling {} to {r} Hz", f.display()))?;
        }
        if let Some(n) = max_frames
            && m.frames() > n
        {
            m = m.slice_frames(0, n);
        }
        attach_bones(&mut m, f);
        let name = f
            .file_stem()
            .map_or_else(|| f.display().to_string(), |s| s.to_string_lossy().into_owned());
        out.push((name, m));
    }
    Ok(out)
}

/// Parses the noise list (default: the survey's four).
///
/// # Errors
/// A message naming an unknown noise kind.
pub fn noises(names: &[String]) -> anyhow::Result<Vec<NoiseKind>> {
    if names.is_empty() {
        return Ok(NoiseKind::SURVEY.to_vec());
    }
    names
        .iter()
        .map(|n| {
            NoiseKind::parse(n).with_context(|| {
                format!("unknown noise kind `{n}`; expected lej, hej, mk, mke, occlusion, frame_drop, swap")
            })
        })
        .collect()
}

/// The report: summary table, then every row; `rate` is the `--rate` the recordings were resampled to.
pub fn report(rows: &[EvalRow], files: &[PathBuf], config: &EvalConfig, rate: Option<f64>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# skelfilt eval\n");
    let _ = writeln!(
        s,
        "Recordings: {}{}. Noise: {}. Seed: {}. Scores in mm against the clean recording; look-ahead in frames \
         (`offline` = whole recording). Generated by `skelfilt eval`.\n",
        files
            .iter()
            .filter_map(|f| f.file_name())
            .map(|f| f.to_string_lossy().into_owned())
            .collect::<Vec<_>>()
            .join(", "),
        rate.map_or_else(String::new, |r| format!(", resampled to {r} Hz")),
        config
            .noises
            .iter()
            .map(|n| n.label())
            .collect::<Vec<_>>()
            .join(", "),
        config.seed
    );
    let _ = writeln!(s, "## Mean over recordings\n\n{}", summary_table(rows));
    let _ = writeln!(s, "## Every recording\n\n{}", markdown_table(rows));
    s
}

fn plot_point(
    dir: &Path,
    name: &str,
    kind: NoiseKind,
    point: usize,
    truth: &Motion,
    noisy: &Motion,
    refined: &[(String, Motion)],
) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(format!(
        "{name}_{}_{}.png",
        kind.label().to_ascii_lowercase(),
        truth.names()[point]
    ));
    let written = path.clone();
    let root = BitMapBackend::new(&path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((3, 1));
    let t: Vec<f64> = truth.timestamps_ns().iter().map(|&ns| ns as f64 * 1e-9).collect();
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-9);
    for (axis, panel) in panels.iter().enumerate() {
        let series = |m: &Motion| -> Vec<(f64, f64)> {
            (0..m.frames())
                .map(|f| (t[f], m.get(f, point, axis) * 1e3))
                .filter(|(_, v)| v.is_finite())
                .collect()
        };
        let truth_s = series(truth);
        let (lo, hi) = truth_s
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &(_, v)| {
                (a.min(v), b.max(v))
            });
        let pad = ((hi - lo) * 0.2).max(50.0);
        let mut chart = ChartBuilder::on(panel)
            .margin(8)
            .caption(
                format!(
                    "{name} {} point {} axis {}",
                    kind.label(),
                    truth.names()[point],
                    ["x", "y", "z"][axis]
                ),
                ("sans-serif", 16),
            )
            .x_label_area_size(28)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))?;
        chart.configure_mesh().x_desc("s").y_desc("mm").draw()?;
        chart
            .draw_series(
                series(noisy)
                    .into_iter()
                    .map(|p| Circle::new(p, 1, RGBColor(160, 160, 160).filled())),
            )?
            .label("corrupted")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, RGBColor(160, 160, 160).filled()));
        chart
            .draw_series(LineSeries::new(truth_s, BLACK.stroke_width(2)))?
            .label("truth")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        for (i, (method, m)) in refined.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(series(m), color.stroke_width(1)))?
                .label(method.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(written)
}

/// Runs `skelfilt eval`.
///
/// # Errors
/// Unknown methods or noise kinds, unreadable recordings, unwritable outputs.
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    if args.list {
        for (name, cfg) in skelfilt::eval::STANDARD_METHODS {
            let p = skelfilt::eval::method_pipeline(cfg)?;
            println!("{name:<20} look-ahead {}", p.lookahead());
        }
        return Ok(());
    }
    let inputs = if args.files.is_empty() {
        vec![default_dir()]
    } else {
        args.files.clone()
    };
    let files = expand(&inputs)?;
    if files.is_empty() {
        bail!(
            "no recordings (TRC, C3D, CSV) found in {}",
            inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let recordings = load(&files, args.rate, args.max_frames)?;
    let mut methods = if args.methods.is_empty() && !args.configs.is_empty() {
        Vec::new()
    } else {
        standard_methods(&args.methods).map_err(anyhow::Error::msg)?
    };
    for c in &args.configs {
        let text = std::fs::read_to_string(c).with_context(|| format!("reading {}", c.display()))?;
        let pipeline =
            skelfilt::pipeline::Pipeline::from_toml(&text).with_context(|| c.display().to_string())?;
        let name = c
            .file_stem()
            .map_or_else(|| c.display().to_string(), |s| s.to_string_lossy().into_owned());
        methods.push(skelfilt::eval::pipeline_method(&name, pipeline));
    }
    let config = EvalConfig {
        noises: noises(&args.noise)?,
        seed: args.seed,
        ..EvalConfig::default()
    };
    let total = (recordings.len() * config.noises.len()) as u64;
    let bar = super::bar(total, "eval");
    let rows = evaluate(&recordings, &methods, &config, |done, _| {
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    let md = report(&rows, &files, &config, args.rate);
    match &args.markdown {
        Some(p) => std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?,
        None => print!("{md}"),
    }
    if let Some(p) = &args.csv {
        std::fs::write(p, csv(&rows)).with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &args.json {
        std::fs::write(p, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(dir) = &args.plot {
        for (i, (name, truth)) in recordings.iter().enumerate() {
            let truth = truth.to_units(skelfilt::Units::M);
            let point = match &args.point {
                Some(p) => {
                    if let Some(i) = truth.point_index(p) {
                        i
                    } else {
                        eprintln!("{name}: no point named `{p}`, not plotted");
                        continue;
                    }
                }
                None => 0,
            };
            for &kind in &config.noises {
                let noisy = corrupt(&truth, kind, &config.params, case_seed(config.seed, i, kind));
                let refined: Vec<(String, Motion)> = methods
                    .iter()
                    .filter_map(|m| (m.run)(&noisy).ok().map(|r| (m.name.clone(), r)))
                    .collect();
                let path = plot_point(dir, name, kind, point, &truth, &noisy, &refined)?;
                eprintln!("wrote {}", path.display());
            }
        }
    }
    Ok(())
}
