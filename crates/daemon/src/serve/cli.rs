//! Command-line arguments of `skelfilt serve`, `stats`, `record` and `replay` (clap), and their entry points.

use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::Args;

use super::{DaemonConfig, ServeError, config::ConfigError, pipeline_factory, serve};
use crate::record::{RecordError, RecordOptions, record};
use crate::replay::{ReplayError, ReplayOptions, replay};
use crate::stats::{StatsError, read_stats, to_json, to_text};

/// Failure of one of the daemon's commands.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// The configuration file is unusable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// `serve` failed to set up.
    #[error(transparent)]
    Serve(#[from] ServeError),
    /// `stats` got no report.
    #[error(transparent)]
    Stats(#[from] StatsError),
    /// `record` failed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// `replay` failed.
    #[error(transparent)]
    Replay(#[from] ReplayError),
}

/// Options shared by the daemon's commands: which configuration and services.
#[derive(Debug, Clone, Args)]
pub struct ServiceArgs {
    /// Daemon configuration (TOML, see config/daemon.toml); default: the built-in defaults.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Prepended to every service name (isolates a test or a second daemon).
    #[arg(long, value_name = "PREFIX", default_value = "")]
    pub service_prefix: String,
}

impl ServiceArgs {
    /// The configuration these options select.
    ///
    /// # Errors
    /// [`ConfigError`] if the file is unusable.
    pub fn load(&self) -> Result<DaemonConfig, ConfigError> {
        let config = match &self.config {
            Some(path) => DaemonConfig::load(path)?,
            None => DaemonConfig::default(),
        };
        Ok(config.with_prefix(&self.service_prefix))
    }
}

/// `skelfilt serve`: refine skeleton streams from iceoryx2 shared memory.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Configuration and service names.
    #[command(flatten)]
    pub services: ServiceArgs,
    /// Pipeline preset per stream (overrides the config's `serve.preset`).
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
    /// Pipeline TOML file per stream (overrides the config's `serve.pipeline` and `--preset`).
    #[arg(long, value_name = "FILE")]
    pub pipeline: Option<PathBuf>,
}

impl ServeArgs {
    /// Runs the daemon until SIGINT/SIGTERM.
    ///
    /// # Errors
    /// [`CommandError`] if the configuration or iceoryx2 setup fails.
    pub fn run(&self) -> Result<(), CommandError> {
        crate::init_logging();
        let mut config = self.services.load()?;
        if let Some(p) = &self.preset {
            config.serve.preset.clone_from(p);
            config.serve.pipeline = None;
        }
        if let Some(p) = &self.pipeline {
            config.serve.pipeline = Some(p.clone());
        }
        let factory = pipeline_factory(&config)?;
        serve(&config, factory)?;
        Ok(())
    }
}

/// `skelfilt stats`: print the running daemon's counters and latency percentiles.
#[derive(Debug, Clone, Args)]
pub struct StatsArgs {
    /// Configuration and service names.
    #[command(flatten)]
    pub services: ServiceArgs,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Keep printing every report until interrupted.
    #[arg(long)]
    pub watch: bool,
    /// Seconds to wait for a report.
    #[arg(long, default_value_t = 3.0, value_name = "S")]
    pub timeout: f64,
}

impl StatsArgs {
    /// Prints one report (or every report with `--watch`).
    ///
    /// # Errors
    /// [`CommandError`] if no daemon answers in time.
    pub fn run(&self) -> Result<(), CommandError> {
        crate::init_logging();
        let config = self.services.load()?;
        let timeout = Duration::from_secs_f64(self.timeout.clamp(0.001, 3600.0));
        let mut last_uptime = None;
        loop {
            let s = read_stats(&config, timeout)?;
            if last_uptime != Some((s.pid, s.uptime_ns)) {
                last_uptime = Some((s.pid, s.uptime_ns));
                if self.json {
                    println!("{}", to_json(&s));
                } else {
                    print!("{}", to_text(&s));
                }
            }
            if !self.watch {
                return Ok(());
            }
        }
    }
}

/// `skelfilt record`: record the raw and refined services into an MCAP file.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// Configuration and service names.
    #[command(flatten)]
    pub services: ServiceArgs,
    /// The MCAP file to write.
    #[arg(long, value_name = "FILE")]
    pub mcap: PathBuf,
    /// Stop after this many seconds (default: at SIGINT/SIGTERM).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Stop after this many messages over both channels.
    #[arg(long, value_name = "N")]
    pub max_messages: Option<u64>,
}

impl RecordArgs {
    /// Records until interrupted or a limit is reached.
    ///
    /// # Errors
    /// [`CommandError`] if setup or writing fails.
    pub fn run(&self) -> Result<(), CommandError> {
        crate::init_logging();
        let config = self.services.load()?;
        let options = RecordOptions {
            path: self.mcap.clone(),
            duration: self.duration.map(|s| Duration::from_secs_f64(s.clamp(0.0, 1e9))),
            max_messages: self.max_messages,
        };
        let summary = record(&config, &options)?;
        println!(
            "{}: {} raw, {} refined frames (woken {} times by notifications, {} by the fallback cycle)",
            self.mcap.display(),
            summary.raw,
            summary.refined,
            summary.wakeups_notified,
            summary.wakeups_timeout
        );
        Ok(())
    }
}

/// `skelfilt replay`: publish the raw frames of an MCAP recording.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// Configuration and service names.
    #[command(flatten)]
    pub services: ServiceArgs,
    /// The MCAP file (written by `skelfilt record`).
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Publish as fast as possible instead of at the recorded rate.
    #[arg(long)]
    pub fast: bool,
}

impl ReplayArgs {
    /// Replays the file.
    ///
    /// # Errors
    /// [`CommandError`] if the file cannot be read or iceoryx2 setup fails.
    pub fn run(&self) -> Result<(), CommandError> {
        crate::init_logging();
        let config = self.services.load()?;
        let sent = replay(
            &config,
            &ReplayOptions {
                path: self.file.clone(),
                fast: self.fast,
            },
        )?;
        println!("{}: {sent} frames published", display(&self.file));
        Ok(())
    }
}

fn display(p: &Path) -> std::path::Display<'_> {
    p.display()
}
