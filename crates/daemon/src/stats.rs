//! Daemon statistics: latency percentiles (hdrhistogram), counters, and the `skelfilt stats` reader.

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::prelude::*;

use crate::serve::config::DaemonConfig;
use crate::streams::{Reject, Totals};
use crate::wire::{MAX_STATS_STREAMS, StatsFrame, StreamStats};

/// Processing-time histogram in nanoseconds (1 ns to 10 s, 3 significant digits).
#[derive(Debug, Clone)]
pub struct Latency {
    histogram: Histogram<u64>,
}

impl Default for Latency {
    fn default() -> Self {
        Self::new()
    }
}

impl Latency {
    /// An empty histogram.
    ///
    /// # Panics
    /// Never: the bounds are constants hdrhistogram accepts.
    pub fn new() -> Self {
        Self {
            histogram: Histogram::new_with_bounds(1, 10_000_000_000, 3)
                .expect("constant histogram bounds are valid"),
        }
    }

    /// Records one processing time; values above the range are clamped to it.
    pub fn record(&mut self, ns: u64) {
        self.histogram.saturating_record(ns.max(1));
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.histogram.len()
    }

    /// The value at `quantile` in `[0, 1]` (0 when empty).
    pub fn quantile(&self, quantile: f64) -> u64 {
        if self.histogram.is_empty() {
            0
        } else {
            self.histogram.value_at_quantile(quantile)
        }
    }

    /// Largest recorded value (0 when empty).
    pub fn max(&self) -> u64 {
        if self.histogram.is_empty() {
            0
        } else {
            self.histogram.max()
        }
    }
}

/// Resident set size of this process in bytes, from `/proc/self/statm` (`None` where unavailable).
pub fn rss_bytes() -> Option<u64> {
    rss_of("self")
}

/// Resident set size of process `pid` (`"self"` or a number) in bytes, from `/proc/PID/statm`.
pub fn rss_of(pid: &str) -> Option<u64> {
    let statm = std::fs::read_to_string(format!("/proc/{pid}/statm")).ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    // Linux page size on every platform iceoryx2 supports here; statm counts pages.
    Some(pages * 4096)
}

/// CPU time (user plus system) used so far by process `pid` (`"self"` or a number), from fields 14 and 15
/// of `/proc/PID/stat` (`None` where unavailable).
///
/// The fields count clock ticks of `USER_HZ`, which Linux fixes at 100 per second for user space on
/// every architecture iceoryx2 supports here; the resolution is therefore 10 ms.
pub fn cpu_time_of(pid: &str) -> Option<Duration> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may contain spaces: count fields after its end.
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace();
    // `rest` starts at field 3 (state); utime and stime are fields 14 and 15.
    let utime: u64 = fields.nth(11)?.parse().ok()?;
    let stime: u64 = fields.next()?.parse().ok()?;
    Some(Duration::from_millis((utime + stime) * 10))
}

/// Fills a [`StatsFrame`] from the daemon's counters.
pub fn build_frame<'a>(
    started: Instant,
    totals: &Totals,
    streams: impl Iterator<Item = &'a StreamStats>,
    publish_errors: u64,
    latency: &Latency,
    out: &mut StatsFrame,
) {
    out.wall_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
    out.uptime_ns = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
    out.pid = std::process::id();
    out.frames_in = totals.frames_in;
    out.frames_out = totals.frames_out;
    out.rejected = totals.rejected;
    out.rejected_stream_limit = totals.rejected_stream_limit;
    out.seq_gaps = totals.seq_gaps;
    out.streams_created = totals.streams_created;
    out.streams_expired = totals.streams_expired;
    out.publish_errors = publish_errors;
    out.latency_count = latency.count();
    out.latency_p50_ns = latency.quantile(0.5);
    out.latency_p90_ns = latency.quantile(0.9);
    out.latency_p99_ns = latency.quantile(0.99);
    out.latency_p999_ns = latency.quantile(0.999);
    out.latency_max_ns = latency.max();
    out.rss_bytes = rss_bytes().unwrap_or(0);
    let mut n = 0;
    for (dst, s) in out.streams.iter_mut().zip(streams) {
        *dst = *s;
        n += 1;
    }
    out.streams[n..].fill(StreamStats::default());
    #[expect(clippy::cast_possible_truncation, reason = "n <= MAX_STATS_STREAMS = 64")]
    let n32 = n as u32;
    out.stream_count = n32;
    out.streams_active = n32;
    debug_assert!(n <= MAX_STATS_STREAMS);
}

/// Renders a stats frame as JSON (one object; per-stream counters under `streams`).
pub fn to_json(s: &StatsFrame) -> serde_json::Value {
    let rejected = |r: &[u64]| {
        Reject::PER_STREAM
            .iter()
            .map(|k| (k.name().to_owned(), serde_json::Value::from(r[*k as usize])))
            .collect::<serde_json::Map<_, _>>()
    };
    let streams: Vec<_> = s
        .streams()
        .iter()
        .map(|st| {
            serde_json::json!({
                "stream_id": st.stream_id,
                "point_count": st.point_count,
                "frames_in": st.frames_in,
                "frames_out": st.frames_out,
                "rejected": rejected(&st.rejected),
                "seq_gaps": st.seq_gaps,
                "last_seq": st.last_seq,
            })
        })
        .collect();
    serde_json::json!({
        "wall_ns": s.wall_ns,
        "uptime_ns": s.uptime_ns,
        "pid": s.pid,
        "streams_active": s.streams_active,
        "frames_in": s.frames_in,
        "frames_out": s.frames_out,
        "rejected": rejected(&s.rejected),
        "rejected_stream_limit": s.rejected_stream_limit,
        "seq_gaps": s.seq_gaps,
        "streams_created": s.streams_created,
        "streams_expired": s.streams_expired,
        "publish_errors": s.publish_errors,
        "latency_ns": {
            "count": s.latency_count,
            "p50": s.latency_p50_ns,
            "p90": s.latency_p90_ns,
            "p99": s.latency_p99_ns,
            "p999": s.latency_p999_ns,
            "max": s.latency_max_ns,
        },
        "rss_bytes": s.rss_bytes,
        "streams": streams,
    })
}

/// Renders a stats frame as a human-readable table.
pub fn to_text(s: &StatsFrame) -> String {
    let mut o = String::new();
    let total_rejected: u64 = s.rejected.iter().sum::<u64>() + s.rejected_stream_limit;
    let _ = writeln!(
        o,
        "skelfilt serve (pid {}), up {:.1} s, {} streams, rss {:.1} MiB",
        s.pid,
        s.uptime_ns as f64 * 1e-9,
        s.streams_active,
        s.rss_bytes as f64 / 1_048_576.0
    );
    let _ = writeln!(
        o,
        "frames in {}  out {}  rejected {}  seq gaps {}  publish errors {}",
        s.frames_in, s.frames_out, total_rejected, s.seq_gaps, s.publish_errors
    );
    let _ = writeln!(
        o,
        "processing latency (us): p50 {:.1}  p90 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}  (n = {})",
        s.latency_p50_ns as f64 * 1e-3,
        s.latency_p90_ns as f64 * 1e-3,
        s.latency_p99_ns as f64 * 1e-3,
        s.latency_p999_ns as f64 * 1e-3,
        s.latency_max_ns as f64 * 1e-3,
        s.latency_count
    );
    if total_rejected > 0 {
        let _ = write!(o, "rejected:");
        for k in Reject::PER_STREAM {
            let _ = write!(o, " {} {}", k.name(), s.rejected[k as usize]);
        }
        let _ = writeln!(o, " stream_limit {}", s.rejected_stream_limit);
    }
    let _ = writeln!(
        o,
        "{:>8} {:>6} {:>10} {:>10} {:>8} {:>8}",
        "stream", "points", "in", "out", "rejected", "gaps"
    );
    for st in s.streams() {
        let _ = writeln!(
            o,
            "{:>8} {:>6} {:>10} {:>10} {:>8} {:>8}",
            st.stream_id,
            st.point_count,
            st.frames_in,
            st.frames_out,
            st.rejected.iter().sum::<u64>(),
            st.seq_gaps
        );
    }
    o
}

/// Failure of [`read_stats`].
#[derive(Debug, thiserror::Error)]
pub enum StatsError {
    /// iceoryx2 could not set up the node, service or subscriber.
    #[error("iceoryx2: {0}")]
    Ipc(String),
    /// No stats frame arrived in time.
    #[error("no stats on service `{service}` within {timeout:?}: is `skelfilt serve` running?")]
    Timeout {
        /// The service name.
        service: String,
        /// How long we waited.
        timeout: Duration,
    },
    /// Interrupted by SIGINT/SIGTERM.
    #[error("interrupted")]
    Interrupted,
}

/// Waits up to `timeout` for the next stats frame of the daemon configured by `config` (the service keeps
/// the latest report as history, so a running daemon answers at once).
///
/// # Errors
/// [`StatsError`] when iceoryx2 fails, nothing arrives in time, or a signal interrupts.
pub fn read_stats(config: &DaemonConfig, timeout: Duration) -> Result<StatsFrame, StatsError> {
    let ipc = |e: &dyn core::fmt::Debug| StatsError::Ipc(format!("{e:?}"));
    let node = NodeBuilder::new().create::<ipc::Service>().map_err(|e| ipc(&e))?;
    let service =
        crate::serve::open_stats_service(&node, config).map_err(|e| StatsError::Ipc(e.to_string()))?;
    let subscriber = service.subscriber_builder().create().map_err(|e| ipc(&e))?;
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(sample) = subscriber.receive().map_err(|e| ipc(&e))? {
            return Ok(*sample.payload());
        }
        if Instant::now() >= deadline {
            return Err(StatsError::Timeout {
                service: config.services.stats.clone(),
                timeout,
            });
        }
        if node.wait(Duration::from_millis(5)).is_err() {
            return Err(StatsError::Interrupted);
        }
    }
}
