"""ctypes twin of the skelfilt iceoryx2 wire format (crates/daemon/src/wire.rs, docs/wire.md).

Each structure has the same `#[repr(C)]` layout and iceoryx2 type name as its Rust original, so the official
`iceoryx2` Python package (0.10) exchanges frames with `skelfilt serve`:

    import iceoryx2 as iox2, skelfilt_wire as w
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    pub = w.RawPublisher(node)                 # raw service + notifier, the daemon's default limits
    sub = w.RefinedSubscriber(node)            # refined service + listener
    pub.send(w.RawFrame.from_points(stream_id=0, seq=0, t_ns=0, xyz=[[0.0, 0.0, 1.0]] * 17))
    frames = sub.wait(timeout_s=0.1)           # sleeps until the daemon notifies, then takes every frame

`RawPublisher.send` notifies the *event* service named like the raw service after each frame, so the daemon
wakes at once instead of finding the frame at the end of its fallback cycle (`fallback_cycle_us`, 1 ms);
`RefinedSubscriber.wait` sleeps on the event service named like the refined service, which the daemon
notifies after each burst of refined frames. Plain ports work too (`open_raw_service(node)
.publisher_builder().create()`), served on the fallback cycle.

Running this file checks the layout (sizes and offsets) against the values the Rust test asserts.
"""

from __future__ import annotations

import ctypes
import math
from typing import Iterable, Sequence

MAX_POINTS = 128
MAX_COORDS = 3 * MAX_POINTS
MAX_STATS_STREAMS = 64
REJECT_KINDS = 6
REJECT_NAMES = ("point_count", "layout_change", "not_increasing", "non_finite", "out_of_bounds", "refiner")
PROVENANCE = ("measured", "filtered", "filled", "predicted", "rejected", "missing")
NAN = float("nan")


class RawFrame(ctypes.Structure):
    """SkelfiltRawFrameV1: one skeleton frame in (service `skelfilt/raw`)."""

    _fields_ = [
        ("stream_id", ctypes.c_uint32),
        ("point_count", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("t_ns", ctypes.c_int64),
        ("xyz", ctypes.c_float * MAX_COORDS),
        ("confidence", ctypes.c_float * MAX_POINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "SkelfiltRawFrameV1"

    @classmethod
    def from_points(
        cls,
        stream_id: int,
        seq: int,
        t_ns: int,
        xyz: Sequence[Sequence[float]],
        confidence: Iterable[float] | None = None,
    ) -> "RawFrame":
        """A frame of `len(xyz)` points; missing coordinates are NaN, confidence NaN where not given."""
        f = cls(stream_id=stream_id, point_count=len(xyz), seq=seq, t_ns=t_ns)
        for i in range(MAX_COORDS):
            f.xyz[i] = NAN
        for i in range(MAX_POINTS):
            f.confidence[i] = NAN
        for j, p in enumerate(xyz):
            f.xyz[3 * j], f.xyz[3 * j + 1], f.xyz[3 * j + 2] = p
        if confidence is not None:
            for j, c in enumerate(confidence):
                f.confidence[j] = c
        return f


class RefinedFrame(ctypes.Structure):
    """SkelfiltRefinedFrameV1: one refined frame out (service `skelfilt/refined`)."""

    _fields_ = [
        ("stream_id", ctypes.c_uint32),
        ("point_count", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("t_ns", ctypes.c_int64),
        ("processing_ns", ctypes.c_uint64),
        ("daemon_seq", ctypes.c_uint64),
        ("xyz", ctypes.c_float * MAX_COORDS),
        ("confidence", ctypes.c_float * MAX_POINTS),
        ("provenance", ctypes.c_uint8 * MAX_POINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "SkelfiltRefinedFrameV1"

    def points(self) -> list[tuple[float, float, float]]:
        """The refined points (NaN where missing)."""
        return [tuple(self.xyz[3 * j : 3 * j + 3]) for j in range(self.point_count)]  # type: ignore[misc]

    def flags(self) -> list[str]:
        """The provenance name of each point."""
        return [PROVENANCE[self.provenance[j]] for j in range(self.point_count)]


class StreamStats(ctypes.Structure):
    """SkelfiltStreamStatsV1: counters of one stream inside a stats frame."""

    _fields_ = [
        ("stream_id", ctypes.c_uint32),
        ("point_count", ctypes.c_uint32),
        ("frames_in", ctypes.c_uint64),
        ("frames_out", ctypes.c_uint64),
        ("rejected", ctypes.c_uint64 * REJECT_KINDS),
        ("seq_gaps", ctypes.c_uint64),
        ("last_seq", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "SkelfiltStreamStatsV1"


class StatsFrame(ctypes.Structure):
    """SkelfiltStatsV1: the daemon's periodic report (service `skelfilt/stats`)."""

    _fields_ = [
        ("wall_ns", ctypes.c_int64),
        ("uptime_ns", ctypes.c_uint64),
        ("pid", ctypes.c_uint32),
        ("streams_active", ctypes.c_uint32),
        ("frames_in", ctypes.c_uint64),
        ("frames_out", ctypes.c_uint64),
        ("rejected", ctypes.c_uint64 * REJECT_KINDS),
        ("rejected_stream_limit", ctypes.c_uint64),
        ("seq_gaps", ctypes.c_uint64),
        ("streams_created", ctypes.c_uint64),
        ("streams_expired", ctypes.c_uint64),
        ("publish_errors", ctypes.c_uint64),
        ("latency_count", ctypes.c_uint64),
        ("latency_p50_ns", ctypes.c_uint64),
        ("latency_p90_ns", ctypes.c_uint64),
        ("latency_p99_ns", ctypes.c_uint64),
        ("latency_p999_ns", ctypes.c_uint64),
        ("latency_max_ns", ctypes.c_uint64),
        ("rss_bytes", ctypes.c_uint64),
        ("stream_count", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("streams", StreamStats * MAX_STATS_STREAMS),
    ]

    @staticmethod
    def type_name() -> str:
        return "SkelfiltStatsV1"


# Sizes and offsets, asserted identically in crates/daemon/tests/wire.rs.
LAYOUT = {
    "RawFrame": (RawFrame, 2072, {"stream_id": 0, "point_count": 4, "seq": 8, "t_ns": 16, "xyz": 24,
                                  "confidence": 1560}),
    "RefinedFrame": (RefinedFrame, 2216, {"stream_id": 0, "point_count": 4, "seq": 8, "t_ns": 16,
                                          "processing_ns": 24, "daemon_seq": 32, "xyz": 40,
                                          "confidence": 1576, "provenance": 2088}),
    "StreamStats": (StreamStats, 88, {"stream_id": 0, "frames_in": 8, "frames_out": 16, "rejected": 24,
                                      "seq_gaps": 72, "last_seq": 80}),
    "StatsFrame": (StatsFrame, 5824, {"wall_ns": 0, "pid": 16, "frames_in": 24, "rejected": 40,
                                      "rejected_stream_limit": 88, "latency_p50_ns": 136, "rss_bytes": 176,
                                      "stream_count": 184, "streams": 192}),
}


def check_layout() -> None:
    """Raises AssertionError if a structure's size, alignment or an offset differs from the Rust layout."""
    for name, (cls, size, offsets) in LAYOUT.items():
        assert ctypes.sizeof(cls) == size, f"{name}: size {ctypes.sizeof(cls)} != {size}"
        assert ctypes.alignment(cls) == 8, f"{name}: alignment {ctypes.alignment(cls)} != 8"
        for field, off in offsets.items():
            got = getattr(cls, field).offset
            assert got == off, f"{name}.{field}: offset {got} != {off}"


def _service(node, name: str, payload, buffer: int, safe_overflow: bool, history: int):
    import iceoryx2 as iox2  # imported here so the layout check runs without iceoryx2 installed

    return (
        node.service_builder(iox2.ServiceName.new(name))
        .publish_subscribe(payload)
        .max_publishers(16)
        .max_subscribers(16)
        .max_nodes(32)
        .subscriber_max_buffer_size(buffer)
        .history_size(history)
        .enable_safe_overflow(safe_overflow)
        .open_or_create()
    )


def open_raw_service(node, name: str = "skelfilt/raw"):
    """Opens the raw service with the daemon's default limits (config/daemon.toml)."""
    return _service(node, name, RawFrame, 1024, True, 0)


def open_refined_service(node, name: str = "skelfilt/refined"):
    """Opens the refined service with the daemon's default limits."""
    return _service(node, name, RefinedFrame, 256, True, 0)


def open_stats_service(node, name: str = "skelfilt/stats"):
    """Opens the stats service with the daemon's default limits (latest report kept as history)."""
    return _service(node, name, StatsFrame, 4, True, 1)


def open_event_service(node, name: str):
    """Opens (or creates) the iceoryx2 *event* service `name` with the daemon's default limits.

    It is the companion of the publish-subscribe service of the same name (a different service: same name,
    event messaging pattern), as `open_event_service` in crates/daemon/src/serve/mod.rs opens it: 16
    notifiers, 16 listeners, 32 nodes.
    """
    import iceoryx2 as iox2

    return (
        node.service_builder(iox2.ServiceName.new(name))
        .event()
        .max_notifiers(16)
        .max_listeners(16)
        .max_nodes(32)
        .open_or_create()
    )


class RawPublisher:
    """A publisher of raw frames that notifies the daemon after sending (it then wakes at once)."""

    def __init__(self, node, name: str = "skelfilt/raw"):
        self.publisher = open_raw_service(node, name).publisher_builder().create()
        self.notifier = open_event_service(node, name).notifier_builder().create()

    def send(self, frame: RawFrame, *, notify: bool = True) -> int:
        """Publishes `frame`; with `notify` (default) notifies the event service and returns how many
        listeners (daemons, recorders) were woken. Send a burst with `notify=False` and call `notify()`
        once at its end to wake them once."""
        self.publisher.loan_uninit().write_payload(frame).send()
        return self.notify() if notify else 0

    def notify(self) -> int:
        """Wakes the listeners of the raw event service; returns how many were notified."""
        return int(self.notifier.notify())


class RefinedSubscriber:
    """A subscriber of refined frames that sleeps on the daemon's notifications instead of polling."""

    def __init__(self, node, name: str = "skelfilt/refined", buffer: int = 256):
        self.subscriber = open_refined_service(node, name).subscriber_builder().buffer_size(buffer).create()
        self.listener = open_event_service(node, name).listener_builder().create()
        self.notifications = 0

    def receive(self) -> list[RefinedFrame]:
        """Every refined frame received so far (copied out of shared memory), without waiting."""
        got: list[RefinedFrame] = []
        sample = self.subscriber.receive()
        while sample is not None:
            got.append(RefinedFrame.from_buffer_copy(sample.payload().contents))
            sample = self.subscriber.receive()
        return got

    def wait(self, timeout_s: float) -> list[RefinedFrame]:
        """The pending refined frames; if there are none, sleeps until the daemon notifies (or `timeout_s`
        passes, rounded up by the kernel to its tick, about 4-10 ms) and takes what arrived."""
        import iceoryx2 as iox2

        got = self.receive()
        if got:
            # Consume the notifications of these frames so that the next wait sleeps.
            self.notifications += len(self.listener.try_wait())
            return got
        self.notifications += len(self.listener.timed_wait(iox2.Duration.from_secs_f64(timeout_s)))
        return self.receive()


def is_missing(v: float) -> bool:
    """True for a NaN coordinate."""
    return math.isnan(v)


if __name__ == "__main__":
    check_layout()
    print("skelfilt_wire layout OK:", {k: ctypes.sizeof(v[0]) for k, v in LAYOUT.items()})
