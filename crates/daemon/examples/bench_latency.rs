//! Round-trip latency: raw iceoryx2 ping-pong versus a round trip through `skelfilt serve`, polling versus
//! event-driven, 1 and 16 streams at 1 kHz, in one run.
//!
//! ```text
//! cargo build --release -p skelfilt-daemon --bins --examples
//! target/release/examples/bench_latency [SECONDS_PER_CASE [ROUNDS]]      # default 10 s in 5 rounds
//! ```
//!
//! The client publishes `RawFrame`s (33 points) at 1 kHz per stream and times each frame from just before
//! its send to the arrival of the refined frame with the same stream id and sequence number. It sleeps on
//! the refined event service between ticks ([`EventWaiter`]; in the spin cases it polls in a busy loop),
//! and every server notifies it after each burst. Six cases (two servers in three modes), each in both
//! stream counts:
//!
//! * `iceoryx2 echo, poll`: a process of its own (this program run as `bench_latency --echo MODE PREFIX`,
//!   so that, like the daemon, it is across a process boundary from the client) copying each frame into a
//!   `RefinedFrame`, sleeping `node.wait(50 us)` between polls (the daemon's loop before it became
//!   event-driven);
//! * `skelfilt serve, poll`: the daemon with `fallback_cycle_us = 50`, the client not notifying, so the
//!   daemon polls every 50 us as it did before;
//! * `iceoryx2 echo, event`: the echo sleeping on the raw event service, the client notifying after each
//!   tick's sends: the raw iceoryx2 event-driven ping-pong;
//! * `skelfilt serve, event`: the daemon as shipped (defaults), the client notifying;
//! * `iceoryx2 echo, spin`: the echo polling in a busy loop, never sleeping, and the client busy polling
//!   for the answers too (as iceoryx2's own ping-pong benchmark does): no wake-up on either side;
//! * `skelfilt serve, spin`: the daemon with `spin_us = 10000` (busy polling while frames flow), the client
//!   notifying and busy polling.
//!
//! The daemon runs the `kalman` preset (`rate_hz = 1000`; another with `BENCH_PRESET=name`). Each case's
//! time is split into rounds, the cases alternating round by round, so slow drifts of a shared machine hit every case alike; the
//! histograms of a case's rounds are merged. Prints p50, p99, p99.9 and max in microseconds and what the
//! daemon adds over the echo of the same mode (differences of the percentiles, same run).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use skelfilt_daemon::serve::{
    DaemonConfig, EventWaiter, create_node, open_event_service, open_raw_service, open_refined_service,
    termination_requested,
};
use skelfilt_daemon::stats::read_stats;
use skelfilt_daemon::wire::{RawFrame, RefinedFrame};

const RING: usize = 8192;
const WARMUP_TICKS: u64 = 200;

/// Where the send time of frame `seq` of `stream` is kept.
fn slot(stream: u32, seq: u64) -> usize {
    #[expect(clippy::cast_possible_truncation, reason = "seq % 8192 fits usize")]
    let k = (seq % RING as u64) as usize;
    stream as usize * RING + k
}

fn frame(stream: u32, k: u64, t_ns: i64) -> RawFrame {
    let mut f = RawFrame {
        stream_id: stream,
        point_count: 33,
        seq: k,
        t_ns,
        ..RawFrame::default()
    };
    for j in 0..33 {
        let phase = k as f32 * 0.01 + j as f32 + stream as f32;
        f.xyz[3 * j] = phase.sin();
        f.xyz[3 * j + 1] = phase.cos();
        f.xyz[3 * j + 2] = 1.0;
    }
    f
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// The server polls every 50 us; the client does not notify.
    Poll,
    /// The server sleeps on the raw event service; the client notifies.
    Event,
    /// The server polls in a busy loop; the client notifies.
    Spin,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Self::Poll => "poll",
            Self::Event => "event",
            Self::Spin => "spin",
        }
    }
}

/// The baseline: echo raw frames as refined frames, waking like the daemon in `mode`, until SIGTERM. Prints
/// `ready` once its ports exist.
fn echo(config: &DaemonConfig, mode: Mode) {
    let node = create_node("bench-echo").expect("node");
    let raw = open_raw_service(&node, config).expect("raw");
    let refined = open_refined_service(&node, config).expect("refined");
    let sub = raw
        .subscriber_builder()
        .buffer_size(config.serve.input_buffer)
        .create()
        .expect("sub");
    let publisher = refined.publisher_builder().create().expect("pub");
    let waiter = EventWaiter::open(&node, config, &config.services.input).expect("raw listener");
    let notifier = open_event_service(&node, config, &config.services.output)
        .expect("refined event")
        .notifier_builder()
        .create()
        .expect("notifier");
    let mut out = RefinedFrame::default();
    println!("ready");
    while !termination_requested(&node) {
        match mode {
            Mode::Poll => {
                if node.wait(Duration::from_micros(50)).is_err() {
                    break;
                }
            }
            Mode::Event => {
                waiter.wait(Duration::from_millis(10)).expect("wait");
            }
            Mode::Spin => core::hint::spin_loop(),
        }
        let mut n = 0;
        while let Ok(Some(s)) = sub.receive() {
            let f = s.payload();
            out.stream_id = f.stream_id;
            out.point_count = f.point_count;
            out.seq = f.seq;
            out.t_ns = f.t_ns;
            out.xyz = f.xyz;
            out.confidence = f.confidence;
            out.daemon_seq += 1;
            publisher.send_copy(out).expect("send");
            n += 1;
        }
        if n > 0 {
            let _ = notifier.notify();
            if mode == Mode::Spin {
                waiter.wait(Duration::ZERO).expect("drain the raw listener");
            }
        }
    }
}

/// Records the round trip of `f` (1) unless it belongs to the warm-up or was already seen (0).
fn take(sent_at: &mut [Option<Instant>], f: &RefinedFrame, hist: &mut Histogram<u64>) -> u64 {
    match sent_at[slot(f.stream_id, f.seq)].take() {
        Some(t0) if f.seq >= WARMUP_TICKS => {
            hist.saturating_record(u64::try_from(t0.elapsed().as_nanos()).unwrap_or(u64::MAX));
            1
        }
        _ => 0,
    }
}

/// Publishes `streams` streams at 1 kHz for `seconds` (after a warm-up) and adds the round trips (ns) to
/// `hist`; returns the frames answered and sent.
fn measure(
    config: &DaemonConfig,
    mode: Mode,
    streams: u32,
    seconds: f64,
    hist: &mut Histogram<u64>,
) -> (u64, u64) {
    let node = create_node("bench-client").expect("node");
    let raw = open_raw_service(&node, config).expect("raw");
    let refined = open_refined_service(&node, config).expect("refined");
    let publisher = raw.publisher_builder().create().expect("pub");
    let notifier = open_event_service(&node, config, &config.services.input)
        .expect("raw event")
        .notifier_builder()
        .create()
        .expect("notifier");
    let sub = refined
        .subscriber_builder()
        .buffer_size(config.serve.output_buffer)
        .create()
        .expect("sub");
    let waiter = EventWaiter::open(&node, config, &config.services.output).expect("refined listener");
    let mut sent_at = vec![None::<Instant>; RING * streams as usize];
    let (mut answered, mut sent) = (0, 0);
    let period = Duration::from_millis(1);
    #[expect(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "seconds is small and positive"
    )]
    let ticks = (seconds * 1000.0) as u64 + WARMUP_TICKS;
    let start = Instant::now();
    let mut pending = Vec::with_capacity(streams as usize);
    for k in 0..ticks {
        let tick = start + period * u32::try_from(k).expect("ticks fit u32");
        loop {
            while let Ok(Some(s)) = sub.receive() {
                answered += take(&mut sent_at, s.payload(), hist);
            }
            let now = Instant::now();
            if now >= tick {
                break;
            }
            if mode == Mode::Spin {
                core::hint::spin_loop();
            } else {
                waiter.wait(tick - now).expect("wait");
            }
        }
        let t_ns = i64::try_from(k).expect("small") * 1_000_000;
        pending.clear();
        pending.extend((0..streams).map(|s| frame(s, k, t_ns)));
        for f in &pending {
            sent_at[slot(f.stream_id, k)] = Some(Instant::now());
            publisher.send_copy(*f).expect("send");
        }
        if mode != Mode::Poll {
            notifier.notify().expect("notify");
        }
        if k >= WARMUP_TICKS {
            sent += u64::from(streams);
        }
    }
    // The last answers.
    let end = Instant::now() + Duration::from_millis(50);
    while Instant::now() < end {
        while let Ok(Some(s)) = sub.receive() {
            answered += take(&mut sent_at, s.payload(), hist);
        }
        waiter.wait(Duration::from_millis(1)).expect("wait");
    }
    (answered, sent)
}

/// The daemon's own processing-time percentiles (us) of the last round.
#[derive(Default, Clone, Copy)]
struct Processing {
    frames: u64,
    p50: f64,
    p99: f64,
    p999: f64,
}

#[derive(Clone)]
struct Case {
    name: String,
    daemon: bool,
    mode: Mode,
    hist: Histogram<u64>,
    answered: u64,
    sent: u64,
    processing: Processing,
}

/// The daemon's pipeline preset: `BENCH_PRESET`, default `kalman`.
fn preset() -> String {
    std::env::var("BENCH_PRESET").unwrap_or_else(|_| "kalman".into())
}

fn write_config(mode: Mode) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!(
        "skelfilt_bench_{}_{}.toml",
        std::process::id(),
        mode.name()
    ));
    let cycle = match mode {
        Mode::Poll => "fallback_cycle_us = 50\n",
        Mode::Event => "",
        Mode::Spin => "spin_us = 10000\n",
    };
    std::fs::write(
        &path,
        format!("[serve]\npreset = \"{}\"\nrate_hz = 1000.0\n{cycle}", preset()),
    )
    .expect("write bench config");
    path
}

fn run_case(bin: &std::path::Path, case: &mut Case, streams: u32, seconds: f64, tag: &str) {
    let prefix = format!("bench_{}_{tag}/", std::process::id());
    if case.daemon {
        let config_path = write_config(case.mode);
        let config = DaemonConfig::load(&config_path)
            .expect("bench config")
            .with_prefix(&prefix);
        let mut child = Command::new(bin)
            .args(["serve", "--service-prefix", &prefix, "--config"])
            .arg(&config_path)
            .env("SKELFILT_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn skelfilt serve");
        read_stats(&config, Duration::from_secs(5)).expect("daemon up");
        let (a, s) = measure(&config, case.mode, streams, seconds, &mut case.hist);
        std::thread::sleep(Duration::from_millis(600)); // the next stats report covers every frame
        let stats = read_stats(&config, Duration::from_secs(2)).expect("stats");
        let _ = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status();
        let _ = child.wait();
        case.answered += a;
        case.sent += s;
        case.processing = Processing {
            frames: stats.latency_count,
            p50: stats.latency_p50_ns as f64 / 1e3,
            p99: stats.latency_p99_ns as f64 / 1e3,
            p999: stats.latency_p999_ns as f64 / 1e3,
        };
    } else {
        let config = DaemonConfig::default().with_prefix(&prefix);
        let mut child = Command::new(std::env::current_exe().expect("exe"))
            .args(["--echo", case.mode.name(), &prefix])
            .stdout(Stdio::piped())
            .spawn()
            .expect("spawn the echo process");
        let mut ready = String::new();
        BufReader::new(child.stdout.take().expect("echo stdout"))
            .read_line(&mut ready)
            .expect("echo ready");
        assert_eq!(ready.trim(), "ready", "echo process failed to start");
        let (a, s) = measure(&config, case.mode, streams, seconds, &mut case.hist);
        let _ = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status();
        let _ = child.wait();
        case.answered += a;
        case.sent += s;
    }
}

fn us(h: &Histogram<u64>, q: f64) -> f64 {
    h.value_at_quantile(q) as f64 / 1000.0
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg").map_or_else(
        |_| "?".into(),
        |s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "),
    )
}

#[expect(
    clippy::too_many_lines,
    reason = "one linear script: run the cases, print three tables"
)]
fn main() {
    let mut args = std::env::args().skip(1).peekable();
    if args.peek().map(String::as_str) == Some("--echo") {
        let mode = match args.nth(1).as_deref() {
            Some("poll") => Mode::Poll,
            Some("event") => Mode::Event,
            Some("spin") => Mode::Spin,
            other => panic!("--echo poll|event|spin PREFIX, not {other:?}"),
        };
        let prefix = args.next().expect("--echo MODE PREFIX");
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
        echo(&DaemonConfig::default().with_prefix(&prefix), mode);
        return;
    }
    let seconds: f64 = args.next().map_or(10.0, |s| s.parse().expect("seconds per case"));
    let rounds: u32 = args.next().map_or(5, |s| s.parse().expect("rounds"));
    let exe = std::env::current_exe().expect("exe");
    let bin = exe
        .parent()
        .and_then(|p| p.parent())
        .expect("target dir")
        .join("skelfilt");
    assert!(
        bin.exists(),
        "{} not built: cargo build --release -p skelfilt-daemon --bins",
        bin.display()
    );
    let cpus = std::thread::available_parallelism().map_or(0, std::num::NonZero::get);
    println!(
        "1 kHz per stream, {seconds} s per case in {rounds} rounds, 33 points per frame, {} preset; \
         {cpus} CPUs, load average at start {}",
        preset(),
        loadavg()
    );
    let per_round = seconds / f64::from(rounds);
    let template = |name: &str, daemon, mode| Case {
        name: name.into(),
        daemon,
        mode,
        hist: Histogram::new_with_bounds(1, 1_000_000_000, 3).expect("bounds"),
        answered: 0,
        sent: 0,
        processing: Processing::default(),
    };
    println!();
    println!("round trip in microseconds");
    println!();
    println!("| path | streams | answered / sent | p50 | p99 | p99.9 | max |");
    println!("|---|---|---|---|---|---|---|");
    let mut summary = Vec::new();
    for streams in [1, 16] {
        let mut cases = [
            template("iceoryx2 echo, poll", false, Mode::Poll),
            template("skelfilt serve, poll", true, Mode::Poll),
            template("iceoryx2 echo, event", false, Mode::Event),
            template("skelfilt serve, event", true, Mode::Event),
            template("iceoryx2 echo, spin", false, Mode::Spin),
            template("skelfilt serve, spin", true, Mode::Spin),
        ];
        for round in 0..rounds {
            for (i, case) in cases.iter_mut().enumerate() {
                run_case(&bin, case, streams, per_round, &format!("{streams}_{round}_{i}"));
            }
        }
        for c in &cases {
            println!(
                "| {} | {streams} | {} / {} | {:.1} | {:.1} | {:.1} | {:.1} |",
                c.name,
                c.answered,
                c.sent,
                us(&c.hist, 0.5),
                us(&c.hist, 0.99),
                us(&c.hist, 0.999),
                c.hist.max() as f64 / 1000.0
            );
        }
        summary.push((streams, cases));
    }
    println!();
    println!("what the daemon adds over the echo of the same mode (serve minus echo, microseconds)");
    println!();
    println!(
        "| mode | streams | p50 | p99 | p99.9 | daemon's own processing p50 / p99 / p99.9 (last round) |"
    );
    println!("|---|---|---|---|---|---|");
    for (streams, cases) in &summary {
        for pair in cases.chunks(2) {
            let (echo, serve) = (&pair[0].hist, &pair[1].hist);
            let p = pair[1].processing;
            println!(
                "| {} | {streams} | {:+.1} | {:+.1} | {:+.1} | {:.1} / {:.1} / {:.1} ({} frames) |",
                pair[1].mode.name(),
                us(serve, 0.5) - us(echo, 0.5),
                us(serve, 0.99) - us(echo, 0.99),
                us(serve, 0.999) - us(echo, 0.999),
                p.p50,
                p.p99,
                p.p999,
                p.frames
            );
        }
    }
    println!();
    println!("event-driven over polling (ratio of percentiles, same run)");
    println!();
    println!("| path | streams | p50 | p99 | p99.9 |");
    println!("|---|---|---|---|---|");
    for (streams, cases) in &summary {
        for (poll, event) in [(&cases[0], &cases[2]), (&cases[1], &cases[3])] {
            let r = |q| us(&event.hist, q) / us(&poll.hist, q);
            println!(
                "| {} | {streams} | {:.2} | {:.2} | {:.2} |",
                event.name.trim_end_matches(", event"),
                r(0.5),
                r(0.99),
                r(0.999)
            );
        }
    }
    println!();
    println!("load average at end {}", loadavg());
}
