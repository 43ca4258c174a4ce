"""Python <-> `skelfilt serve` interop over iceoryx2, and MCAP files read by the official `mcap` package.

Needs the `skelfilt` binary (built by `cargo build -p skelfilt-daemon`; path from $SKELFILT_BIN, default
target/debug/skelfilt) and the `iceoryx2==0.10.0` and `mcap` packages.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "examples" / "python"))
import iceoryx2 as iox2  # noqa: E402
import mcap  # noqa: E402, F401
import check_mcap  # noqa: E402
import skelfilt_wire as wire  # noqa: E402
BIN = Path(os.environ.get("SKELFILT_BIN", ROOT / "target" / "debug" / "skelfilt"))


def prefix(name: str) -> str:
    return f"skelfilt_py_{os.getpid()}_{name}/"


def frame(stream: int, k: int, points: int = 17) -> wire.RawFrame:
    xyz = [(math.sin(0.05 * k + j), 1.0 + 0.1 * math.cos(0.05 * k + j), 0.05 * j) for j in range(points)]
    return wire.RawFrame.from_points(stream_id=stream, seq=k, t_ns=10**9 + k * 33_333_333, xyz=xyz,
                                     confidence=[0.9] * points)


class Daemon:
    def __init__(self, pre: str):
        self.prefix = pre
        env = dict(os.environ, SKELFILT_LOG="warn")
        self.proc = subprocess.Popen([str(BIN), "serve", "--service-prefix", pre], env=env,
                                     stdout=subprocess.DEVNULL)
        out = subprocess.run([str(BIN), "stats", "--json", "--timeout", "5", "--service-prefix", pre],
                             capture_output=True, text=True, timeout=20)
        assert out.returncode == 0, out.stderr

    def stop(self) -> int:
        self.proc.terminate()
        return self.proc.wait(timeout=10)


@pytest.fixture
def node():
    return iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)


def receive(sub: wire.RefinedSubscriber, n: int, timeout: float = 5.0) -> list[wire.RefinedFrame]:
    """Refined frames until `n` arrived or `timeout` passed, sleeping on the daemon's notifications."""
    got: list[wire.RefinedFrame] = []
    deadline = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < deadline:
        got.extend(sub.wait(timeout_s=0.05))
    return got


def test_layout_matches_rust():
    wire.check_layout()


def test_python_publisher_and_subscriber_through_daemon(node):
    d = Daemon(prefix("roundtrip"))
    try:
        sub = wire.RefinedSubscriber(node, d.prefix + "skelfilt/refined")
        pub = wire.RawPublisher(node, d.prefix + "skelfilt/raw")
        got: list[wire.RefinedFrame] = []
        woken = []
        for k in range(100):
            # Each notification wakes the daemon's listener on the raw event service.
            woken.append(pub.send(frame(5, k)))
            if k % 10 == 9:
                got.extend(receive(sub, k + 1 - len(got)))
        assert min(woken) >= 1, woken
        assert [f.seq for f in got] == list(range(100))
        # The daemon notified the refined event service, and the subscriber slept on it.
        assert sub.notifications > 0
        assert all(f.stream_id == 5 and f.point_count == 17 for f in got)
        assert set(got[-1].flags()) == {"filtered"}
        for f, k in zip(got, range(100)):
            sent = frame(5, k)
            for j in range(17):
                assert abs(f.xyz[3 * j] - sent.xyz[3 * j]) < 0.5
    finally:
        assert d.stop() == 0


def test_a_publisher_that_does_not_notify_is_served_on_the_fallback_cycle(node):
    d = Daemon(prefix("plain"))
    try:
        sub = wire.RefinedSubscriber(node, d.prefix + "skelfilt/refined")
        pub = wire.open_raw_service(node, d.prefix + "skelfilt/raw").publisher_builder().create()
        for k in range(30):
            pub.loan_uninit().write_payload(frame(3, k)).send()
        got = receive(sub, 30)
        assert [f.seq for f in got] == list(range(30))
    finally:
        assert d.stop() == 0


def test_record_is_read_by_official_mcap_reader_and_replays(node, tmp_path):
    pre = prefix("mcap")
    d = Daemon(pre)
    path = tmp_path / "rec.mcap"
    try:
        rec = subprocess.Popen([str(BIN), "record", "--mcap", str(path), "--max-messages", "120",
                                "--service-prefix", pre], stdout=subprocess.PIPE, text=True)
        time.sleep(0.5)  # let the recorder connect before frames flow
        pub = wire.RawPublisher(node, pre + "skelfilt/raw")
        for k in range(60):
            pub.send(frame(1, k))  # wakes the daemon and the recorder
            time.sleep(0.002)
        assert rec.wait(timeout=10) == 0
        summary = check_mcap.check(str(path))
        assert summary["raw"] == 60 and summary["refined"] == 60
        assert summary["compression"] == ["zstd"]

        sub = wire.RefinedSubscriber(node, pre + "skelfilt/refined")
        # A new stream state is needed for the replayed seqs: replay onto a second daemon.
        d.stop()
        d = Daemon(pre)
        rep = subprocess.run([str(BIN), "replay", str(path), "--service-prefix", pre], capture_output=True,
                             text=True, timeout=20)
        assert rep.returncode == 0, rep.stderr
        got = receive(sub, 60)
        assert [f.seq for f in got] == list(range(60))
    finally:
        d.stop()


def test_refine_to_mcap_keeps_provenance_for_the_mcap_package_and_skelfilt_read(tmp_path):
    import numpy as np
    import skelfilt

    data = Path(os.environ.get("SKELFILT_DATA", ROOT.parent / "shared" / "data"))
    src = data / "gaps" / "btk_gait.trc"
    out, flags = tmp_path / "gait.mcap", tmp_path / "flags.csv"
    run = subprocess.run([str(BIN), "refine", str(src), "-o", str(out), "--preset", "pose2sim",
                          "--provenance", str(flags)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    frames = skelfilt.read(src).positions.shape[0]
    # The official reader sees both channels, and the refined frames carry the pipeline's flags.
    summary = check_mcap.check(str(out))
    assert summary["raw"] == summary["refined"] == frames
    assert {"filtered", "filled"} <= set(summary["provenance"])
    refined = skelfilt.read(out, channel="refined")
    codes = np.loadtxt(flags, delimiter=",", skiprows=1)[:, 2:].astype(np.uint8)
    assert np.array_equal(np.asarray(refined.provenance).reshape(frames, -1), codes)
    # The default (raw) channel holds the same coordinates, flagged only measured / missing.
    raw = skelfilt.read(out)
    assert np.array_equal(np.isnan(raw.positions), np.isnan(refined.positions))
    assert np.allclose(raw.positions, refined.positions, equal_nan=True)
    assert set(np.unique(raw.provenance)) <= {0, 5}
