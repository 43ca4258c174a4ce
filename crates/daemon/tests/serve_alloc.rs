//! The daemon's hot path does not allocate: once a stream's layout is fixed, checking, refining and
//! rejecting frames uses only the buffers made on its first frame (counted with a counting allocator).
//!
//! A whole turn of the serve loop (receive, refine, publish, notify, wait on the input event) adds exactly
//! one allocation per published refined frame, and it is iceoryx2's: in 0.10 every loaned sample gets an
//! `Rc` of shared chunk state (`ChunkMutSharedState::new`, 48 bytes on x86-64), freed when the sample is
//! sent. The test pins that down: allocations during the daemon's turns equal the refined frames it
//! published, and the bytes live afterwards equal the bytes live before (no growth).

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use skelfilt_testkit::{allocations, live_bytes};
use std::time::Instant;

use skelfilt_daemon::serve::{
    DaemonConfig, Server, Step, create_node, open_event_service, open_raw_service, open_refined_service,
    pipeline_factory,
};
use skelfilt_daemon::streams::{PipelineFactory, StreamTable};
use skelfilt_daemon::wire::{RawFrame, RefinedFrame};

#[global_allocator]
static GLOBAL: skelfilt_testkit::CountingAllocator = skelfilt_testkit::CountingAllocator;

fn frame(stream: u32, k: u64) -> RawFrame {
    let mut f = RawFrame {
        stream_id: stream,
        point_count: 25,
        seq: k,
        t_ns: i64::try_from(k).expect("small") * 10_000_000,
        ..RawFrame::default()
    };
    for j in 0..25 {
        f.xyz[3 * j] = (k as f32 * 0.02 + j as f32).sin();
        f.xyz[3 * j + 1] = 1.0;
        f.xyz[3 * j + 2] = if k % 7 == 3 { f32::NAN } else { 0.1 * j as f32 };
        f.confidence[j] = 0.8;
    }
    f
}

/// A daemon loop (`kalman` preset, no stats report during a test) with the `[serve]` keys `extra`, on
/// services prefixed by `tag` and this process's id.
fn serve_loop(extra: &str, tag: &str) -> (DaemonConfig, Server<PipelineFactory>) {
    let text = format!("[serve]\npreset = \"kalman\"\nstats_interval_ms = 3600000\n{extra}");
    let config = DaemonConfig::parse(&text, std::path::Path::new("test"))
        .expect("config")
        .with_prefix(&format!("skelfilt_{tag}_{}/", std::process::id()));
    let server = Server::new(&config, pipeline_factory(&config).expect("factory")).expect("server");
    (config, server)
}

/// A client node named `name` with a raw-frame publisher and a notifier of the raw event service.
fn raw_client(
    config: &DaemonConfig,
    name: &str,
) -> (
    Node<ipc::Service>,
    Publisher<ipc::Service, RawFrame, ()>,
    Notifier<ipc::Service>,
) {
    let node = create_node(name).expect("node");
    let publisher = open_raw_service(&node, config)
        .expect("raw")
        .publisher_builder()
        .create()
        .expect("publisher");
    let notifier = open_event_service(&node, config, &config.services.input)
        .expect("raw event")
        .notifier_builder()
        .create()
        .expect("notifier");
    (node, publisher, notifier)
}

#[test]
fn processing_frames_of_known_streams_does_not_allocate() {
    let config = DaemonConfig::default();
    let mut table = StreamTable::new(
        pipeline_factory(&config).expect("factory"),
        config.stream_limits(),
    );
    let mut out = RefinedFrame::default();
    let now = Instant::now();
    for s in 0..4 {
        table.process(&frame(s, 0), now, &mut out).expect("first frame");
    }
    let before = allocations();
    assert!(
        before > 0,
        "the counting allocator is in use (building the streams allocated)"
    );
    for k in 1..200 {
        for s in 0..4 {
            table.process(&frame(s, k), now, &mut out).expect("good frame");
        }
        let mut bad = frame(0, k);
        bad.xyz[0] = f32::INFINITY;
        assert!(table.process(&bad, now, &mut out).is_err());
    }
    let after = allocations();
    assert_eq!(after - before, 0, "hot path allocated {} times", after - before);
    assert_eq!(table.totals().frames_out, 4 * 200);
    assert_eq!(table.totals().rejected.iter().sum::<u64>(), 199);
}

#[test]
fn a_fixed_lag_pipeline_does_not_allocate_either() {
    let config = DaemonConfig::default();
    let factory = PipelineFactory::new(
        skelfilt::pipeline::Pipeline::preset("imm_smoother").expect("preset"),
        30.0,
        skelfilt::Units::M,
        Vec::new(),
    )
    .expect("online");
    let mut table = StreamTable::new(factory, config.stream_limits());
    let mut out = RefinedFrame::default();
    let now = Instant::now();
    for s in 0..2 {
        assert!(!table.process(&frame(s, 0), now, &mut out).expect("first frame"));
    }
    let before = allocations();
    for k in 1..100 {
        for s in 0..2 {
            let ready = table.process(&frame(s, k), now, &mut out).expect("good frame");
            assert_eq!(ready, k >= 10);
        }
    }
    let after = allocations();
    assert_eq!(after - before, 0, "hot path allocated {} times", after - before);
    assert_eq!(table.totals().frames_out, 2 * 90);
}

#[test]
fn a_turn_of_the_serve_loop_allocates_only_iceoryx2s_sample_state() {
    let (config, mut server) = serve_loop("fallback_cycle_us = 1000000\n", "alloc");

    let (node, publisher, notifier) = raw_client(&config, "skelfilt-alloc-client");
    let subscriber = open_refined_service(&node, &config)
        .expect("refined")
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .expect("subscriber");
    let listener = open_event_service(&node, &config, &config.services.output)
        .expect("refined event")
        .listener_builder()
        .create()
        .expect("listener");

    // One round: four streams publish, notify once, the daemon takes one turn (woken by the
    // notification, so it does not sleep the 1 s fallback cycle), the client reads the refined frames.
    // Returns (frames the daemon received, notifications the client got, refined frames the client read,
    // allocations during the daemon's turn).
    let mut round = |k: u64| -> (usize, u64, u64, u64) {
        for s in 0..4 {
            publisher.send_copy(frame(s, k)).expect("send");
        }
        notifier.notify().expect("notify");
        let before = allocations();
        let Step::Running(received) = server.run_once() else {
            panic!("no signal was sent, the loop must keep running");
        };
        let allocations = allocations() - before;
        let notifications = listener.try_wait(|_| {}).expect("listener");
        let mut refined = 0;
        while let Some(sample) = subscriber.receive().expect("receive") {
            assert_eq!(sample.payload().seq, k);
            refined += 1;
        }
        (received, notifications, refined, allocations)
    };
    for k in 0..5 {
        let (received, notifications, refined, _) = round(k);
        assert_eq!(
            (received, notifications, refined),
            (4, 1, 4),
            "warm-up round {k}: streams built, ports connected"
        );
    }
    let live_before = live_bytes();
    let mut allocations = 0;
    for k in 5..300 {
        let (received, notifications, refined, a) = round(k);
        assert_eq!((received, notifications, refined), (4, 1, 4), "round {k}");
        allocations += a;
    }
    let live_after = live_bytes();
    assert_eq!(
        allocations,
        295 * 4,
        "the daemon's turns allocated {allocations} times for {} refined frames: only iceoryx2's \
         one Rc per loaned sample is expected",
        295 * 4
    );
    assert_eq!(
        live_after,
        live_before,
        "memory grew by {} bytes",
        live_after - live_before
    );
    let summary = server.summary();
    assert_eq!(
        (summary.frames_in, summary.frames_out, summary.rejected),
        (1200, 1200, 0)
    );
    assert_eq!(
        summary.wakeups_notified, 300,
        "every turn was woken by the notification"
    );
    assert_eq!(summary.wakeups_timeout, 0);
}

#[test]
fn within_spin_us_of_a_frame_a_turn_polls_again_without_sleeping_or_allocating() {
    // A 1 s fallback cycle: a turn that slept without a notification would count a timeout (and take 1 s).
    let (config, mut server) = serve_loop("fallback_cycle_us = 1000000\nspin_us = 1000000\n", "spin");
    assert_eq!(config.serve.spin_us, 1_000_000);
    let (_node, publisher, notifier) = raw_client(&config, "skelfilt-spin-client");

    // Before any frame the daemon sleeps as usual: woken by the notification of the first frames.
    for s in 0..4 {
        publisher.send_copy(frame(s, 0)).expect("send");
    }
    notifier.notify().expect("notify");
    assert!(matches!(server.run_once(), Step::Running(4)));
    let first = server.summary();
    assert_eq!(
        (first.spin_turns, first.wakeups_timeout),
        (1, 0),
        "the turn that received spun"
    );

    let mut spin_allocations = 0;
    let mut received = 0;
    for k in 1..=200 {
        if k % 10 == 0 {
            for s in 0..4 {
                publisher.send_copy(frame(s, k / 10)).expect("send");
            }
            notifier.notify().expect("notify");
        }
        let before = allocations();
        let Step::Running(n) = server.run_once() else {
            panic!("no signal was sent");
        };
        spin_allocations += allocations() - before;
        received += n;
    }
    let refined = server.summary().frames_out - first.frames_out;
    let summary = server.summary();
    assert_eq!(received, 80, "every frame sent while spinning was received");
    assert_eq!(
        summary.spin_turns - first.spin_turns,
        200,
        "every turn within 1 s of a frame polled again at once"
    );
    assert_eq!(
        (summary.wakeups_timeout, summary.wakeups_notified),
        (0, first.wakeups_notified),
        "no turn slept"
    );
    assert_eq!(
        spin_allocations, refined,
        "spinning turns allocate nothing beyond iceoryx2's one Rc per refined frame"
    );

    let (_, mut lazy) = serve_loop("fallback_cycle_us = 1000\n", "nospin");
    for _ in 0..3 {
        assert!(matches!(lazy.run_once(), Step::Running(0)));
    }
    let idle = lazy.summary();
    assert_eq!(
        (idle.spin_turns, idle.wakeups_timeout),
        (0, 3),
        "without spin_us each idle turn sleeps its cycle"
    );
}
