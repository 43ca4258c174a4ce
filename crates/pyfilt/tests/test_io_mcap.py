"""MCAP through skelfilt.read / skelfilt.write, checked against the official `mcap` package."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

import skelfilt

MAX_POINTS = 128
RAW_SIZE = 2072
REFINED_SIZE = 2216


def data_dir() -> Path:
    return Path(os.environ.get("SKELFILT_DATA", Path(__file__).resolve().parents[3].parent / "shared" / "data"))


def walk(frames: int = 50, points: int = 5) -> np.ndarray:
    rng = np.random.default_rng(7)
    t = np.arange(frames)[:, None, None]
    x = 0.5 * np.sin(0.1 * t + np.arange(points)[None, :, None] + np.arange(3)[None, None, :])
    x = x + 0.01 * rng.standard_normal(x.shape)
    x[10:14, 2, :] = np.nan
    return x


def decode_raw(data: bytes) -> tuple[int, int, int, int, np.ndarray, np.ndarray]:
    """A SkelfiltRawFrameV1 decoded from the documented layout (docs/wire.md)."""
    stream_id, point_count, seq, t_ns = struct.unpack_from("<IIQq", data, 0)
    xyz = np.frombuffer(data, dtype="<f4", count=3 * MAX_POINTS, offset=24)
    conf = np.frombuffer(data, dtype="<f4", count=MAX_POINTS, offset=24 + 4 * 3 * MAX_POINTS)
    return stream_id, point_count, seq, t_ns, xyz, conf


def test_write_is_read_by_the_official_mcap_package(tmp_path: Path) -> None:
    x = walk()
    names = ["head", "neck", "lknee", "rknee", "pelvis"]
    m = skelfilt.Motion(x, rate=60.0, names=names, units="m")
    path = tmp_path / "walk.mcap"
    skelfilt.write(path, m)

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert [s.name for s in summary.schemas.values()] == ["SkelfiltRawFrameV1"]
        (schema,) = summary.schemas.values()
        assert schema.encoding == "skelfilt-c-struct"
        assert b"SkelfiltRawFrameV1" in schema.data
        (channel,) = summary.channels.values()
        assert channel.topic == "skelfilt/raw"
        assert channel.message_encoding == "skelfilt-wire-v1"
        assert channel.metadata["point_names"].split("\n") == names
        assert channel.metadata["units"] == "m"
        assert summary.statistics is not None and summary.statistics.message_count == len(x)
        messages = list(reader.iter_messages())
    assert len(messages) == len(x)
    for k, (_, _, message) in enumerate(messages):
        assert len(message.data) == RAW_SIZE
        stream_id, point_count, seq, t_ns, xyz, conf = decode_raw(message.data)
        assert (stream_id, point_count, seq) == (0, 5, k)
        assert t_ns == m.timestamps[k]
        np.testing.assert_array_equal(xyz[:15].reshape(5, 3), x[k].astype(np.float32))
        assert np.isnan(xyz[15:]).all() and np.isnan(conf).all()

    back = skelfilt.read(path)
    assert back.names == names
    assert back.rate == 60.0
    assert back.units == "m"
    np.testing.assert_array_equal(back.timestamps, m.timestamps)
    np.testing.assert_array_equal(back.positions, x.astype(np.float32).astype(np.float64))
    assert (back.provenance[np.isnan(x)] == 5).all()
    assert back.confidence is None


def frame_bytes(kind: str, stream: int, points: int, seq: int, t_ns: int, xyz: np.ndarray, prov: list[int]) -> bytes:
    full = np.full(3 * MAX_POINTS, np.nan, dtype="<f4")
    full[: xyz.size] = xyz.ravel()
    conf = np.full(MAX_POINTS, np.nan, dtype="<f4")
    if kind == "raw":
        return struct.pack("<IIQq", stream, points, seq, t_ns) + full.tobytes() + conf.tobytes()
    p = np.full(MAX_POINTS, 5, dtype=np.uint8)
    p[: len(prov)] = prov
    head = struct.pack("<IIQqQQ", stream, points, seq, t_ns, 1000, seq)
    data = head + full.tobytes() + conf.tobytes() + p.tobytes()
    assert len(data) == REFINED_SIZE
    return data


def test_read_picks_streams_and_channels_of_a_file_written_by_the_mcap_package(tmp_path: Path) -> None:
    path = tmp_path / "two.mcap"
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="skelfilt", library="test")
        raw_schema = w.register_schema("SkelfiltRawFrameV1", "skelfilt-c-struct", b"")
        ref_schema = w.register_schema("SkelfiltRefinedFrameV1", "skelfilt-c-struct", b"")
        raw_ch = w.register_channel("skelfilt/raw", "skelfilt-wire-v1", raw_schema, {"units": "mm"})
        ref_ch = w.register_channel("skelfilt/refined", "skelfilt-wire-v1", ref_schema)
        for k in range(20):
            t = 1_000_000 + k * 10_000_000 + (k % 2) * 1000
            for stream in (1, 2):
                xyz = np.arange(6, dtype=np.float32) + 100 * stream + k
                w.add_message(raw_ch, log_time=t, publish_time=t, data=frame_bytes("raw", stream, 2, k, t, xyz, []))
            xyz = np.arange(6, dtype=np.float32) - k
            w.add_message(ref_ch, log_time=t, publish_time=t, data=frame_bytes("refined", 2, 2, k, t, xyz, [1, 3]))
        w.finish()

    with pytest.raises(OSError, match="streams 1"):
        skelfilt.read(path)
    s2 = skelfilt.read(path, stream=2)
    assert s2.units == "mm" and s2.names == ["p0", "p1"] and len(s2) == 20
    assert s2.positions[5, 1, 2] == 200 + 5 + 5
    assert s2.rate is not None and abs(s2.rate - 100.0) < 0.02  # the median frame interval
    assert np.diff(s2.timestamps).tolist() == [10_000_000 + (1000 if k % 2 == 0 else -1000) for k in range(19)]
    r = skelfilt.read(path, channel="refined")
    assert r.positions[3, 0, 0] == -3
    assert r.provenance[:, 0, :].tolist() == [[1, 1, 1]] * 20
    assert r.provenance[:, 1, :].tolist() == [[3, 3, 3]] * 20
    with pytest.raises(OSError, match="stream 9"):
        skelfilt.read(path, stream=9)
    with pytest.raises(ValueError, match="channel"):
        skelfilt.read(path, channel="cooked")  # type: ignore[arg-type]


def test_malformed_mcap_is_an_oserror_naming_file_and_message(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    with pytest.raises(OSError, match="bad.mcap"):
        skelfilt.read(bad)
    short = tmp_path / "short.mcap"
    with open(short, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("SkelfiltRawFrameV1", "skelfilt-c-struct", b"")
        ch = w.register_channel("skelfilt/raw", "skelfilt-wire-v1", sid)
        w.add_message(ch, log_time=77, publish_time=77, data=b"\x00" * 100)
        w.finish()
    with pytest.raises(OSError, match=r"message 0 .*log time 77 ns.*2072 bytes"):
        skelfilt.read(short)


def test_stream_and_channel_are_for_mcap_only(tmp_path: Path) -> None:
    path = tmp_path / "x.trc"
    skelfilt.write(path, skelfilt.Motion(walk(), rate=30.0))
    with pytest.raises(ValueError, match="mcap"):
        skelfilt.read(path, stream=0)


def test_real_trc_to_mcap_and_back(tmp_path: Path) -> None:
    trc = skelfilt.read(data_dir() / "clean" / "cmu_02_01_walk_joints.trc")
    path = tmp_path / "walk.mcap"
    skelfilt.write(path, trc)
    back = skelfilt.read(path)
    assert back.names == trc.names and back.units == trc.units and back.rate == trc.rate
    np.testing.assert_array_equal(back.timestamps, trc.timestamps)
    np.testing.assert_allclose(back.positions, trc.positions, rtol=1e-6, equal_nan=True)
