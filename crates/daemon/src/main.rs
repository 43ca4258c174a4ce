//! The `skelfilt` command: one subcommand per job, each in its own module under `cli/`.

mod cli;

use clap::{Parser, Subcommand};

/// Real-time denoising and gap filling of 3D skeleton streams.
#[derive(Debug, Parser)]
#[command(name = "skelfilt", version, about)]
struct Cli {
    /// What to do.
    #[command(subcommand)]
    command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
enum Command {
    /// Refine a built-in synthetic walk with a few presets and print a table (no files needed).
    Demo(cli::demo::DemoArgs),
    /// Describe a recording: frames, rate, units, points, gaps per point.
    Info(cli::info::InfoArgs),
    /// Refine a recording with a preset, a config file or one filter, and write the result.
    Refine(cli::refine::RefineArgs),
    /// Every method x every noise type x every recording: markdown, CSV, JSON tables and optional plots.
    Eval(cli::eval::EvalArgs),
    /// Fit a learned model (low-dimensional Kalman or K-SVD dictionary) on clean recordings and write its JSON.
    Train(cli::train::TrainArgs),
    /// Refine skeleton streams from iceoryx2 shared memory until SIGINT/SIGTERM (see docs/wire.md).
    Serve(skelfilt_daemon::serve::cli::ServeArgs),
    /// Print the running daemon's counters and latency percentiles.
    Stats(skelfilt_daemon::serve::cli::StatsArgs),
    /// Record the raw and refined services into an MCAP file.
    Record(skelfilt_daemon::serve::cli::RecordArgs),
    /// Publish the raw frames of an MCAP recording again.
    Replay(skelfilt_daemon::serve::cli::ReplayArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Demo(args) => cli::demo::run(&args),
        Command::Info(args) => cli::info::run(&args),
        Command::Refine(args) => cli::refine::run(&args),
        Command::Eval(args) => cli::eval::run(&args),
        Command::Train(args) => cli::train::run(&args),
        Command::Serve(args) => Ok(args.run()?),
        Command::Stats(args) => Ok(args.run()?),
        Command::Record(args) => Ok(args.run()?),
        Command::Replay(args) => Ok(args.run()?),
    }
}
