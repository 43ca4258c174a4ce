//! `skelfilt serve`: the shared-memory daemon.
//!
//! Subscribes to raw frames (service `skelfilt/raw`), refines each stream with its own [`FrameRefiner`]
//! state and publishes refined frames (`skelfilt/refined`) and periodic statistics (`skelfilt/stats`).
//!
//! * Event-driven: the daemon sleeps on an [`EventWaiter`] (an iceoryx2 listener) of the input *event*
//!   service (same name as the input service, see [`open_event_service`]) and wakes as soon as a publisher
//!   notifies it after sending.
//!   Publishers that do not notify (a plain iceoryx2 publisher, the Python ctypes example) are still served:
//!   the wait is bounded by `serve.fallback_cycle_us` (default 1 ms). After each burst of refined frames the
//!   daemon notifies the output event service, so subscribers can sleep on it the same way.
//! * Services are opened or created with the limits of [`ServeSettings`]: bounded subscriber buffers, and
//!   iceoryx2 safe overflow on the refined service, so a slow subscriber loses its oldest refined frames
//!   (visible to it as gaps in [`RefinedFrame::daemon_seq`]) and never slows the daemon.
//! * Resources left by a crashed peer (or a daemon killed with `kill -9`) are removed at start
//!   ([`Node::try_cleanup_dead_nodes`]).
//! * SIGINT and SIGTERM end the loop ([`termination_requested`], checked every turn; a signal also cuts
//!   the event wait short) and the daemon exits cleanly after a last stats report.
//!
//! [`FrameRefiner`]: crate::streams::FrameRefiner

pub mod cli;
pub mod config;
pub mod event;

use std::time::{Duration, Instant};

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use iceoryx2_bb_posix::signal::SignalHandler;

pub use config::{DaemonConfig, ServeSettings, Services};
pub use event::EventWaiter;

use crate::stats::{Latency, build_frame};
use crate::streams::{PipelineFactory, RefinerFactory, StreamTable};
use crate::wire::{RawFrame, RefinedFrame, StatsFrame};
use skelfilt::pipeline::Pipeline;

/// A publish-subscribe service of payload `T` on the IPC transport.
pub type PubSub<T> = PortFactory<ipc::Service, T, ()>;

/// Failure to set up or run the daemon (or a client of its services).
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// A service name is not a valid iceoryx2 service name.
    #[error("invalid service name `{name}`: {detail}")]
    ServiceName {
        /// The name.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
    /// The pipeline configuration cannot run in the daemon.
    #[error("pipeline {source_name}: {detail}")]
    Pipeline {
        /// The file or preset.
        source_name: String,
        /// What is wrong.
        detail: String,
    },
    /// An iceoryx2 call failed.
    #[error("iceoryx2 {what} failed: {detail}")]
    Ipc {
        /// What was being done (node, service `name`, publisher, ...).
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
}

fn ipc_err(what: impl Into<String>, e: &dyn core::fmt::Debug) -> ServeError {
    ServeError::Ipc {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

fn service_name(name: &str) -> Result<ServiceName, ServeError> {
    ServiceName::new(name).map_err(|e| ServeError::ServiceName {
        name: name.to_owned(),
        detail: format!("{e:?}"),
    })
}

/// Opens (or creates) the raw-frame service with the configured limits.
///
/// # Errors
/// [`ServeError`] if the name is invalid or the service exists with incompatible settings.
pub fn open_raw_service(
    node: &Node<ipc::Service>,
    config: &DaemonConfig,
) -> Result<PubSub<RawFrame>, ServeError> {
    let s = &config.serve;
    let name = &config.services.input;
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<RawFrame>()
        .max_publishers(s.max_publishers)
        .max_subscribers(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .subscriber_max_buffer_size(s.input_buffer)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| ipc_err(format!("open service `{name}`"), &e))
}

/// Opens (or creates) the refined-frame service with the configured limits.
///
/// # Errors
/// [`ServeError`] if the name is invalid or the service exists with incompatible settings.
pub fn open_refined_service(
    node: &Node<ipc::Service>,
    config: &DaemonConfig,
) -> Result<PubSub<RefinedFrame>, ServeError> {
    let s = &config.serve;
    let name = &config.services.output;
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<RefinedFrame>()
        .max_publishers(s.max_publishers)
        .max_subscribers(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .subscriber_max_buffer_size(s.output_buffer)
        .history_size(0)
        .enable_safe_overflow(s.output_safe_overflow)
        .open_or_create()
        .map_err(|e| ipc_err(format!("open service `{name}`"), &e))
}

/// Opens (or creates) the stats service; it keeps the latest report as history.
///
/// # Errors
/// [`ServeError`] if the name is invalid or the service exists with incompatible settings.
pub fn open_stats_service(
    node: &Node<ipc::Service>,
    config: &DaemonConfig,
) -> Result<PubSub<StatsFrame>, ServeError> {
    let s = &config.serve;
    let name = &config.services.stats;
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<StatsFrame>()
        .max_publishers(s.max_publishers)
        .max_subscribers(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .subscriber_max_buffer_size(4)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| ipc_err(format!("open service `{name}`"), &e))
}

/// Opens (or creates) the event service named `name` (the companion of the publish-subscribe service of
/// the same name) with the configured limits: `max_publishers` notifiers, `max_subscribers` listeners.
///
/// Publishers of raw frames notify the event service named like the input service after sending (once
/// per burst is enough); the daemon listens on it, and notifies the one named like the output service
/// after each burst of refined frames.
///
/// # Errors
/// [`ServeError`] if the name is invalid or the service exists with incompatible settings.
pub fn open_event_service(
    node: &Node<ipc::Service>,
    config: &DaemonConfig,
    name: &str,
) -> Result<EventFactory<ipc::Service>, ServeError> {
    let s = &config.serve;
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(s.max_publishers)
        .max_listeners(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .open_or_create()
        .map_err(|e| ipc_err(format!("open event service `{name}`"), &e))
}

/// `true` once SIGINT or SIGTERM has arrived, for a node that handles termination requests (the default):
/// what `node.wait(Duration::ZERO)` reports, without its `nanosleep`.
///
/// A zero `nanosleep` is not free on Linux: the kernel rounds the wake-up up by the thread's timer slack
/// (50 us by default), so each call put the loop to sleep for 55 us (measured on the development
/// machine), once per turn. The signal handler's flag is read (and cleared) instead.
pub fn termination_requested(node: &Node<ipc::Service>) -> bool {
    node.signal_handling_mode() == SignalHandlingMode::HandleTerminationRequests
        && SignalHandler::termination_requested()
}

/// Creates an IPC node named `name` after removing the resources of dead nodes (crashed peers, `kill -9`).
///
/// # Errors
/// [`ServeError::Ipc`] if the node cannot be created.
pub fn create_node(name: &str) -> Result<Node<ipc::Service>, ServeError> {
    let node_name = NodeName::new(name).map_err(|e| ipc_err(format!("node name `{name}`"), &e))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .create::<ipc::Service>()
        .map_err(|e| ipc_err("create node", &e))?;
    let cleanup = node.try_cleanup_dead_nodes();
    if cleanup.cleanups > 0 || cleanup.failed_cleanups > 0 {
        log::warn!(
            "removed stale resources of {} dead node(s); {} could not be removed",
            cleanup.cleanups,
            cleanup.failed_cleanups
        );
    }
    Ok(node)
}

/// The per-stream pipeline factory of `config`: its `pipeline` file, or else its `preset`.
///
/// # Errors
/// [`ServeError::Pipeline`] if the file cannot be read or parsed, the preset is unknown, or the pipeline is
/// offline-only.
pub fn pipeline_factory(config: &DaemonConfig) -> Result<PipelineFactory, ServeError> {
    let s = &config.serve;
    let (source_name, pipeline) = if let Some(path) = &s.pipeline {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ServeError::Pipeline {
            source_name: name.clone(),
            detail: e.to_string(),
        })?;
        let p = Pipeline::from_toml(&text).map_err(|e| ServeError::Pipeline {
            source_name: name.clone(),
            detail: e.to_string(),
        })?;
        (name, p)
    } else {
        let name = format!("preset `{}`", s.preset);
        let p = Pipeline::preset(&s.preset).map_err(|e| ServeError::Pipeline {
            source_name: name.clone(),
            detail: e.to_string(),
        })?;
        (name, p)
    };
    let factory = PipelineFactory::new(pipeline, s.rate_hz, s.units, s.point_names.clone()).map_err(|e| {
        ServeError::Pipeline {
            source_name: source_name.clone(),
            detail: e.to_string(),
        }
    })?;
    log::info!(
        "pipeline: {source_name}, nominal {} Hz, units {}",
        s.rate_hz,
        s.units.symbol()
    );
    Ok(factory)
}

/// What a finished [`serve`] run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServeSummary {
    /// Frames received.
    pub frames_in: u64,
    /// Refined frames published.
    pub frames_out: u64,
    /// Frames rejected (all reasons).
    pub rejected: u64,
    /// Wake-ups by an input notification.
    pub wakeups_notified: u64,
    /// Wake-ups at the end of a fallback cycle without a notification.
    pub wakeups_timeout: u64,
    /// Turns that polled again at once instead of sleeping, within `serve.spin_us` of the last frame.
    pub spin_turns: u64,
}

/// What one [`Server::run_once`] call did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Keep calling [`Server::run_once`]: this many frames were received in this step.
    Running(usize),
    /// SIGINT or SIGTERM arrived: stop.
    Stop,
}

/// The refined-frame side of the daemon loop.
struct Output {
    publisher: Publisher<ipc::Service, RefinedFrame, ()>,
    notifier: Notifier<ipc::Service>,
    frame: RefinedFrame,
    daemon_seq: u64,
    publish_errors: u64,
    latency: Latency,
}

impl Output {
    /// Refines one received frame and publishes the result; a rejected frame is only logged (the table
    /// counted it).
    fn refine<F: RefinerFactory>(&mut self, table: &mut StreamTable<F>, frame: &RawFrame) {
        let received = Instant::now();
        let elapsed_ns = || u64::try_from(received.elapsed().as_nanos()).unwrap_or(u64::MAX);
        match table.process(frame, received, &mut self.frame) {
            Ok(true) => {}
            // A fixed-lag pipeline's first frames: nothing to publish yet.
            Ok(false) => return,
            Err(reason) => {
                log::debug!(
                    "stream {}: frame {} rejected: {reason}",
                    frame.stream_id,
                    frame.seq
                );
                return;
            }
        }
        self.frame.daemon_seq = self.daemon_seq;
        self.frame.processing_ns = elapsed_ns();
        match self.publisher.send_copy(self.frame) {
            Ok(_) => self.daemon_seq += 1,
            Err(e) => {
                self.publish_errors += 1;
                log::warn!("stream {}: cannot publish refined frame: {e:?}", frame.stream_id);
            }
        }
        self.latency.record(elapsed_ns());
    }
}

/// The running daemon: its iceoryx2 ports, the stream table and the timers of expiry and stats.
///
/// [`serve`] is `Server::new` followed by [`Server::run`]; tests drive [`Server::run_once`] directly.
/// Once every stream's layout is fixed, a step that receives, refines, publishes and notifies does not
/// allocate (`tests/serve_alloc.rs`).
pub struct Server<F: RefinerFactory> {
    node: Node<ipc::Service>,
    subscriber: Subscriber<ipc::Service, RawFrame, ()>,
    waiter: EventWaiter,
    stats_publisher: Publisher<ipc::Service, StatsFrame, ()>,
    output: Output,
    table: StreamTable<F>,
    stats: Box<StatsFrame>,
    started: Instant,
    stats_every: Duration,
    expire_every: Duration,
    next_stats: Instant,
    next_expire: Instant,
    fallback_cycle: Duration,
    spin: Duration,
    last_input: Option<Instant>,
    spin_turns: u64,
    wakeups_notified: u64,
    wakeups_timeout: u64,
    wait_errors: u64,
}

impl<F: RefinerFactory> Server<F> {
    /// Creates the node (after dead-node cleanup), opens the services of `config` and their ports.
    ///
    /// # Errors
    /// [`ServeError`] if iceoryx2 setup fails.
    pub fn new(config: &DaemonConfig, factory: F) -> Result<Self, ServeError> {
        let node = create_node("skelfilt-serve")?;
        let raw = open_raw_service(&node, config)?;
        let refined = open_refined_service(&node, config)?;
        let stats_service = open_stats_service(&node, config)?;
        let refined_event = open_event_service(&node, config, &config.services.output)?;
        let subscriber = raw
            .subscriber_builder()
            .buffer_size(config.serve.input_buffer)
            .create()
            .map_err(|e| ipc_err("create raw subscriber", &e))?;
        let waiter = EventWaiter::open(&node, config, &config.services.input)?;
        let publisher = refined
            .publisher_builder()
            .create()
            .map_err(|e| ipc_err("create refined publisher", &e))?;
        let notifier = refined_event
            .notifier_builder()
            .create()
            .map_err(|e| ipc_err("create refined event notifier", &e))?;
        let stats_publisher = stats_service
            .publisher_builder()
            .create()
            .map_err(|e| ipc_err("create stats publisher", &e))?;
        log::info!(
            "serving `{}` -> `{}` (stats `{}`), waking on event service `{}` or every {} us, pid {}",
            config.services.input,
            config.services.output,
            config.services.stats,
            config.services.input,
            config.serve.fallback_cycle_us,
            std::process::id()
        );
        let started = Instant::now();
        let expire_every = Duration::from_millis(config.serve.stream_timeout_ms.clamp(1, 100));
        Ok(Self {
            node,
            subscriber,
            waiter,
            stats_publisher,
            output: Output {
                publisher,
                notifier,
                frame: RefinedFrame::default(),
                daemon_seq: 0,
                publish_errors: 0,
                latency: Latency::new(),
            },
            table: StreamTable::new(factory, config.stream_limits()),
            stats: Box::new(StatsFrame::default()),
            started,
            stats_every: Duration::from_millis(config.serve.stats_interval_ms),
            expire_every,
            next_stats: started,
            next_expire: started + expire_every,
            fallback_cycle: Duration::from_micros(config.serve.fallback_cycle_us.max(1)),
            spin: Duration::from_micros(config.serve.spin_us),
            last_input: None,
            spin_turns: 0,
            wakeups_notified: 0,
            wakeups_timeout: 0,
            wait_errors: 0,
        })
    }

    /// The stream table (counters and per-stream state).
    pub fn table(&self) -> &StreamTable<F> {
        &self.table
    }

    /// One turn of the loop: receive and refine every pending frame, publish the refined frames and notify
    /// the output event service, expire silent streams and publish stats when due, then sleep until an
    /// input notification, the next timer or the end of the fallback cycle, whichever comes first.
    ///
    /// Within `serve.spin_us` of the last received frame the turn does not sleep: it returns at once, so
    /// the next turn polls the input again (busy polling; see [`ServeSettings::spin_us`]).
    pub fn run_once(&mut self) -> Step {
        let received = self.drain();
        let now = Instant::now();
        if received > 0 {
            self.last_input = Some(now);
        }
        if now >= self.next_expire {
            let dropped = self.table.expire(now);
            if dropped > 0 {
                log::info!("dropped {dropped} silent stream(s)");
            }
            self.next_expire = now + self.expire_every;
        }
        if now >= self.next_stats {
            self.publish_stats();
            self.next_stats = now + self.stats_every;
        }
        if termination_requested(&self.node) {
            return Step::Stop;
        }
        if self
            .last_input
            .is_some_and(|t| now.saturating_duration_since(t) < self.spin)
        {
            if received > 0 {
                // Consume the notifications of the frames just drained (no sleep: a zero timeout only
                // looks), so a notifying publisher does not leave them to pile up while the loop spins.
                if let Err(e) = self.waiter.wait(Duration::ZERO) {
                    self.count_wait_error(&e);
                }
            }
            self.spin_turns += 1;
            core::hint::spin_loop();
            return Step::Running(received);
        }
        // Frames that arrived after the drain above left their notification pending in the listener, so
        // the wait below returns at once for them: no wake-up is lost.
        let timeout = self
            .fallback_cycle
            .min(self.next_stats.saturating_duration_since(now))
            .min(self.next_expire.saturating_duration_since(now));
        match self.waiter.wait(timeout) {
            Ok(0) => self.wakeups_timeout += 1,
            Ok(_) => self.wakeups_notified += 1,
            Err(e) => {
                // A failing wait (not a signal: that returns 0) falls back to sleeping one cycle.
                self.count_wait_error(&e);
                if self.node.wait(self.fallback_cycle).is_err() {
                    return Step::Stop;
                }
            }
        }
        Step::Running(received)
    }

    /// Counts a failed wait on the input event and logs it at the powers of two.
    fn count_wait_error(&mut self, e: &ServeError) {
        self.wait_errors += 1;
        if self.wait_errors.is_power_of_two() {
            log::warn!(
                "waiting on the input event failed ({} times): {e}",
                self.wait_errors
            );
        }
    }

    /// Runs [`Server::run_once`] until SIGINT or SIGTERM, then publishes a last stats report.
    pub fn run(mut self) -> ServeSummary {
        while let Step::Running(_) = self.run_once() {}
        self.publish_stats();
        let summary = self.summary();
        log::info!(
            "stopping: {} frames in, {} out, {} rejected, latency p50 {} ns p99 {} ns; woken {} times by \
             notifications, {} by the fallback cycle; {} turns spun",
            summary.frames_in,
            summary.frames_out,
            summary.rejected,
            self.output.latency.quantile(0.5),
            self.output.latency.quantile(0.99),
            summary.wakeups_notified,
            summary.wakeups_timeout,
            summary.spin_turns
        );
        summary
    }

    /// Counters so far.
    pub fn summary(&self) -> ServeSummary {
        let totals = self.table.totals();
        ServeSummary {
            frames_in: totals.frames_in,
            frames_out: totals.frames_out,
            rejected: totals.rejected.iter().sum::<u64>() + totals.rejected_stream_limit,
            wakeups_notified: self.wakeups_notified,
            wakeups_timeout: self.wakeups_timeout,
            spin_turns: self.spin_turns,
        }
    }

    /// Receives and refines every pending frame; notifies the output event service once if any refined
    /// frame was published. Returns the number of frames received.
    fn drain(&mut self) -> usize {
        let before = self.output.daemon_seq;
        let mut received = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    received += 1;
                    self.output.refine(&mut self.table, sample.payload());
                }
                Ok(None) => break,
                Err(e) => {
                    log::warn!("receive failed: {e:?}");
                    break;
                }
            }
        }
        if self.output.daemon_seq != before
            && let Err(e) = self.output.notifier.notify()
        {
            log::debug!("cannot notify `refined` listeners: {e:?}");
        }
        received
    }

    fn publish_stats(&mut self) {
        build_frame(
            self.started,
            self.table.totals(),
            self.table.stream_stats(),
            self.output.publish_errors,
            &self.output.latency,
            &mut self.stats,
        );
        if let Err(e) = self.stats_publisher.send_copy(*self.stats) {
            log::warn!("cannot publish stats: {e:?}");
        }
    }
}

/// Runs the daemon until SIGINT or SIGTERM.
///
/// # Errors
/// [`ServeError`] if iceoryx2 setup fails; once running, per-frame problems are counted, never fatal.
pub fn serve<F: RefinerFactory>(config: &DaemonConfig, factory: F) -> Result<ServeSummary, ServeError> {
    Ok(Server::new(config, factory)?.run())
}
