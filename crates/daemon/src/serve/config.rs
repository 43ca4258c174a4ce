//! `config/daemon.toml`: service names and daemon limits (serde, unknown keys rejected).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::streams::StreamLimits;

/// The whole daemon configuration. Every key is optional; a missing key takes the default documented on
/// its field (and written out in `config/daemon.toml`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// iceoryx2 service names.
    pub services: Services,
    /// Limits and timing of `skelfilt serve`.
    pub serve: ServeSettings,
}

/// iceoryx2 service names.
///
/// Each publish-subscribe service has an event service of the same name (iceoryx2 keys services by name
/// and messaging pattern, so the two do not clash): publishers of raw frames notify `input` after sending,
/// and the daemon notifies `output` after each burst of refined frames.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Services {
    /// Raw frames in. Default `"skelfilt/raw"`.
    pub input: String,
    /// Refined frames out. Default `"skelfilt/refined"`.
    pub output: String,
    /// Periodic statistics. Default `"skelfilt/stats"`.
    pub stats: String,
}

impl Default for Services {
    fn default() -> Self {
        Self {
            input: "skelfilt/raw".into(),
            output: "skelfilt/refined".into(),
            stats: "skelfilt/stats".into(),
        }
    }
}

/// Limits and timing of `skelfilt serve`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServeSettings {
    /// Most streams (stream ids) held at once, at most 64. Default 64.
    pub max_streams: usize,
    /// A stream silent for this long is dropped; its next frame starts fresh. Default 2000 ms.
    pub stream_timeout_ms: u64,
    /// Frames with a coordinate of larger magnitude are rejected. Default 1e6 (1 km in mm).
    pub coordinate_bound: f32,
    /// Longest wait for an input notification, in microseconds: the daemon wakes on the input event service
    /// (same name as `services.input`, event pattern) as soon as a publisher notifies it, and at the latest
    /// after this cycle, so frames of publishers that do not notify are served within one cycle.
    /// Default 1000.
    pub fallback_cycle_us: u64,
    /// Busy polling, in microseconds: for this long after the last received frame the daemon does not
    /// sleep but polls its input again at once, spinning on its core; then it sleeps on the input event
    /// service as usual. Default 0: never spins. Set it above the frame period (for example 2000 at
    /// 1 kHz) to keep the daemon awake while frames flow: no wake-up on the latency path and caches kept
    /// warm, for 100 % of one core while streams run (an idle daemon still sleeps). At most 1 s.
    pub spin_us: u64,
    /// Longest wait of `skelfilt record` for a notification, in microseconds: it wakes on the event services
    /// named like `services.input` and `services.output` as soon as a publisher or the daemon notifies, and
    /// at the latest after this cycle, so frames of publishers that do not notify are recorded too (they
    /// must not fill `input_buffer` within one cycle). Default 50.
    pub poll_interval_us: u64,
    /// Period of the stats report. Default 500 ms.
    pub stats_interval_ms: u64,
    /// Frames the daemon's input subscriber buffers (the raw service's `subscriber_max_buffer_size`).
    /// Default 1024: 64 ms of 16 streams at 1 kHz.
    pub input_buffer: usize,
    /// Frames each refined-frame subscriber buffers (the refined service's `subscriber_max_buffer_size`).
    /// Default 256.
    pub output_buffer: usize,
    /// When a refined-frame subscriber's buffer is full, overwrite its oldest frame (iceoryx2 safe overflow)
    /// instead of dropping the new one for it. Default true.
    pub output_safe_overflow: bool,
    /// Publishers allowed on each service. Default 16.
    pub max_publishers: usize,
    /// Subscribers allowed on each service. Default 16.
    pub max_subscribers: usize,
    /// Nodes allowed on each service. Default 32.
    pub max_nodes: usize,
    /// Pipeline configuration file (TOML) run on each stream. Default: none, use `preset`.
    pub pipeline: Option<PathBuf>,
    /// Built-in pipeline preset run on each stream when `pipeline` is not given. Must run online: causal
    /// (`mediapipe`, `kinect`, `kalman`, `imm`) or fixed-lag (`imm_smoother`: each refined frame carries the
    /// `seq`, `t_ns` and confidence of the input frame it describes, 10 frames back). Default `"mediapipe"`
    /// (One Euro).
    pub preset: String,
    /// Nominal frame rate of the streams in Hz, for the pipeline's cutoffs and durations (timestamps drive the
    /// filters; this only sets parameters given in frames or Hz). Default 30.
    pub rate_hz: f64,
    /// Units of the coordinates on the wire (`"m"` or `"mm"`), for parameters given in metres. Default `"m"`.
    pub units: skelfilt::Units,
    /// Point names, for per-point overrides in the pipeline; a stream whose point count differs uses
    /// `p0, p1, ...`. Default: none (`p0, p1, ...`).
    pub point_names: Vec<String>,
}

impl Default for ServeSettings {
    fn default() -> Self {
        Self {
            max_streams: 64,
            stream_timeout_ms: 2000,
            coordinate_bound: 1.0e6,
            fallback_cycle_us: 1000,
            spin_us: 0,
            poll_interval_us: 50,
            stats_interval_ms: 500,
            input_buffer: 1024,
            output_buffer: 256,
            output_safe_overflow: true,
            max_publishers: 16,
            max_subscribers: 16,
            max_nodes: 32,
            pipeline: None,
            preset: "mediapipe".into(),
            rate_hz: 30.0,
            units: skelfilt::Units::M,
            point_names: Vec::new(),
        }
    }
}

/// A configuration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read {path}: {error}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The file is not valid TOML or has unknown or ill-typed keys.
    #[error("{path}: {error}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The TOML error (with line and column).
        error: toml::de::Error,
    },
    /// A value is out of range.
    #[error("{path}: `{key}` {rule}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
        /// What it must satisfy.
        rule: &'static str,
    },
}

impl DaemonConfig {
    /// Reads and checks a configuration file.
    ///
    /// # Errors
    /// [`ConfigError`] naming the file and the problem.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            path: path.to_owned(),
            error,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and checks configuration text; `path` only names the source in errors.
    ///
    /// # Errors
    /// [`ConfigError`] naming the problem.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|error| ConfigError::Parse {
            path: path.to_owned(),
            error,
        })?;
        config.validate(path)?;
        Ok(config)
    }

    fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let s = &self.serve;
        let bad = |key, rule| {
            Err(ConfigError::Invalid {
                path: path.to_owned(),
                key,
                rule,
            })
        };
        if !(1..=crate::wire::MAX_STATS_STREAMS).contains(&s.max_streams) {
            return bad("serve.max_streams", "must lie in 1..=64");
        }
        if !(s.coordinate_bound.is_finite() && s.coordinate_bound > 0.0) {
            return bad("serve.coordinate_bound", "must be finite and > 0");
        }
        if s.input_buffer == 0 || s.output_buffer == 0 {
            return bad("serve.input_buffer/output_buffer", "must be >= 1");
        }
        if s.max_publishers == 0 || s.max_subscribers == 0 || s.max_nodes == 0 {
            return bad("serve.max_publishers/max_subscribers/max_nodes", "must be >= 1");
        }
        if !(s.rate_hz.is_finite() && s.rate_hz > 0.0) {
            return bad("serve.rate_hz", "must be finite and > 0");
        }
        if !(1..=1_000_000).contains(&s.fallback_cycle_us) {
            return bad("serve.fallback_cycle_us", "must lie in 1..=1000000 (1 us to 1 s)");
        }
        if s.spin_us > 1_000_000 {
            return bad("serve.spin_us", "must lie in 0..=1000000 (at most 1 s)");
        }
        if s.stats_interval_ms == 0 {
            return bad("serve.stats_interval_ms", "must be >= 1");
        }
        for (key, name) in [
            ("services.input", &self.services.input),
            ("services.output", &self.services.output),
            ("services.stats", &self.services.stats),
        ] {
            if name.is_empty() {
                return bad(key, "must not be empty");
            }
        }
        Ok(())
    }

    /// Prepends `prefix` to every service name (isolates a test or a second daemon).
    #[must_use]
    pub fn with_prefix(mut self, prefix: &str) -> Self {
        for name in [
            &mut self.services.input,
            &mut self.services.output,
            &mut self.services.stats,
        ] {
            name.insert_str(0, prefix);
        }
        self
    }

    /// The stream limits of [`ServeSettings`].
    pub fn stream_limits(&self) -> StreamLimits {
        StreamLimits {
            max_streams: self.serve.max_streams,
            stream_timeout: std::time::Duration::from_millis(self.serve.stream_timeout_ms),
            coordinate_bound: self.serve.coordinate_bound,
        }
    }
}
