//! `skelfilt info FILE`: what a recording holds and where its gaps are.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context as _;
use clap::Args;
use skelfilt::io::McapStream;
use skelfilt::io::wire::FrameKind;
use skelfilt::{GapKind, Motion};

/// Arguments of `skelfilt info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The recording (`.trc`, `.c3d`, `.csv`, `.mcap`: every channel and stream is listed).
    pub file: PathBuf,
}

/// Prints the summary of `args.file`.
///
/// # Errors
/// If the file cannot be read.
pub fn run(args: &InfoArgs) -> anyhow::Result<()> {
    let name = args.file.display().to_string();
    if skelfilt::io::Format::from_path(&args.file) == Some(skelfilt::io::Format::Mcap) {
        let bytes = std::fs::read(&args.file).with_context(|| format!("reading {name}"))?;
        let streams = skelfilt::io::read_mcap_streams(&bytes, &args.file)?;
        print!("{}", describe_mcap(&name, &streams));
        return Ok(());
    }
    let motion = skelfilt::io::read(&args.file)?;
    print!("{}", describe(&name, &motion));
    Ok(())
}

/// The text `skelfilt info` prints for an MCAP recording: one row per (channel, stream), then the summary
/// of each stream as [`describe`] gives it.
pub fn describe_mcap(name: &str, streams: &[McapStream]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "file:      {name}");
    let _ = writeln!(s, "streams:   {}", streams.len());
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "| channel | topic | stream | frames | points | rate (Hz) | duration (s) | missing (%) |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|");
    for st in streams {
        let m = &st.motion;
        let rate = m
            .effective_rate()
            .map_or_else(|| "-".to_owned(), |r| format!("{r:.3}"));
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {rate} | {:.3} | {:.2} |",
            channel_name(st.channel),
            st.topic,
            st.stream_id,
            m.frames(),
            m.points(),
            m.duration_s(),
            100.0 * m.missing_fraction()
        );
    }
    for st in streams {
        let _ = writeln!(s);
        let label = format!(
            "{name} ({} channel `{}`, stream {}; refine with --channel {} --stream {})",
            channel_name(st.channel),
            st.topic,
            st.stream_id,
            channel_name(st.channel),
            st.stream_id
        );
        s.push_str(&describe(&label, &st.motion));
    }
    s
}

/// `raw` or `refined`, as `--channel` takes it.
const fn channel_name(kind: FrameKind) -> &'static str {
    match kind {
        FrameKind::Raw => "raw",
        FrameKind::Refined => "refined",
    }
}

/// The text `skelfilt info` prints: a summary, then one table row per point.
pub fn describe(name: &str, m: &Motion) -> String {
    let mut s = String::new();
    let rate = match (m.rate(), m.effective_rate()) {
        (Some(r), _) => format!("{r} Hz"),
        (None, Some(r)) => format!("{r:.3} Hz (from timestamps)"),
        (None, None) => "unknown".to_owned(),
    };
    let _ = writeln!(s, "file:      {name}");
    let _ = writeln!(s, "frames:    {}", m.frames());
    let _ = writeln!(s, "rate:      {rate}");
    let _ = writeln!(s, "duration:  {:.3} s", m.duration_s());
    let _ = writeln!(s, "units:     {}", m.units().symbol());
    let _ = writeln!(s, "points:    {}", m.points());
    let _ = writeln!(s, "bones:     {}", m.bones().len());
    let _ = writeln!(
        s,
        "confidence: {}",
        if m.confidence().is_some() { "yes" } else { "no" }
    );
    let _ = writeln!(
        s,
        "missing:   {:.2} % of point samples",
        100.0 * m.missing_fraction()
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "| point | missing frames | gaps | interior | edge | longest gap (frames) |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|");
    for g in m.gaps() {
        let interior = g.runs.iter().filter(|r| r.kind == GapKind::Interior).count();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            g.name,
            g.missing_frames(),
            g.runs.len(),
            interior,
            g.runs.len() - interior,
            g.longest()
        );
    }
    s
}
