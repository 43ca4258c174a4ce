//! `skelfilt refine IN -o OUT`: run a pipeline (a preset, a config file, or one filter) over a recording.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context as _, bail};
use clap::Args;
use clap::builder::PossibleValuesParser;
use skelfilt::Motion;
use skelfilt::filters::Provenance;
use skelfilt::pipeline::{PRESETS, Pipeline, Refined};

/// Arguments of `skelfilt refine`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("method").required(true).args(["preset", "config", "filter"])))]
pub struct RefineArgs {
    /// The recording to refine (`.trc`, `.c3d`, `.csv`, `.mcap`).
    pub input: PathBuf,
    /// Where to write the result; the extension picks the format (`.trc`, `.c3d`, `.csv`, `.mcap`: raw
    /// frames of stream 0 that `skelfilt replay` publishes, and refined frames with the provenance that
    /// `--channel refined` reads back).
    #[arg(short, long)]
    pub output: PathBuf,
    /// MCAP input: the stream id to refine (default: the only stream of the channel).
    #[arg(long, value_name = "N")]
    pub stream: Option<u32>,
    /// MCAP input: the channel to read, `raw` (default) or `refined`.
    #[arg(long, value_name = "CHANNEL", value_parser = ["raw", "refined"])]
    pub channel: Option<String>,
    /// A named preset.
    #[arg(long, value_parser = PossibleValuesParser::new(PRESETS.iter().map(|p| p.name)))]
    pub preset: Option<String>,
    /// A pipeline config file (TOML, `[[stage]]` tables; see docs/pipeline.md).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// One stage of this kind (`one_euro`, `butterworth`, `kalman`, ...), with `--param`s.
    #[arg(long, value_name = "KIND")]
    pub filter: Option<String>,
    /// A parameter of `--filter`, `key=value` (repeat for more), e.g. `--param cutoff_hz=6`.
    #[arg(long = "param", value_name = "KEY=VALUE", requires = "filter")]
    pub params: Vec<String>,
    /// Resample the result to this frame rate (Hz) after the pipeline, which runs at the recording's own rate:
    /// a cubic spline through each run of samples, gaps kept, no anti-alias filter (put a low-pass stage in the
    /// pipeline when the motion has content above half the new rate); see `skelfilt::ops::resample`.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Also write one provenance code per output coordinate to this CSV (0 measured, 1 filtered, 2 filled,
    /// 3 predicted, 4 rejected, 5 missing).
    #[arg(long, value_name = "FLAGS.csv")]
    pub provenance: Option<PathBuf>,
    /// Also write the run's report as JSON.
    #[arg(long, value_name = "REPORT.json")]
    pub report: Option<PathBuf>,
}

/// The TOML of a one-stage pipeline: `kind = KIND` and each `key=value` (values that are not TOML are quoted).
///
/// # Errors
/// If a parameter has no `=`.
pub fn filter_toml(kind: &str, params: &[String]) -> anyhow::Result<String> {
    let quote = |v: &str| toml::Value::String(v.to_owned()).to_string();
    let mut s = format!("[[stage]]\nkind = {}\n", quote(kind));
    for p in params {
        let Some((key, value)) = p.split_once('=') else {
            bail!("--param `{p}` is not key=value");
        };
        let (key, value) = (key.trim(), value.trim());
        let is_toml = toml::from_str::<toml::Table>(&format!("v = {value}")).is_ok();
        let _ = writeln!(
            s,
            "{key} = {}",
            if is_toml { value.to_owned() } else { quote(value) }
        );
    }
    Ok(s)
}

/// The pipeline the arguments ask for.
fn pipeline(args: &RefineArgs) -> anyhow::Result<Pipeline> {
    if let Some(name) = &args.preset {
        return Ok(Pipeline::preset(name)?);
    }
    if let Some(path) = &args.config {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        return Pipeline::from_toml(&text).with_context(|| format!("config {}", path.display()));
    }
    let kind = args.filter.as_deref().unwrap_or_default();
    let text = filter_toml(kind, &args.params)?;
    Pipeline::from_toml(&text).with_context(|| format!("--filter {kind}"))
}

/// One CSV line per frame: `frame,time_s`, then one provenance code per coordinate.
pub fn provenance_csv(m: &Motion) -> String {
    let mut s = String::from("frame,time_s");
    for name in m.names() {
        for axis in ["x", "y", "z"] {
            let _ = write!(s, ",{name}_{axis}");
        }
    }
    s.push('\n');
    let w = m.points() * 3;
    let t0 = m.timestamps_ns().first().copied().unwrap_or(0);
    for t in 0..m.frames() {
        let _ = write!(s, "{t},{}", (m.timestamps_ns()[t] - t0) as f64 * 1e-9);
        for f in &m.provenance()[t * w..(t + 1) * w] {
            let _ = write!(s, ",{}", f.code());
        }
        s.push('\n');
    }
    s
}

/// Reads the input: MCAP with `--stream`/`--channel`, any other format by its extension.
///
/// # Errors
/// If the file cannot be read, or `--stream`/`--channel` are given for a format that has no streams.
pub fn read_input(args: &RefineArgs) -> anyhow::Result<Motion> {
    let is_mcap = skelfilt::io::Format::from_path(&args.input) == Some(skelfilt::io::Format::Mcap);
    if !is_mcap {
        if args.stream.is_some() || args.channel.is_some() {
            bail!(
                "--stream and --channel apply to .mcap input, not {}",
                args.input.display()
            );
        }
        return Ok(skelfilt::io::read(&args.input)?);
    }
    let channel = match args.channel.as_deref() {
        Some("refined") => skelfilt::io::wire::FrameKind::Refined,
        _ => skelfilt::io::wire::FrameKind::Raw,
    };
    let options = skelfilt::io::McapOptions {
        stream: args.stream,
        channel,
    };
    Ok(skelfilt::io::read_mcap_with(&args.input, &options)?)
}

/// A few lines saying what the run did.
pub fn summary(pipe: &Pipeline, refined: &Refined) -> String {
    let r = &refined.report;
    let mut s = String::new();
    let stages: Vec<&str> = pipe.config().stages.iter().map(|st| st.config.kind()).collect();
    let _ = writeln!(
        s,
        "pipeline `{}`: {} (look-ahead {})",
        pipe.name(),
        stages.join(" -> "),
        pipe.lookahead()
    );
    let _ = writeln!(s, "{} frames x {} points", r.frames, r.points);
    let _ = writeln!(
        s,
        "gaps: {} filled, {} left (longest left {} frames); rejected {} coordinates; short segments {}",
        r.gaps_filled, r.gaps_unfilled, r.longest_unfilled, r.rejections, r.short_segments
    );
    let counts: Vec<String> = Provenance::ALL
        .iter()
        .map(|&f| format!("{} {}", f.name(), r.count(f)))
        .collect();
    let _ = writeln!(s, "output coordinates: {}", counts.join(", "));
    s
}

/// Runs `skelfilt refine`.
///
/// # Errors
/// If the input cannot be read, the pipeline is invalid or fails on the data, or an output cannot be written.
pub fn run(args: &RefineArgs) -> anyhow::Result<()> {
    let pipe = pipeline(args)?;
    let progress = super::spinner(format!("reading {}", args.input.display()));
    let motion = read_input(args)?;
    progress.set_message(format!(
        "refining {} frames with `{}`",
        motion.frames(),
        pipe.name()
    ));
    let mut refined = pipe.run_offline(&motion)?;
    if let Some(rate) = args.rate {
        refined.motion = skelfilt::ops::resample::resample(&refined.motion, rate)
            .with_context(|| format!("resampling the result to {rate} Hz"))?;
    }
    progress.set_message(format!("writing {}", args.output.display()));
    skelfilt::io::write(&args.output, &refined.motion)?;
    if let Some(path) = &args.provenance {
        std::fs::write(path, provenance_csv(&refined.motion))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.report {
        let json = serde_json::to_string_pretty(&refined.report)?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    progress.finish_and_clear();
    eprint!("{}", summary(&pipe, &refined));
    if let Some(rate) = args.rate {
        eprintln!("resampled to {rate} Hz: {} frames", refined.motion.frames());
    }
    eprintln!("wrote {}", args.output.display());
    Ok(())
}
