"""C3D files written by skelfilt read back in two independent readers: ezc3d (C++, pyomeca) and the `c3d`
package (pure Python): labels, units, rate, frame count and every coordinate (f32 rounding), NaN where missing."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, List, Tuple

import c3d
import ezc3d
import numpy as np
import numpy.typing as npt
import pytest

import skelfilt

# The `c3d` package warns that a file without analog channels has no analog data: true, and expected.
pytestmark = pytest.mark.filterwarnings("ignore:No analog data found in file")


def data_dir() -> Path:
    return Path(os.environ.get("SKELFILT_DATA", Path(__file__).resolve().parents[3].parent / "shared" / "data"))


def gappy_motion(frames: int, points: int, *, rate: float = 100.0, units: str = "mm") -> skelfilt.Motion:
    """Smooth random walks with missing points: every 7th sample of each point, and a run of point 0."""
    rng = np.random.default_rng(frames * 1000 + points)
    x = np.cumsum(rng.normal(scale=3.0, size=(frames, points, 3)), axis=0) + 500.0
    t, j = np.meshgrid(np.arange(frames), np.arange(points), indexing="ij")
    x[(t + 3 * j) % 7 == 0] = np.nan
    x[10:25, 0] = np.nan
    names = [f"M{k}_{'long' * (k % 4)}" for k in range(points)]
    return skelfilt.Motion(x, rate=rate, names=names, units=units)


def expected_positions(m: skelfilt.Motion) -> npt.NDArray[np.float64]:
    """The positions as C3D float storage holds them: f32, and a point with any NaN is missing."""
    x = m.positions.astype(np.float32).astype(np.float64)
    x[np.isnan(x).any(axis=2)] = np.nan
    return x


def ezc3d_read(path: Path) -> Tuple[List[str], float, int, str, npt.NDArray[np.float64]]:
    c = ezc3d.c3d(str(path))
    point = c["parameters"]["POINT"]
    labels: List[str] = list(point["LABELS"]["value"])
    k = 2
    while f"LABELS{k}" in point:
        labels += list(point[f"LABELS{k}"]["value"])
        k += 1
    rate = float(point["RATE"]["value"][0])
    units = str(point["UNITS"]["value"][0])
    xyz = np.asarray(c["data"]["points"][:3], dtype=np.float64).transpose(2, 1, 0)  # (frames, points, 3)
    residuals = np.asarray(c["data"]["meta_points"]["residuals"][0]).T
    assert (residuals[np.isnan(xyz).any(axis=2)] < 0).all(), "ezc3d: missing points carry residual < 0"
    return labels, rate, xyz.shape[0], units, xyz


def c3d_read(path: Path) -> Tuple[List[str], float, int, str, npt.NDArray[np.float64]]:
    with open(path, "rb") as handle:
        r = c3d.Reader(handle)
        labels = [s.strip() for s in r.point_labels]
        units = r.get("POINT:UNITS").string_value.strip()
        frames: List[Any] = []
        for _, points, _ in r.read_frames():
            p = np.array(points[:, :3], dtype=np.float64)
            p[points[:, 3] < 0] = np.nan  # residual -1: invalid
            frames.append(p)
        return labels, float(r.point_rate), int(r.frame_count), units, np.stack(frames)


READERS = {"ezc3d": ezc3d_read, "c3d": c3d_read}


def check(path: Path, m: skelfilt.Motion, reader: str) -> None:
    labels, rate, frames, units, xyz = READERS[reader](path)
    assert labels == m.names
    assert m.rate is not None and rate == pytest.approx(m.rate, rel=1e-7)
    assert frames == len(m)
    assert units == m.units
    want = expected_positions(m)
    assert np.isnan(want).any(), "the motion has gaps"
    np.testing.assert_array_equal(np.isnan(xyz), np.isnan(want))
    np.testing.assert_array_equal(xyz[~np.isnan(want)], want[~np.isnan(want)])


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize(("rate", "units"), [(100.0, "mm"), (59.94, "m")])
def test_independent_readers_read_what_skelfilt_writes(tmp_path: Path, reader: str, rate: float, units: str) -> None:
    m = gappy_motion(200, 7, rate=rate, units=units)
    path = tmp_path / "out.c3d"
    skelfilt.write(path, m)
    check(path, m, reader)
    back = skelfilt.read(path)
    np.testing.assert_array_equal(back.positions, expected_positions(m))


@pytest.mark.parametrize("reader", sorted(READERS))
def test_more_than_65535_frames(tmp_path: Path, reader: str) -> None:
    m = gappy_motion(70_001, 2, rate=1000.0)
    path = tmp_path / "long.c3d"
    skelfilt.write(path, m)
    check(path, m, reader)


def test_more_than_255_points_in_ezc3d(tmp_path: Path) -> None:
    # The `c3d` package reads POINT:LABELS only, so LABELS2 is checked with ezc3d.
    m = gappy_motion(30, 300)
    path = tmp_path / "wide.c3d"
    skelfilt.write(path, m)
    check(path, m, "ezc3d")


@pytest.mark.parametrize("reader", sorted(READERS))
def test_a_real_recording_refined_to_c3d(tmp_path: Path, reader: str) -> None:
    m = skelfilt.read(data_dir() / "gaps" / "ktk_tennis_serve_gaps.c3d")
    path = tmp_path / "tennis.c3d"
    skelfilt.write(path, m)
    check(path, m, reader)


def test_names_c3d_cannot_hold_are_errors(tmp_path: Path) -> None:
    m = skelfilt.Motion(np.zeros((3, 1, 3)) + 1.0, rate=10.0, names=["x" * 256])
    with pytest.raises(OSError, match="point 0 name"):
        skelfilt.write(tmp_path / "bad.c3d", m)
