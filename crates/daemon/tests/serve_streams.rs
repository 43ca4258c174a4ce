//! The stream table in-process: silence expiry, fresh state after it, stream limit, rejected frames leaving
//! the state untouched, and a fixed-lag pipeline's output carrying the header of the frame it describes.

use std::time::{Duration, Instant};

use skelfilt_daemon::serve::{DaemonConfig, pipeline_factory};
use skelfilt_daemon::streams::{Reject, StreamLimits, StreamTable};
use skelfilt_daemon::wire::{RawFrame, RefinedFrame};

fn frame(stream: u32, k: u64) -> RawFrame {
    let mut f = RawFrame {
        stream_id: stream,
        point_count: 3,
        seq: k,
        t_ns: i64::try_from(k).expect("small") * 33_000_000,
        ..RawFrame::default()
    };
    for (i, v) in f.xyz.iter_mut().take(9).enumerate() {
        *v = (k as f32 * 0.1 + i as f32).sin();
    }
    f
}

fn table(max_streams: usize) -> StreamTable<skelfilt_daemon::streams::PipelineFactory> {
    let config = DaemonConfig::default();
    let limits = StreamLimits {
        max_streams,
        stream_timeout: Duration::from_millis(500),
        coordinate_bound: 10.0,
    };
    StreamTable::new(pipeline_factory(&config).expect("factory"), limits)
}

#[test]
fn silent_stream_is_dropped_and_restarts_fresh() {
    let mut t = table(4);
    let mut out = RefinedFrame::default();
    let t0 = Instant::now();
    let mut first_run = Vec::new();
    for k in 0..10 {
        t.process(&frame(1, k), t0, &mut out).expect("good");
        first_run.push(out);
    }
    assert_eq!(
        t.expire(t0 + Duration::from_millis(400)),
        0,
        "not silent long enough"
    );
    assert_eq!(t.len(), 1);
    assert_eq!(t.expire(t0 + Duration::from_millis(501)), 1);
    assert!(t.is_empty());
    // The same frames again (seq from 0): accepted, and refined exactly as the first time.
    let t1 = t0 + Duration::from_secs(1);
    for (k, first) in (0..10).zip(&first_run) {
        t.process(&frame(1, k), t1, &mut out)
            .expect("fresh stream accepts seq 0 again");
        let bits = |f: &RefinedFrame| f.coords().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&out), bits(first));
        assert_eq!(out.provenance, first.provenance);
    }
    assert_eq!(t.totals().streams_created, 2);
    assert_eq!(t.totals().streams_expired, 1);
}

#[test]
fn rejected_frames_leave_the_state_untouched() {
    let mut clean = table(4);
    let mut dirty = table(4);
    let (mut a, mut b) = (RefinedFrame::default(), RefinedFrame::default());
    let now = Instant::now();
    for k in 0..30 {
        clean.process(&frame(1, k), now, &mut a).expect("good");
        dirty.process(&frame(1, k), now, &mut b).expect("good");
        let mut bad = frame(1, k + 1);
        bad.xyz[3] = 11.0; // over the bound of 10
        assert_eq!(dirty.process(&bad, now, &mut b), Err(Reject::OutOfBounds));
        assert_eq!(
            dirty.process(&frame(1, k), now, &mut b),
            Err(Reject::NotIncreasing)
        );
        let st = dirty.stream_stats().next().expect("one stream");
        assert_eq!(st.last_seq, k, "a rejected frame does not advance the stream");
    }
    let (mut a2, mut b2) = (RefinedFrame::default(), RefinedFrame::default());
    clean.process(&frame(1, 30), now, &mut a2).expect("good");
    dirty.process(&frame(1, 30), now, &mut b2).expect("good");
    let bits = |f: &RefinedFrame| f.coords().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a2), bits(&b2), "60 rejected frames changed nothing");
    let st = dirty.stream_stats().next().expect("one stream");
    assert_eq!(st.rejected[Reject::OutOfBounds as usize], 30);
    assert_eq!(st.rejected[Reject::NotIncreasing as usize], 30);
    assert_eq!((st.frames_in, st.frames_out), (91, 31));
}

#[test]
fn stream_limit_rejects_new_ids_but_serves_known_ones() {
    let mut t = table(2);
    let mut out = RefinedFrame::default();
    let now = Instant::now();
    t.process(&frame(1, 0), now, &mut out).expect("first stream");
    t.process(&frame(2, 0), now, &mut out).expect("second stream");
    assert_eq!(t.process(&frame(3, 0), now, &mut out), Err(Reject::StreamLimit));
    t.process(&frame(1, 1), now, &mut out)
        .expect("known stream still served");
    assert_eq!(t.totals().rejected_stream_limit, 1);
    assert_eq!(t.len(), 2);
}

#[test]
fn sequence_gaps_are_counted() {
    let mut t = table(2);
    let mut out = RefinedFrame::default();
    let now = Instant::now();
    for k in [0, 1, 2, 5, 6, 10] {
        t.process(&frame(1, k), now, &mut out).expect("good");
    }
    assert_eq!(t.totals().seq_gaps, 2 + 3);
}

#[test]
fn fallback_cycle_is_validated() {
    let p = std::path::Path::new("test.toml");
    let err = DaemonConfig::parse("[serve]\nfallback_cycle_us = 0\n", p).expect_err("zero cycle");
    assert!(err.to_string().contains("serve.fallback_cycle_us"), "{err}");
    let c = DaemonConfig::parse("[serve]\nfallback_cycle_us = 50\n", p).expect("50 us");
    assert_eq!(c.serve.fallback_cycle_us, 50);
    assert_eq!(DaemonConfig::default().serve.fallback_cycle_us, 1000);
}

#[test]
fn cpu_time_of_reads_proc_stat() {
    let start = skelfilt_daemon::stats::cpu_time_of("self").expect("/proc/self/stat parses");
    let pid = std::process::id().to_string();
    assert!(skelfilt_daemon::stats::cpu_time_of(&pid).is_some_and(|t| t >= start));
    assert!(
        skelfilt_daemon::stats::cpu_time_of("0").is_none(),
        "no process 0 in /proc"
    );
    // Spin until the kernel has charged at least two clock ticks (bounded, not a timing assertion).
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut x = 0_u64;
    while skelfilt_daemon::stats::cpu_time_of("self").expect("parses") < start + Duration::from_millis(20) {
        assert!(Instant::now() < deadline, "CPU time never advanced");
        for i in 0..100_000 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
        }
    }
}

#[test]
#[expect(
    clippy::cast_possible_truncation,
    clippy::float_cmp,
    reason = "the wire carries f32: the daemon's values are the library's rounded once, compared bit for bit"
)]
fn a_fixed_lag_pipeline_publishes_each_frame_with_its_own_header_lag_frames_later() {
    use skelfilt::pipeline::{Pipeline, StreamLayout};
    use skelfilt_daemon::streams::PipelineFactory;

    let config = DaemonConfig::default();
    let pipeline = Pipeline::preset("imm_smoother").expect("preset");
    let lag = pipeline.lookahead_frames().expect("online");
    assert_eq!(lag, 10);
    let factory =
        PipelineFactory::new(pipeline.clone(), 30.0, skelfilt::Units::M, Vec::new()).expect("online");
    let mut t = StreamTable::new(factory, config.stream_limits());
    // The same frames through the library's online pipeline, for the values.
    let names: Vec<String> = (0..3).map(|j| format!("p{j}")).collect();
    let mut reference = pipeline
        .online(&StreamLayout::new(names, 30.0, skelfilt::Units::M))
        .expect("online");
    let mut out = RefinedFrame::default();
    let now = Instant::now();
    let mut published = 0;
    for k in 0..40_u64 {
        let mut f = frame(1, k);
        f.confidence[..3].fill(0.5 + 0.01 * k as f32);
        let input: Vec<f64> = f.xyz[..9].iter().map(|&v| f64::from(v)).collect();
        let conf: Vec<f64> = f.confidence[..3].iter().map(|&c| f64::from(c)).collect();
        let (expected, _) = reference.update(f.t_ns, &input, Some(&conf));
        let expected: Vec<f32> = expected.iter().map(|&v| v as f32).collect();
        let ready = t.process(&f, now, &mut out).expect("good");
        assert_eq!(ready, k >= lag as u64, "frame {k}");
        if !ready {
            continue;
        }
        published += 1;
        let source = k - lag as u64;
        assert_eq!(out.seq, source, "frame {k}");
        assert_eq!(out.t_ns, frame(1, source).t_ns, "frame {k}");
        assert_eq!(out.confidence[0], 0.5 + 0.01 * source as f32, "frame {k}");
        assert_eq!(out.coords(), &expected[..], "frame {k}");
    }
    assert_eq!(published, 30);
    assert_eq!(t.totals().frames_out, 30);
}
