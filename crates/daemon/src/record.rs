//! `skelfilt record --mcap FILE`: writes the raw and refined services into an MCAP file.
//!
//! Two channels, named after the services (`skelfilt/raw`, `skelfilt/refined` by default), each with a schema
//! named after its wire type whose data is the C declaration ([`crate::wire::C_HEADER`]). Each message is one
//! frame, encoded exactly as its `#[repr(C)]` layout ([`RawFrame::encode`], [`RefinedFrame::encode`]); chunks
//! are zstd-compressed. `log_time` is the wall-clock receive time in ns, `publish_time` the frame's `t_ns`
//! (0 if negative), `sequence` its `seq` truncated to 32 bits.
//!
//! Each channel's metadata holds `type_name`, `layout` (`docs/wire.md`), `units` (the configured wire units,
//! `m` or `mm`) and, when `point_names` is configured, `point_names` (one per line), so that
//! `skelfilt::io::read_mcap_bytes` (`skelfilt refine rec.mcap`, `skelfilt.read` in Python) names the points.
//!
//! [`record`] is event-driven like the daemon: it sleeps on the event services named like the input and the
//! output services ([`EventWaiter`]), so it wakes as soon as a publisher notifies after sending raw frames or
//! the daemon notifies after a burst of refined frames, and at the latest after `serve.poll_interval_us`, so
//! the frames of publishers that do not notify are recorded all the same.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mcap::records::MessageHeader;

use crate::serve::{
    DaemonConfig, EventWaiter, ServeError, create_node, open_raw_service, open_refined_service,
};
use crate::wire::{C_HEADER, RAW_TYPE_NAME, REFINED_TYPE_NAME, RawFrame, RefinedFrame};

/// Schema encoding of our channels: the data is a C declaration of the payload.
pub const SCHEMA_ENCODING: &str = skelfilt::io::wire::SCHEMA_ENCODING;
/// Message encoding of our channels: the little-endian bytes of the `#[repr(C)]` structure.
pub const MESSAGE_ENCODING: &str = skelfilt::io::wire::MESSAGE_ENCODING;

/// Failure of [`record`].
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The output file cannot be created.
    #[error("cannot create {path}: {error}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// Writing MCAP failed.
    #[error("writing {path}: {error}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP error.
        error: mcap::McapError,
    },
    /// iceoryx2 setup failed.
    #[error(transparent)]
    Ipc(#[from] ServeError),
}

/// What to record.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordOptions {
    /// The MCAP file to write.
    pub path: PathBuf,
    /// Stop after this long (default: until SIGINT/SIGTERM).
    pub duration: Option<Duration>,
    /// Stop after this many messages over both channels (default: no limit).
    pub max_messages: Option<u64>,
}

/// What [`record`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecordSummary {
    /// Raw frames written.
    pub raw: u64,
    /// Refined frames written.
    pub refined: u64,
    /// Wake-ups by a notification of the input or output event service.
    pub wakeups_notified: u64,
    /// Wake-ups at the end of a fallback cycle (`serve.poll_interval_us`) without a notification.
    pub wakeups_timeout: u64,
}

fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// An MCAP writer with our two channels.
pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    raw_channel: u16,
    refined_channel: u16,
    buf: Vec<u8>,
    summary: RecordSummary,
}

impl core::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("summary", &self.summary)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Creates `path` with channels `raw_topic` and `refined_topic` (metadata: units metres, no point names).
    ///
    /// # Errors
    /// [`RecordError`] if the file cannot be created or written.
    pub fn create(path: &Path, raw_topic: &str, refined_topic: &str) -> Result<Self, RecordError> {
        Self::create_with_layout(path, raw_topic, refined_topic, skelfilt::Units::M, &[])
    }

    /// Creates `path` with channels `raw_topic` and `refined_topic` whose metadata records the coordinate
    /// `units` and, if not empty, the `point_names` (see the module documentation).
    ///
    /// # Errors
    /// [`RecordError`] if the file cannot be created or written.
    pub fn create_with_layout(
        path: &Path,
        raw_topic: &str,
        refined_topic: &str,
        units: skelfilt::Units,
        point_names: &[String],
    ) -> Result<Self, RecordError> {
        let mcap_err = |error| RecordError::Mcap {
            path: path.to_owned(),
            error,
        };
        let file = File::create(path).map_err(|error| RecordError::Create {
            path: path.to_owned(),
            error,
        })?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("skelfilt")
            .library(concat!("skelfilt ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        let raw_schema = writer
            .add_schema(RAW_TYPE_NAME, SCHEMA_ENCODING, C_HEADER.as_bytes())
            .map_err(mcap_err)?;
        let refined_schema = writer
            .add_schema(REFINED_TYPE_NAME, SCHEMA_ENCODING, C_HEADER.as_bytes())
            .map_err(mcap_err)?;
        let meta = |ty: &str| {
            let mut m = BTreeMap::from([
                ("type_name".to_owned(), ty.to_owned()),
                ("layout".to_owned(), "docs/wire.md".to_owned()),
                (skelfilt::io::META_UNITS.to_owned(), units.symbol().to_owned()),
            ]);
            if !point_names.is_empty() {
                m.insert(skelfilt::io::META_POINT_NAMES.to_owned(), point_names.join("\n"));
            }
            m
        };
        let raw_channel = writer
            .add_channel(raw_schema, raw_topic, MESSAGE_ENCODING, &meta(RAW_TYPE_NAME))
            .map_err(mcap_err)?;
        let refined_channel = writer
            .add_channel(
                refined_schema,
                refined_topic,
                MESSAGE_ENCODING,
                &meta(REFINED_TYPE_NAME),
            )
            .map_err(mcap_err)?;
        Ok(Self {
            writer,
            path: path.to_owned(),
            raw_channel,
            refined_channel,
            buf: Vec::with_capacity(RefinedFrame::SIZE),
            summary: RecordSummary::default(),
        })
    }

    fn write(&mut self, channel_id: u16, seq: u64, t_ns: i64, log_time: u64) -> Result<(), RecordError> {
        #[expect(
            clippy::cast_possible_truncation,
            reason = "MCAP sequence is 32 bits; documented truncation"
        )]
        let sequence = seq as u32;
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time,
            publish_time: u64::try_from(t_ns).unwrap_or(0),
        };
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|error| RecordError::Mcap {
                path: self.path.clone(),
                error,
            })
    }

    /// Writes one raw frame received at `log_time` (ns since the Unix epoch).
    ///
    /// # Errors
    /// [`RecordError::Mcap`] on a write failure.
    pub fn write_raw(&mut self, frame: &RawFrame, log_time: u64) -> Result<(), RecordError> {
        self.buf.clear();
        frame.encode(&mut self.buf);
        self.write(self.raw_channel, frame.seq, frame.t_ns, log_time)?;
        self.summary.raw += 1;
        Ok(())
    }

    /// Writes one refined frame received at `log_time` (ns since the Unix epoch).
    ///
    /// # Errors
    /// [`RecordError::Mcap`] on a write failure.
    pub fn write_refined(&mut self, frame: &RefinedFrame, log_time: u64) -> Result<(), RecordError> {
        self.buf.clear();
        frame.encode(&mut self.buf);
        self.write(self.refined_channel, frame.seq, frame.t_ns, log_time)?;
        self.summary.refined += 1;
        Ok(())
    }

    /// Messages written so far.
    pub const fn summary(&self) -> RecordSummary {
        self.summary
    }

    /// Writes the summary section and closes the file.
    ///
    /// # Errors
    /// [`RecordError::Mcap`] on a write failure.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        self.writer.finish().map_err(|error| RecordError::Mcap {
            path: self.path.clone(),
            error,
        })?;
        Ok(self.summary)
    }
}

/// Records the configured raw and refined services into `options.path` until SIGINT/SIGTERM, the duration
/// or the message limit, waking on their event services (see the module documentation).
///
/// # Errors
/// [`RecordError`] if iceoryx2 setup or writing fails.
pub fn record(config: &DaemonConfig, options: &RecordOptions) -> Result<RecordSummary, RecordError> {
    let node = create_node("skelfilt-record")?;
    let raw = open_raw_service(&node, config)?;
    let refined = open_refined_service(&node, config)?;
    let ipc = |what: &str, e: &dyn core::fmt::Debug| {
        RecordError::Ipc(ServeError::Ipc {
            what: what.to_owned(),
            detail: format!("{e:?}"),
        })
    };
    let raw_sub = raw
        .subscriber_builder()
        .buffer_size(config.serve.input_buffer)
        .create()
        .map_err(|e| ipc("create raw subscriber", &e))?;
    let refined_sub = refined
        .subscriber_builder()
        .buffer_size(config.serve.output_buffer)
        .create()
        .map_err(|e| ipc("create refined subscriber", &e))?;
    let waiter = EventWaiter::open_all(&node, config, &[&config.services.input, &config.services.output])?;
    let mut recorder = Recorder::create_with_layout(
        &options.path,
        &config.services.input,
        &config.services.output,
        config.serve.units,
        &config.serve.point_names,
    )?;
    log::info!(
        "recording `{}` and `{}` into {}, waking on their event services or every {} us",
        config.services.input,
        config.services.output,
        options.path.display(),
        config.serve.poll_interval_us
    );
    let started = Instant::now();
    let limit = options.max_messages.unwrap_or(u64::MAX);
    let cycle = Duration::from_micros(config.serve.poll_interval_us.max(1));
    let count = |r: &Recorder| r.summary().raw + r.summary().refined;
    let (mut notified, mut timeouts, mut wait_errors) = (0_u64, 0_u64, 0_u64);
    'outer: loop {
        while let Ok(Some(sample)) = raw_sub.receive() {
            recorder.write_raw(sample.payload(), wall_ns())?;
            if count(&recorder) >= limit {
                break 'outer;
            }
        }
        while let Ok(Some(sample)) = refined_sub.receive() {
            recorder.write_refined(sample.payload(), wall_ns())?;
            if count(&recorder) >= limit {
                break 'outer;
            }
        }
        let timeout = match options.duration {
            Some(d) => match d.checked_sub(started.elapsed()) {
                Some(left) if !left.is_zero() => left.min(cycle),
                _ => break,
            },
            None => cycle,
        };
        if crate::serve::termination_requested(&node) {
            break;
        }
        // Frames that arrive after the drains above leave their notification pending: no wake-up is lost.
        match waiter.wait(timeout) {
            Ok(0) => timeouts += 1,
            Ok(_) => notified += 1,
            Err(e) => {
                // A failing wait (not a signal: that returns 0) falls back to sleeping one cycle.
                wait_errors += 1;
                if wait_errors.is_power_of_two() {
                    log::warn!("waiting on the event services failed ({wait_errors} times): {e}");
                }
                if node.wait(timeout).is_err() {
                    break;
                }
            }
        }
    }
    let mut summary = recorder.finish()?;
    summary.wakeups_notified = notified;
    summary.wakeups_timeout = timeouts;
    log::info!(
        "recorded {} raw and {} refined frames; woken {notified} times by notifications, {timeouts} by the \
         fallback cycle",
        summary.raw,
        summary.refined
    );
    Ok(summary)
}
