//! Bounded soak of `skelfilt serve`: many streams at a fixed rate for a while, checking that no input frame is
//! lost and that the daemon's memory stays bounded; it also reports the daemon's CPU time, so the same run
//! answers "how many streams does one core hold".
//!
//! ```text
//! scripts/soak.sh                     # 16 streams at 500 Hz for 20 s
//! target/release/examples/soak STREAMS HZ SECONDS
//! SOAK_PRESET=kalman SOAK_DAEMON_CPU=0 taskset -c 1 target/release/examples/soak 64 1000 20
//! ```
//!
//! `SOAK_PRESET` picks the daemon's pipeline preset (default: the config default); `SOAK_DAEMON_CPU=N`
//! starts the daemon under `taskset -c N` (one core); `SOAK_SPIN_US=N` sets the daemon's `serve.spin_us`
//! (busy polling for N us after each frame). The client publishes every stream's frame of a tick,
//! notifies the daemon once (iceoryx2 event service) and sleeps on the refined event service until the
//! next tick.
//!
//! The daemon runs with a soak configuration (written to a temporary file and passed with `--config`): the
//! defaults except `serve.output_buffer`, which holds a quarter second of refined frames (at least the default
//! 256), and `serve.max_subscribers = 4`, which keeps the refined service's shared memory small.
//!
//! Passes (exit 0) when the daemon received and refined every frame sent (no rejection, no sequence gap, no
//! publish error), no refined frame reached this client out of order (a sequence number at or below the last
//! one of its stream), and the daemon's resident memory (sampled from `/proc/PID/statm` once a second) grew by
//! less than 4 MiB after the first second. Refined frames this client lost from its own subscriber buffer
//! (forward gaps in a stream's sequence: the client, not the daemon, stalled longer than the buffer holds) are
//! counted and reported but do not fail the soak: the daemon's output contract for a slow subscriber is to
//! drop its oldest frames (`output_safe_overflow`), and this soak measures the daemon.

use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use skelfilt_daemon::serve::{
    DaemonConfig, EventWaiter, create_node, open_event_service, open_raw_service, open_refined_service,
};
use skelfilt_daemon::stats::{cpu_time_of, read_stats, rss_of};
use skelfilt_daemon::wire::{RawFrame, RefinedFrame};

fn arg<T: std::str::FromStr>(n: usize, default: T) -> T {
    std::env::args().nth(n).map_or(default, |s| {
        s.parse()
            .unwrap_or_else(|_| panic!("argument {n}: bad value `{s}`"))
    })
}

/// What this client saw of the refined frames, per stream sequence number.
#[derive(Default)]
struct Tally {
    received: u64,
    /// A sequence number at or below the last one of its stream.
    out_of_order: u64,
    /// Forward gaps: frames this client's subscriber buffer dropped.
    dropped: u64,
    /// Frames before each stream's first refined frame.
    head_missing: u64,
    last_seq: Vec<Option<u64>>,
}

impl Tally {
    fn count(&mut self, r: &RefinedFrame) {
        self.received += 1;
        let last = &mut self.last_seq[r.stream_id as usize];
        match *last {
            Some(l) if r.seq <= l => self.out_of_order += 1,
            Some(l) => self.dropped += r.seq - l - 1,
            None => self.head_missing += r.seq,
        }
        *last = Some(r.seq);
    }
}

#[expect(
    clippy::too_many_lines,
    reason = "one linear script: start, publish, check, report"
)]
fn main() -> ExitCode {
    let streams: u32 = arg(1, 16);
    let hz: u64 = arg(2, 500);
    let seconds: u64 = arg(3, 20);
    let exe = std::env::current_exe().expect("exe");
    let bin = exe
        .parent()
        .and_then(|p| p.parent())
        .expect("target dir")
        .join("skelfilt");
    let prefix = format!("soak_{}/", std::process::id());
    let output_buffer = (u64::from(streams) * hz / 4).clamp(256, 65_536);
    let spin = std::env::var("SOAK_SPIN_US")
        .ok()
        .filter(|us| !us.is_empty())
        .map_or_else(String::new, |us| format!("spin_us = {us}\n"));
    let config_text = format!("[serve]\noutput_buffer = {output_buffer}\nmax_subscribers = 4\n{spin}");
    let config_path = std::env::temp_dir().join(format!("skelfilt_soak_{}.toml", std::process::id()));
    std::fs::write(&config_path, &config_text).expect("write the soak configuration");
    let config = DaemonConfig::parse(&config_text, &config_path)
        .expect("soak configuration")
        .with_prefix(&prefix);
    let preset = std::env::var("SOAK_PRESET").ok();
    let cpu = std::env::var("SOAK_DAEMON_CPU").ok();
    let mut cmd = if let Some(cpu) = &cpu {
        let mut c = Command::new("taskset");
        c.args(["-c", cpu]).arg(&bin);
        c
    } else {
        Command::new(&bin)
    };
    cmd.args(["serve", "--service-prefix", &prefix, "--config"])
        .arg(&config_path);
    if let Some(p) = &preset {
        cmd.args(["--preset", p]);
    }
    let mut child = cmd
        .env("SKELFILT_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn skelfilt serve");
    // `taskset` execs the daemon: same pid.
    let pid = child.id().to_string();
    read_stats(&config, Duration::from_secs(5)).expect("daemon up");

    let node = create_node("soak-client").expect("node");
    let raw = open_raw_service(&node, &config).expect("raw");
    let refined = open_refined_service(&node, &config).expect("refined");
    let publisher = raw.publisher_builder().create().expect("pub");
    let sub = refined
        .subscriber_builder()
        .buffer_size(config.serve.output_buffer)
        .create()
        .expect("sub");
    let notifier = open_event_service(&node, &config, &config.services.input)
        .expect("raw event")
        .notifier_builder()
        .create()
        .expect("notifier");
    let waiter = EventWaiter::open(&node, &config, &config.services.output).expect("refined listener");

    let period = Duration::from_nanos(1_000_000_000 / hz);
    let ticks = hz * seconds;
    let mut tally = Tally {
        last_seq: vec![None; streams as usize],
        ..Tally::default()
    };
    let mut rss = Vec::new();
    let cpu_start = cpu_time_of(&pid);
    let start = Instant::now();
    let mut next_sample = start;
    let mut f = RawFrame {
        point_count: 33,
        ..RawFrame::default()
    };
    for k in 0..ticks {
        let tick = start + period * u32::try_from(k).expect("ticks fit u32");
        loop {
            while let Ok(Some(s)) = sub.receive() {
                tally.count(s.payload());
            }
            let now = Instant::now();
            if now >= tick {
                break;
            }
            waiter.wait(tick - now).expect("wait on refined event");
        }
        if Instant::now() >= next_sample {
            rss.push(rss_of(&pid).unwrap_or(0));
            next_sample += Duration::from_secs(1);
        }
        for s in 0..streams {
            f.stream_id = s;
            f.seq = k;
            f.t_ns = i64::try_from(k).expect("small") * i64::try_from(period.as_nanos()).expect("small");
            for j in 0..33 {
                let phase = k as f32 * 0.01 + j as f32 + s as f32;
                f.xyz[3 * j] = phase.sin();
                f.xyz[3 * j + 1] = phase.cos();
                f.xyz[3 * j + 2] = 1.0;
            }
            publisher.send_copy(f).expect("send");
        }
        notifier.notify().expect("notify");
    }
    let cpu_end = cpu_time_of(&pid);
    let wall = start.elapsed();
    let end = Instant::now() + Duration::from_secs(1);
    while Instant::now() < end && tally.received + tally.dropped < ticks * u64::from(streams) {
        while let Ok(Some(s)) = sub.receive() {
            tally.count(s.payload());
        }
        waiter
            .wait(Duration::from_millis(1))
            .expect("wait on refined event");
    }
    std::thread::sleep(Duration::from_millis(600));
    let stats = read_stats(&config, Duration::from_secs(2)).expect("stats");
    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    let status = child.wait().expect("wait daemon");
    let _ = std::fs::remove_file(&config_path);
    // Frames never seen at the tail of a stream are lost too.
    let tail_missing: u64 = tally
        .last_seq
        .iter()
        .map(|l| l.map_or(ticks, |l| ticks - 1 - l))
        .sum();
    let Tally {
        received,
        out_of_order,
        dropped,
        head_missing,
        ..
    } = tally;
    let client_dropped = dropped + tail_missing + head_missing;
    println!(
        "refined frames never seen: {head_missing} before each stream's first, {dropped} in gaps, {tail_missing} \
         after each stream's last"
    );

    let sent = ticks * u64::from(streams);
    let rejected: u64 = stats.rejected.iter().sum::<u64>() + stats.rejected_stream_limit;
    let growth = rss
        .last()
        .copied()
        .unwrap_or(0)
        .saturating_sub(rss.get(1).copied().unwrap_or(0));
    println!(
        "soak: {streams} streams x {hz} Hz x {seconds} s = {sent} frames sent, preset {}, daemon on {}",
        preset.as_deref().unwrap_or("(config default)"),
        cpu.as_deref()
            .map_or_else(|| "any CPU".to_owned(), |c| format!("CPU {c}"))
    );
    println!(
        "daemon: in {} out {} rejected {rejected} seq_gaps {} publish_errors {}; client (subscriber buffer \
         {output_buffer}) received {received}, out of order {out_of_order}, lost from its own buffer \
         {client_dropped}",
        stats.frames_in, stats.frames_out, stats.seq_gaps, stats.publish_errors
    );
    if client_dropped > 0 {
        println!(
            "soak: note: this client stalled longer than its {output_buffer}-frame buffer and lost \
             {client_dropped} refined frames (the daemon's output contract for a slow subscriber); not a failure"
        );
    }
    println!(
        "daemon processing latency us: p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1}",
        stats.latency_p50_ns as f64 / 1e3,
        stats.latency_p99_ns as f64 / 1e3,
        stats.latency_p999_ns as f64 / 1e3,
        stats.latency_max_ns as f64 / 1e3
    );
    println!(
        "daemon RSS MiB per second: {:?}; growth after 1 s: {:.2} MiB; exit {status}",
        rss.iter()
            .map(|b| (*b as f64 / 1_048_576.0 * 100.0).round() / 100.0)
            .collect::<Vec<_>>(),
        growth as f64 / 1_048_576.0
    );
    if let (Some(a), Some(b)) = (cpu_start, cpu_end) {
        let cpu = b.saturating_sub(a);
        println!(
            "daemon CPU time while publishing: {:.3} s of {:.3} s wall = {:.1} % of one core; {:.2} us per frame \
             (all its work: waits, receive, refine, publish, notify)",
            cpu.as_secs_f64(),
            wall.as_secs_f64(),
            100.0 * cpu.as_secs_f64() / wall.as_secs_f64(),
            cpu.as_secs_f64() * 1e6 / sent.max(1) as f64
        );
    }
    let ok = stats.frames_in == sent
        && stats.frames_out == sent
        && rejected == 0
        && stats.seq_gaps == 0
        && stats.publish_errors == 0
        && out_of_order == 0
        && growth < 4 * 1_048_576
        && status.success();
    if ok {
        println!("soak: PASS");
        ExitCode::SUCCESS
    } else {
        println!("soak: FAIL");
        ExitCode::FAILURE
    }
}
