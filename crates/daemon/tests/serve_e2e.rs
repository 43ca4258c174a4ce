//! End-to-end tests of `skelfilt serve` as a real process: frames in from this test process over iceoryx2,
//! refined frames out, compared bit for bit with the same pipeline run in-process.
//!
//! Each test uses its own service-name prefix, so tests run in parallel without seeing each other.

use std::io::Write as _;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use skelfilt_daemon::serve::{
    DaemonConfig, PubSub, create_node, open_event_service, open_raw_service, open_refined_service,
    pipeline_factory,
};
use skelfilt_daemon::stats::read_stats;
use skelfilt_daemon::streams::{FrameRefiner, MIN_CONFIDENCE, RefinerFactory, Reject};
use skelfilt_daemon::wire::{MAX_POINTS, RawFrame, RefinedFrame, StatsFrame};

const WAIT: Duration = Duration::from_secs(5);

fn prefix(test: &str) -> String {
    format!("skelfilt_test_{}_{test}/", std::process::id())
}

/// A running `skelfilt serve`, killed on drop.
struct Daemon {
    child: Child,
    config: DaemonConfig,
}

impl Daemon {
    fn spawn(prefix: &str, config_toml: Option<&str>) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_skelfilt"));
        cmd.args(["serve", "--service-prefix", prefix])
            .env("SKELFILT_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        let mut config = DaemonConfig::default();
        if let Some(text) = config_toml {
            let path = std::env::temp_dir().join(format!("{}daemon.toml", prefix.replace('/', "_")));
            std::fs::File::create(&path)
                .and_then(|mut f| f.write_all(text.as_bytes()))
                .expect("write temp config");
            config = DaemonConfig::load(&path).expect("test config parses");
            cmd.arg("--config").arg(&path);
        }
        let config = config.with_prefix(prefix);
        let child = cmd.spawn().expect("spawn skelfilt serve");
        let daemon = Self { child, config };
        daemon.wait_ready();
        daemon
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for a stats report from this process: its services are up.
    fn wait_ready(&self) {
        let deadline = Instant::now() + WAIT;
        while Instant::now() < deadline {
            if let Ok(s) = read_stats(&self.config, Duration::from_millis(200))
                && s.pid == self.pid()
            {
                return;
            }
        }
        panic!(
            "skelfilt serve (pid {}) did not report within {WAIT:?}",
            self.pid()
        );
    }

    /// The first stats report showing at least `frames_in` frames received.
    fn stats_after(&self, frames_in: u64) -> StatsFrame {
        let deadline = Instant::now() + WAIT;
        let mut last = None;
        while Instant::now() < deadline {
            if let Ok(s) = read_stats(&self.config, Duration::from_millis(600))
                && s.pid == self.pid()
            {
                if s.frames_in >= frames_in {
                    return s;
                }
                last = Some(s.frames_in);
            }
        }
        panic!("daemon reported {last:?} frames in, expected {frames_in}");
    }

    fn terminate(mut self) -> std::process::ExitStatus {
        let status = Command::new("kill")
            .args(["-TERM", &self.pid().to_string()])
            .status()
            .expect("run kill");
        assert!(status.success());
        let deadline = Instant::now() + WAIT;
        loop {
            if let Some(status) = self.child.try_wait().expect("wait daemon") {
                return status;
            }
            assert!(Instant::now() < deadline, "daemon ignored SIGTERM");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Daemon {
    /// `kill -9`: the daemon gets no chance to clean up.
    fn kill9(mut self) {
        self.child.kill().expect("SIGKILL");
        self.child.wait().expect("reap");
    }
}

impl Drop for Daemon {
    /// SIGTERM (so a passing test leaves no shared memory behind), SIGKILL if it does not exit in 2 s.
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = Command::new("kill")
                .args(["-TERM", &self.pid().to_string()])
                .status();
            let deadline = Instant::now() + Duration::from_secs(2);
            while matches!(self.child.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The test's side: a node, a raw publisher and a refined subscriber on the daemon's services.
struct Client {
    node: Node<ipc::Service>,
    raw: PubSub<RawFrame>,
    refined: PubSub<RefinedFrame>,
}

impl Client {
    fn new(config: &DaemonConfig) -> Self {
        let node = create_node("skelfilt-test").expect("node");
        let raw = open_raw_service(&node, config).expect("raw service");
        let refined = open_refined_service(&node, config).expect("refined service");
        Self { node, raw, refined }
    }

    fn publisher(&self) -> Publisher<ipc::Service, RawFrame, ()> {
        self.raw.publisher_builder().create().expect("publisher")
    }

    /// A notifier on the raw event service: wakes the daemon at once (without it the daemon finds the
    /// frames at the end of its fallback cycle).
    fn notifier(&self, config: &DaemonConfig) -> Notifier<ipc::Service> {
        open_event_service(&self.node, config, &config.services.input)
            .expect("raw event service")
            .notifier_builder()
            .create()
            .expect("notifier")
    }

    fn subscriber(&self, buffer: usize) -> Subscriber<ipc::Service, RefinedFrame, ()> {
        self.refined
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .expect("subscriber")
    }

    /// Receives until `n` frames arrived (or the deadline passes).
    fn collect(&self, sub: &Subscriber<ipc::Service, RefinedFrame, ()>, n: usize) -> Vec<RefinedFrame> {
        let mut out = Vec::with_capacity(n);
        let deadline = Instant::now() + WAIT;
        while out.len() < n && Instant::now() < deadline {
            while let Some(s) = sub.receive().expect("receive") {
                out.push(*s.payload());
            }
            let _ = self.node.wait(Duration::from_micros(200));
        }
        out
    }
}

/// A deterministic frame: a smooth trajectory plus hash noise, some points missing, some with confidence.
fn frame(stream: u32, points: u32, k: u64) -> RawFrame {
    let mut f = RawFrame {
        stream_id: stream,
        point_count: points,
        seq: k,
        t_ns: 1_000_000_000 + i64::try_from(k).expect("small") * 33_333_333,
        ..RawFrame::default()
    };
    for j in 0..points as usize {
        let phase = k as f32 * 0.05 + j as f32 * 0.3 + stream as f32;
        #[expect(clippy::cast_possible_truncation, reason = "hash mixing wraps on purpose")]
        let h = ((k as u32).wrapping_mul(2_654_435_761) ^ (j as u32).wrapping_mul(40_503) ^ stream) % 1000;
        let noise = (h as f32 / 1000.0 - 0.5) * 0.01;
        f.xyz[3 * j] = phase.sin() + noise;
        f.xyz[3 * j + 1] = 1.0 + 0.1 * phase.cos() - noise;
        f.xyz[3 * j + 2] = j as f32 * 0.05 + noise * 0.5;
        if (k + j as u64) % 17 == 5 {
            f.xyz[3 * j..3 * j + 3].fill(f32::NAN);
        }
        if j % 3 == 0 {
            f.confidence[j] = 0.5 + 0.5 * (h as f32 / 1000.0);
        }
    }
    f
}

/// What the daemon must output for `frames` (all valid) of one stream, computed in-process.
fn offline(config: &DaemonConfig, frames: &[RawFrame]) -> Vec<(Vec<u32>, Vec<u8>)> {
    let factory = pipeline_factory(config).expect("factory");
    let points = frames[0].point_count as usize;
    let mut refiner = factory.build(points).expect("refiner");
    frames
        .iter()
        .map(|f| {
            let xyz: Vec<f64> = f.coords().iter().map(|&v| f64::from(v)).collect();
            let conf_given = f.confidence[..points].iter().any(|c| !c.is_nan());
            let conf: Vec<f64> = f.confidence[..points]
                .iter()
                .map(|&c| {
                    if c.is_nan() {
                        1.0
                    } else {
                        f64::from(c).max(MIN_CONFIDENCE)
                    }
                })
                .collect();
            let (v, flags) = refiner.refine(f.t_ns, &xyz, conf_given.then_some(conf.as_slice()));
            #[expect(clippy::cast_possible_truncation, reason = "the wire carries f32")]
            let bits = v.iter().map(|&x| (x as f32).to_bits()).collect();
            let prov = flags
                .chunks_exact(3)
                .map(|a| a.iter().map(|p| p.code()).max().expect("3 flags"))
                .collect();
            (bits, prov)
        })
        .collect()
}

fn assert_matches_offline(config: &DaemonConfig, sent: &[RawFrame], got: &[RefinedFrame]) {
    assert_eq!(got.len(), sent.len(), "frames in = frames out");
    let expected = offline(config, sent);
    for ((s, g), (bits, prov)) in sent.iter().zip(got).zip(&expected) {
        assert_eq!((g.stream_id, g.seq, g.t_ns), (s.stream_id, s.seq, s.t_ns));
        let got_bits: Vec<u32> = g.coords().iter().map(|v| v.to_bits()).collect();
        assert_eq!(
            &got_bits, bits,
            "stream {} seq {}: refined values differ from offline",
            s.stream_id, s.seq
        );
        assert_eq!(&g.provenance[..s.point_count as usize], prov.as_slice());
        assert!(g.provenance[s.point_count as usize..].iter().all(|&p| p == 5));
        assert!(g.processing_ns > 0);
    }
}

fn by_stream(got: &[RefinedFrame], stream: u32) -> Vec<RefinedFrame> {
    got.iter().filter(|f| f.stream_id == stream).copied().collect()
}

#[test]
fn refined_frames_equal_offline_refinement_bit_for_bit() {
    let p = prefix("bitexact");
    let daemon = Daemon::spawn(&p, None);
    let client = Client::new(&daemon.config);
    let sub = client.subscriber(256);
    let publisher = client.publisher();
    // This publisher notifies the daemon (event-driven path); the other tests' publishers do not
    // (fallback-cycle path), like a plain iceoryx2 or Python publisher.
    let notifier = client.notifier(&daemon.config);
    let a: Vec<_> = (0..150).map(|k| frame(1, 17, k)).collect();
    let b: Vec<_> = (0..150).map(|k| frame(2, 33, k)).collect();
    let mut got = Vec::new();
    for (k, (fa, fb)) in a.iter().zip(&b).enumerate() {
        publisher.send_copy(*fa).expect("send");
        publisher.send_copy(*fb).expect("send");
        notifier.notify().expect("notify");
        if k % 50 == 49 {
            // Read in rounds of 100 frames: the subscriber buffer holds 256.
            got.extend(client.collect(&sub, 100));
        }
    }
    assert_matches_offline(&daemon.config, &a, &by_stream(&got, 1));
    assert_matches_offline(&daemon.config, &b, &by_stream(&got, 2));
    let daemon_seq: Vec<u64> = got.iter().map(|f| f.daemon_seq).collect();
    assert_eq!(daemon_seq, (0..300).collect::<Vec<_>>(), "no refined frame lost");
    let s = daemon.stats_after(300);
    assert_eq!((s.frames_in, s.frames_out, s.seq_gaps), (300, 300, 0));
    assert_eq!(s.streams().len(), 2);
    assert!(s.latency_count == 300 && s.latency_p50_ns > 0 && s.latency_p999_ns >= s.latency_p50_ns);
    let status = daemon.terminate();
    assert!(status.success(), "SIGTERM exits cleanly: {status:?}");
}

#[test]
fn a_busy_polling_daemon_refines_the_same_frames_and_stops_on_sigterm_while_spinning() {
    let p = prefix("spin");
    // Busy polling for 1 s (the most allowed) after each frame.
    let daemon = Daemon::spawn(
        &p,
        Some("[serve]\nspin_us = 1000000\nfallback_cycle_us = 1000000\n"),
    );
    assert_eq!(daemon.config.serve.spin_us, 1_000_000);
    let client = Client::new(&daemon.config);
    let sub = client.subscriber(256);
    let publisher = client.publisher();
    // No notifier: a spinning daemon finds the frames by polling, long before its 1 s fallback cycle.
    let a: Vec<_> = (0..120).map(|k| frame(7, 17, k)).collect();
    let b: Vec<_> = (0..120).map(|k| frame(8, 33, k)).collect();
    let mut got = Vec::new();
    for (k, (fa, fb)) in a.iter().zip(&b).enumerate() {
        publisher.send_copy(*fa).expect("send");
        publisher.send_copy(*fb).expect("send");
        if k % 40 == 39 {
            got.extend(client.collect(&sub, 80));
        }
    }
    assert_matches_offline(&daemon.config, &a, &by_stream(&got, 7));
    assert_matches_offline(&daemon.config, &b, &by_stream(&got, 8));
    let s = daemon.stats_after(240);
    assert_eq!((s.frames_in, s.frames_out, s.seq_gaps), (240, 240, 0));
    // One more frame, taken within a few milliseconds: the SIGTERM then arrives while the loop spins.
    publisher.send_copy(frame(7, 17, 120)).expect("send");
    assert_eq!(client.collect(&sub, 1).len(), 1);
    let status = daemon.terminate();
    assert!(
        status.success(),
        "SIGTERM ends a spinning loop cleanly: {status:?}"
    );
}

#[test]
fn sixteen_streams_at_once() {
    let p = prefix("sixteen");
    let daemon = Daemon::spawn(&p, None);
    let client = Client::new(&daemon.config);
    let sub = client.subscriber(256);
    let publisher = client.publisher();
    let notifier = client.notifier(&daemon.config);
    let streams: Vec<Vec<RawFrame>> = (0..16)
        .map(|s| (0..60).map(|k| frame(100 + s, 25, k)).collect())
        .collect();
    let mut got = Vec::new();
    for k in 0..60 {
        for s in &streams {
            publisher.send_copy(s[k]).expect("send");
        }
        notifier.notify().expect("notify");
        // 16 frames per round: well inside the 256-frame buffer as long as we keep reading.
        got.extend(client.collect(&sub, 16));
    }
    got.extend(client.collect(&sub, 16 * 60 - got.len()));
    for (s, sent) in streams.iter().enumerate() {
        let id = 100 + u32::try_from(s).expect("small");
        assert_matches_offline(&daemon.config, sent, &by_stream(&got, id));
    }
    let st = daemon.stats_after(960);
    assert_eq!(st.streams_active, 16);
    assert!(
        st.streams()
            .iter()
            .all(|s| s.frames_in == 60 && s.frames_out == 60)
    );
}

#[test]
fn every_kind_of_bad_frame_is_rejected_counted_and_harmless() {
    let p = prefix("bad");
    let daemon = Daemon::spawn(&p, Some("[serve]\nmax_streams = 2\ncoordinate_bound = 100.0\n"));
    let client = Client::new(&daemon.config);
    let sub = client.subscriber(256);
    let publisher = client.publisher();
    let good: Vec<_> = (0..40).map(|k| frame(7, 17, k)).collect();
    let mut bad = Vec::new();
    let mut sent_good = Vec::new();
    for (k, g) in good.iter().enumerate() {
        publisher.send_copy(*g).expect("send");
        sent_good.push(*g);
        let mut b = *g;
        match k {
            3 => b.point_count = 0,
            5 => b.point_count = u32::try_from(MAX_POINTS + 1).expect("small"),
            7 => b.point_count = 16,
            9 => b.seq -= 1,
            11 => {
                b.seq += 1;
                b.t_ns -= 1;
            }
            13 => {
                b.seq += 1;
                b.t_ns += 1;
                b.xyz[4] = f32::INFINITY;
            }
            15 => {
                b.seq += 1;
                b.t_ns += 1;
                b.confidence[2] = 2.0;
            }
            17 => {
                b.seq += 1;
                b.t_ns += 1;
                b.xyz[0] = 1.0e7;
            }
            _ => continue,
        }
        publisher.send_copy(b).expect("send");
        bad.push(b);
    }
    // Two more streams: the second is over max_streams = 2.
    publisher.send_copy(frame(8, 5, 0)).expect("send");
    publisher.send_copy(frame(9, 5, 0)).expect("send");
    let got = client.collect(&sub, 41);
    assert_matches_offline(&daemon.config, &sent_good, &by_stream(&got, 7));
    assert_eq!(by_stream(&got, 8).len(), 1);
    assert!(by_stream(&got, 9).is_empty());
    let s = daemon.stats_after(40 + 8 + 2);
    let st = s
        .streams()
        .iter()
        .find(|s| s.stream_id == 7)
        .expect("stream 7 in stats");
    let r = |k: Reject| st.rejected[k as usize];
    assert_eq!(r(Reject::PointCount), 2, "0 and 129 points");
    assert_eq!(r(Reject::LayoutChange), 1);
    assert_eq!(r(Reject::NotIncreasing), 2, "backward seq, backward time");
    assert_eq!(r(Reject::NonFinite), 2, "Inf coordinate, confidence 2");
    assert_eq!(r(Reject::OutOfBounds), 1);
    assert_eq!((st.frames_in, st.frames_out, st.seq_gaps), (48, 40, 0));
    assert_eq!(s.rejected_stream_limit, 1);
    assert_eq!(s.rejected.iter().sum::<u64>(), 8);
    // The daemon is still healthy: `skelfilt stats --json` reads the same counters.
    let out = Command::new(env!("CARGO_BIN_EXE_skelfilt"))
        .args(["stats", "--json", "--service-prefix", &p])
        .output()
        .expect("run skelfilt stats");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stats JSON");
    assert_eq!(json["frames_out"], 41);
    assert_eq!(json["rejected"]["layout_change"], 1);
    assert_eq!(json["rejected_stream_limit"], 1);
}

#[test]
fn publisher_dropped_and_daemon_killed_then_restarted() {
    let p = prefix("restart");
    let daemon = Daemon::spawn(&p, None);
    let client = Client::new(&daemon.config);
    let sub = client.subscriber(256);
    let all: Vec<_> = (0..120).map(|k| frame(3, 17, k)).collect();
    let mut got = Vec::new();
    {
        let first = client.publisher();
        first.send_copy(all[0]).expect("send");
        // Once one frame came through, the daemon is connected to this publisher ...
        got.extend(client.collect(&sub, 1));
        for f in &all[1..40] {
            first.send_copy(*f).expect("send");
        }
    } // ... so frames still in flight when it goes away mid-stream are delivered all the same.
    let second = client.publisher();
    for f in &all[40..80] {
        second.send_copy(*f).expect("send");
    }
    got.extend(client.collect(&sub, 79));
    assert_matches_offline(&daemon.config, &all[..80], &got);

    // kill -9: no cleanup by the daemon; the next one removes its stale resources.
    let old_pid = daemon.pid();
    daemon.kill9();
    let daemon = Daemon::spawn(&p, None);
    assert_ne!(daemon.pid(), old_pid);
    for f in &all[80..] {
        second.send_copy(*f).expect("send after restart");
    }
    let got = client.collect(&sub, 40);
    // A fresh daemon starts a fresh state for the stream: equal to refining the rest from scratch.
    assert_matches_offline(&daemon.config, &all[80..], &got);
    assert_eq!(got[0].daemon_seq, 0);
    let s = daemon.stats_after(40);
    assert_eq!((s.frames_in, s.frames_out), (40, 40));
}

#[test]
fn slow_subscriber_loses_oldest_frames_and_sees_the_gap() {
    let p = prefix("slow");
    let daemon = Daemon::spawn(&p, None);
    let client = Client::new(&daemon.config);
    let slow = client.subscriber(4);
    let fast = client.subscriber(256);
    let publisher = client.publisher();
    let sent: Vec<_> = (0..50).map(|k| frame(4, 17, k)).collect();
    for f in &sent {
        publisher.send_copy(*f).expect("send");
    }
    let all = client.collect(&fast, 50);
    assert_matches_offline(&daemon.config, &sent, &all);
    let kept = client.collect(&slow, 4);
    let seqs: Vec<u64> = kept.iter().map(|f| f.seq).collect();
    assert_eq!(
        seqs,
        vec![46, 47, 48, 49],
        "safe overflow keeps the newest frames"
    );
    assert_eq!(kept[0].daemon_seq, 46, "the gap is visible in daemon_seq");
    let s = daemon.stats_after(50);
    assert_eq!(s.publish_errors, 0, "a slow subscriber never blocks the daemon");
}

/// `config` with `serve.poll_interval_us` set (the fallback cycle of `skelfilt record`).
fn with_record_cycle(config: &DaemonConfig, poll_interval_us: u64) -> DaemonConfig {
    let mut c = config.clone();
    c.serve.poll_interval_us = poll_interval_us;
    c
}

/// Runs `skelfilt_daemon::record::record` in a thread until `max_messages`; returns once its refined
/// subscriber and its listener on the output event service are connected (it has no other ones).
fn start_recording(
    client: &Client,
    config: &DaemonConfig,
    path: &std::path::Path,
    max_messages: u64,
) -> std::thread::JoinHandle<skelfilt_daemon::record::RecordSummary> {
    let options = skelfilt_daemon::record::RecordOptions {
        path: path.to_owned(),
        duration: Some(Duration::from_secs(30)),
        max_messages: Some(max_messages),
    };
    let thread_config = config.clone();
    let handle = std::thread::spawn(move || {
        skelfilt_daemon::record::record(&thread_config, &options).expect("record")
    });
    let event = open_event_service(&client.node, config, &config.services.output).expect("event service");
    let deadline = Instant::now() + WAIT;
    while client.refined.dynamic_config().number_of_subscribers() < 1
        || event.dynamic_config().number_of_listeners() < 1
    {
        assert!(Instant::now() < deadline, "the recorder did not connect");
        std::thread::sleep(Duration::from_millis(5));
    }
    handle
}

/// The bytes of `frames` (`RawFrame` equality is false for `NaN` coordinates).
fn encoded(frames: &[RawFrame]) -> Vec<u8> {
    let mut out = Vec::new();
    for f in frames {
        f.encode(&mut out);
    }
    out
}

/// The frames of an MCAP recording: (raw, refined), in file order.
fn recorded(path: &std::path::Path) -> (Vec<RawFrame>, Vec<RefinedFrame>) {
    let bytes = std::fs::read(path).expect("read the recording");
    let (mut raw, mut refined) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&bytes).expect("valid MCAP") {
        let m = m.expect("message");
        match m.channel.schema.as_ref().map(|s| s.name.as_str()) {
            Some("SkelfiltRawFrameV1") => raw.push(RawFrame::decode(&m.data).expect("raw frame")),
            Some("SkelfiltRefinedFrameV1") => {
                refined.push(RefinedFrame::decode(&m.data).expect("refined frame"));
            }
            other => panic!("unexpected channel schema {other:?}"),
        }
    }
    (raw, refined)
}

#[test]
fn record_wakes_on_notifications_and_records_every_frame_of_a_serve_session() {
    let p = prefix("record_events");
    let daemon = Daemon::spawn(&p, None);
    let client = Client::new(&daemon.config);
    // A 1 s fallback cycle: the recording below ends in well under a second per frame only because the
    // recorder wakes on the notifications of the publisher (raw) and the daemon (refined).
    let config = with_record_cycle(&daemon.config, 1_000_000);
    let path = std::env::temp_dir().join(format!("{}rec.mcap", p.replace('/', "_")));
    let n = 60;
    let recording = start_recording(&client, &config, &path, 2 * n);
    let publisher = client.publisher();
    let notifier = client.notifier(&daemon.config);
    let sent: Vec<_> = (0..n).map(|k| frame(6, 17, k)).collect();
    for f in &sent {
        publisher.send_copy(*f).expect("send");
        notifier.notify().expect("notify");
        std::thread::sleep(Duration::from_millis(2));
    }
    let summary = recording.join().expect("the recorder thread");
    assert_eq!((summary.raw, summary.refined), (n, n), "every frame recorded");
    // Frames 2 ms apart, each notified by the publisher and then by the daemon: the recorder wakes for
    // (nearly) each of them, not once a second for all of them (a few may share a wake-up on a busy host).
    assert!(
        summary.wakeups_notified >= n / 4 && summary.wakeups_timeout <= 2,
        "{summary:?}"
    );
    let (raw, refined) = recorded(&path);
    assert_eq!(
        encoded(&raw),
        encoded(&sent),
        "raw frames recorded bit for bit, in order"
    );
    assert_matches_offline(&daemon.config, &sent, &refined);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn record_polls_for_publishers_that_do_not_notify() {
    // No daemon and a publisher that does not notify: only the fallback cycle wakes the recorder.
    let p = prefix("record_poll");
    let config = DaemonConfig::default().with_prefix(&p);
    let client = Client::new(&config);
    let config = with_record_cycle(&config, 1000);
    let path = std::env::temp_dir().join(format!("{}rec.mcap", p.replace('/', "_")));
    let n = 40;
    let recording = start_recording(&client, &config, &path, n);
    let publisher = client.publisher();
    let sent: Vec<_> = (0..n).map(|k| frame(2, 5, k)).collect();
    for f in &sent {
        publisher.send_copy(*f).expect("send");
        std::thread::sleep(Duration::from_millis(1));
    }
    let summary = recording.join().expect("the recorder thread");
    assert_eq!((summary.raw, summary.refined), (n, 0));
    assert_eq!(summary.wakeups_notified, 0, "{summary:?}");
    assert!(summary.wakeups_timeout > 0, "{summary:?}");
    assert_eq!(encoded(&recorded(&path).0), encoded(&sent));
    let _ = std::fs::remove_file(&path);
}
