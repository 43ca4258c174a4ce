//! `skelfilt replay FILE`: publishes the raw frames of an MCAP recording again, at the recorded rate or as
//! fast as possible (`--fast`).
//!
//! The raw channel is the one whose schema is named `SkelfiltRawFrameV1` (as `skelfilt record` writes it);
//! the pacing follows the messages' `log_time`. After each frame it notifies the event service named like the
//! raw service, so `skelfilt serve` (and `skelfilt record`) wake at once.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::serve::{DaemonConfig, ServeError, create_node, open_event_service, open_raw_service};
use crate::wire::{DecodeError, RAW_TYPE_NAME, RawFrame};

/// Failure of [`read_raw_frames`] or [`replay`].
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file cannot be read.
    #[error("cannot read {path}: {error}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The file is not valid MCAP.
    #[error("{path}: {error}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP error.
        error: mcap::McapError,
    },
    /// A message of the raw channel is not a raw frame.
    #[error("{path}: message {index} of `{topic}`: {error}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The channel topic.
        topic: String,
        /// Index of the message among the raw channel's messages.
        index: usize,
        /// Why it does not decode.
        error: DecodeError,
    },
    /// The file has no channel with schema `SkelfiltRawFrameV1`.
    #[error("{path}: no channel with schema `SkelfiltRawFrameV1`")]
    NoRawChannel {
        /// The file.
        path: PathBuf,
    },
    /// iceoryx2 setup or publishing failed.
    #[error(transparent)]
    Ipc(#[from] ServeError),
}

/// One recorded raw frame and its receive time (ns since the Unix epoch).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordedFrame {
    /// `log_time` of the message.
    pub log_time: u64,
    /// The frame.
    pub frame: RawFrame,
}

/// Reads every raw frame of an MCAP recording, in file order.
///
/// # Errors
/// [`ReplayError`] naming the file (and message) if it cannot be read or decoded, or has no raw channel.
pub fn read_raw_frames(path: &Path) -> Result<Vec<RecordedFrame>, ReplayError> {
    let bytes = std::fs::read(path).map_err(|error| ReplayError::Read {
        path: path.to_owned(),
        error,
    })?;
    let stream = mcap::MessageStream::new(&bytes).map_err(|error| ReplayError::Mcap {
        path: path.to_owned(),
        error,
    })?;
    let mut frames = Vec::new();
    let mut saw_channel = false;
    for message in stream {
        let message = message.map_err(|error| ReplayError::Mcap {
            path: path.to_owned(),
            error,
        })?;
        let is_raw = message
            .channel
            .schema
            .as_ref()
            .is_some_and(|s| s.name == RAW_TYPE_NAME);
        if !is_raw {
            continue;
        }
        saw_channel = true;
        let frame = RawFrame::decode(&message.data).map_err(|error| ReplayError::Decode {
            path: path.to_owned(),
            topic: message.channel.topic.clone(),
            index: frames.len(),
            error,
        })?;
        frames.push(RecordedFrame {
            log_time: message.log_time,
            frame,
        });
    }
    if !saw_channel {
        // An empty recording still has the channel in its summary; only a foreign file lacks it.
        let summary = mcap::Summary::read(&bytes).map_err(|error| ReplayError::Mcap {
            path: path.to_owned(),
            error,
        })?;
        let has = summary.is_some_and(|s| {
            s.channels
                .values()
                .any(|c| c.schema.as_ref().is_some_and(|s| s.name == RAW_TYPE_NAME))
        });
        if !has {
            return Err(ReplayError::NoRawChannel {
                path: path.to_owned(),
            });
        }
    }
    Ok(frames)
}

/// How to replay.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplayOptions {
    /// The MCAP file.
    pub path: PathBuf,
    /// Publish as fast as possible instead of at the recorded rate.
    pub fast: bool,
}

/// Publishes the raw frames of `options.path` on the configured raw service; returns how many were sent.
/// Stops early (with the count so far) on SIGINT/SIGTERM.
///
/// # Errors
/// [`ReplayError`] if the file cannot be read or iceoryx2 setup fails.
pub fn replay(config: &DaemonConfig, options: &ReplayOptions) -> Result<u64, ReplayError> {
    let frames = read_raw_frames(&options.path)?;
    let node = create_node("skelfilt-replay")?;
    let raw = open_raw_service(&node, config)?;
    let publisher = raw.publisher_builder().create().map_err(|e| ServeError::Ipc {
        what: "create raw publisher".into(),
        detail: format!("{e:?}"),
    })?;
    let notifier = open_event_service(&node, config, &config.services.input)?
        .notifier_builder()
        .create()
        .map_err(|e| ServeError::Ipc {
            what: format!("create notifier on event service `{}`", config.services.input),
            detail: format!("{e:?}"),
        })?;
    log::info!(
        "replaying {} frames from {} onto `{}`{}",
        frames.len(),
        options.path.display(),
        config.services.input,
        if options.fast { " (fast)" } else { "" }
    );
    let started = Instant::now();
    let first = frames.first().map_or(0, |f| f.log_time);
    let mut sent = 0;
    for f in &frames {
        if !options.fast {
            let due = Duration::from_nanos(f.log_time.saturating_sub(first));
            if let Some(rest) = due.checked_sub(started.elapsed())
                && !rest.is_zero()
                && node.wait(rest).is_err()
            {
                break;
            }
        }
        publisher.send_copy(f.frame).map_err(|e| ServeError::Ipc {
            what: "publish raw frame".into(),
            detail: format!("{e:?}"),
        })?;
        sent += 1;
        // Without listeners (no daemon yet) there is nothing to wake; a failed notification only costs the
        // listeners their fallback cycle.
        if let Err(e) = notifier.notify() {
            log::debug!("cannot notify `{}` listeners: {e:?}", config.services.input);
        }
    }
    log::info!(
        "replayed {sent} frames in {:.3} s",
        started.elapsed().as_secs_f64()
    );
    Ok(sent)
}
