"""Parity: the array functions equal scipy, filterpy and the casiez One Euro reference on the same input."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import List, Tuple

import numpy as np
import pytest
import scipy.signal as ss
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from scipy.interpolate import CubicSpline

import skelfilt

SHAPES = [(400,), (400, 5), (400, 4, 3)]


def noisy(shape: Tuple[int, ...], seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(shape[0]) / 100.0
    trend = np.sin(2 * np.pi * 0.7 * t).reshape((-1,) + (1,) * (len(shape) - 1))
    return trend + 0.1 * rng.normal(size=shape)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("order", [1, 2, 4, 5])
def test_butterworth_zero_phase_equals_sosfiltfilt(shape: Tuple[int, ...], order: int) -> None:
    x = noisy(shape)
    sos = ss.butter(order, 6.0, fs=100.0, output="sos")
    got = skelfilt.butterworth(x, fs=100.0, cutoff=6.0, order=order)
    assert got.shape == x.shape
    np.testing.assert_allclose(got, ss.sosfiltfilt(sos, x, axis=0), rtol=0, atol=1e-9)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("order", [2, 4])
def test_butterworth_causal_equals_sosfilt_from_steady_state(shape: Tuple[int, ...], order: int) -> None:
    x = noisy(shape, seed=1)
    sos = ss.butter(order, 8.0, fs=100.0, output="sos")
    flat = x.reshape(x.shape[0], -1)
    zi = ss.sosfilt_zi(sos)[:, :, None] * flat[0][None, None, :]
    want, _ = ss.sosfilt(sos, flat, axis=0, zi=zi)
    got = skelfilt.butterworth(x, fs=100.0, cutoff=8.0, order=order, zero_phase=False)
    np.testing.assert_allclose(got.reshape(flat.shape), want, rtol=0, atol=1e-9)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize(("window", "order", "deriv"), [(7, 2, 0), (11, 3, 0), (11, 3, 1), (15, 4, 2), (9, 1, 1)])
def test_savgol_equals_savgol_filter_interp(shape: Tuple[int, ...], window: int, order: int, deriv: int) -> None:
    x = noisy(shape, seed=2)
    want = ss.savgol_filter(x, window, order, deriv=deriv, delta=0.01, axis=0, mode="interp")
    got = skelfilt.savgol(x, window=window, order=order, deriv=deriv, fs=100.0)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * max(1.0, np.abs(want).max()))


def test_savgol_derivative_is_per_frame_without_fs() -> None:
    x = noisy((200, 3), seed=3)
    want = ss.savgol_filter(x, 9, 2, deriv=1, axis=0, mode="interp")
    np.testing.assert_allclose(skelfilt.savgol(x, window=9, order=2, deriv=1), want, atol=1e-10)


@pytest.mark.parametrize("shape", [(300,), (300, 4), (300, 3, 3)])
def test_fill_gaps_cubic_equals_cubic_spline(shape: Tuple[int, ...]) -> None:
    x = noisy(shape, seed=4)
    flat = x.reshape(x.shape[0], -1)
    gaps = [(20, 5), (100, 10), (201, 1)]
    for a, n in gaps:
        flat[a : a + n, 0] = np.nan
    flat[150:158, -1] = np.nan
    filled, flags = skelfilt.fill_gaps(x, method="cubic", max_gap=10, return_flags=True)
    ff = filled.reshape(flat.shape)
    fl = flags.reshape(flat.shape)
    frames = np.arange(flat.shape[0], dtype=float)
    for c in [0, flat.shape[1] - 1]:
        ok = ~np.isnan(flat[:, c])
        spline = CubicSpline(frames[ok], flat[ok, c])
        miss = ~ok
        np.testing.assert_allclose(ff[miss, c], spline(frames[miss]), rtol=0, atol=1e-9)
        assert (fl[miss, c] == 2).all()
        assert (fl[ok, c] == 0).all()
        np.testing.assert_array_equal(ff[ok, c], flat[ok, c])


def test_fill_gaps_leaves_gaps_longer_than_max_gap() -> None:
    x = noisy((100,), seed=5)
    x[10:14] = np.nan
    x[40:60] = np.nan
    filled, flags = skelfilt.fill_gaps(x, max_gap=5, return_flags=True)
    assert np.isfinite(filled[10:14]).all()
    assert np.isnan(filled[40:60]).all()
    assert (flags[40:60] == 5).all()


def kalman_reference(z: np.ndarray, fs: float, order: int, q: float, std: float) -> Tuple[np.ndarray, List, List]:
    """filterpy's KalmanFilter with the library's model: continuous white noise of order ``order``, the first
    measurement sets the position with P0 = diag(r, 2 r / T^2, 6 r / T^4), T = 10 ms."""
    n = order + 1
    dt = 1.0 / fs
    r = std * std
    kf = KalmanFilter(dim_x=n, dim_z=1)
    f = np.eye(n)
    for i in range(n):
        for j in range(i + 1, n):
            f[i, j] = dt ** (j - i) / np.prod(np.arange(1, j - i + 1))
    kf.F = f
    kf.H = np.zeros((1, n))
    kf.H[0, 0] = 1.0
    kf.Q = np.array([[q * dt]]) if n == 1 else Q_continuous_white_noise(n, dt, q)
    kf.R = np.array([[r]])
    kf.x = np.zeros((n, 1))
    kf.x[0, 0] = z[0]
    kf.P = np.diag([r, 2 * r / 0.01**2, 6 * r / 0.01**4][:n])
    out = [z[0]]
    xs, ps = [kf.x.copy()], [kf.P.copy()]
    for v in z[1:]:
        kf.predict()
        kf.update(np.array([[v]]))
        out.append(kf.x[0, 0])
        xs.append(kf.x.copy())
        ps.append(kf.P.copy())
    return np.array(out), xs, ps


@pytest.mark.parametrize("order", [0, 1, 2])
def test_kalman_equals_filterpy_frame_by_frame(order: int) -> None:
    x = noisy((300, 2, 3), seed=6)
    q, std = 5.0, 0.05
    got = skelfilt.kalman(x, fs=100.0, order=order, process_noise=q, measurement_std=std)
    flat = x.reshape(300, -1)
    for c in range(flat.shape[1]):
        want, _, _ = kalman_reference(flat[:, c], 100.0, order, q, std)
        np.testing.assert_allclose(got.reshape(300, -1)[:, c], want, rtol=0, atol=1e-9)


def test_online_kalman_equals_filterpy_and_offline() -> None:
    z = noisy((200,), seed=7)
    k = skelfilt.Kalman(fs=100.0, process_noise=2.0, measurement_std=0.03)
    online = np.array([k.update(v)[0][0] for v in z])
    want, _, _ = kalman_reference(z, 100.0, 1, 2.0, 0.03)
    np.testing.assert_allclose(online, want, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(online, skelfilt.kalman(z, fs=100.0, process_noise=2.0, measurement_std=0.03))


def test_rts_smooth_equals_filterpy_rts_smoother() -> None:
    z = noisy((250,), seed=8)
    q, std = 3.0, 0.05
    kf_out, xs, ps = kalman_reference(z, 100.0, 1, q, std)
    dt = 0.01
    kf = KalmanFilter(dim_x=2, dim_z=1)
    f = np.array([[1.0, dt], [0.0, 1.0]])
    qm = Q_continuous_white_noise(2, dt, q)
    smoothed, _, _, _ = kf.rts_smoother(np.array(xs), np.array(ps), Fs=[f] * len(z), Qs=[qm] * len(z))
    got = skelfilt.rts_smooth(z, fs=100.0, process_noise=q, measurement_std=std)
    np.testing.assert_allclose(got, smoothed[:, 0, 0], rtol=0, atol=1e-8)
    assert np.abs(got - kf_out).max() > 1e-3


def reference_csv() -> Path:
    data = Path(os.environ.get("SKELFILT_DATA", Path(__file__).resolve().parents[3].parent / "shared" / "data"))
    return data.parent / "reference" / "one_euro_ground_truth.csv"


def test_one_euro_matches_casiez_reference() -> None:
    path = reference_csv()
    with path.open() as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["timestamp"]) for r in rows])
    noisy_x = np.array([float(r["noisy"]) for r in rows])
    want = np.array([float(r["filtered"]) for r in rows])
    got = skelfilt.one_euro(noisy_x, timestamps=np.round(t * 1e9).astype(np.int64), min_cutoff=1.0, beta=0.1)
    assert np.abs(got - want).max() < 1e-4
    at_rate = skelfilt.one_euro(noisy_x, fs=120.0, min_cutoff=1.0, beta=0.1)
    assert np.abs(at_rate - want).max() < 1e-4
    online = skelfilt.OneEuro(fs=120.0, min_cutoff=1.0, beta=0.1)
    stream = np.array([online.update(v)[0][0] for v in noisy_x])
    np.testing.assert_array_equal(stream, at_rate)
    # Not the identity: the filter smooths.
    assert np.abs(got - noisy_x).max() > 0.01


def pipeline_path(x: np.ndarray, kind: str, fs: float, **params: object) -> Tuple[np.ndarray, np.ndarray]:
    """The one-stage pipeline (Motion, segments, gap fill, report) that the direct array paths skip."""
    from skelfilt.filters import stage_toml

    p = skelfilt.Pipeline.from_toml(stage_toml(kind, **params))
    values, flags = p.run(x, rate=fs, return_flags=True)
    return values, flags


@pytest.mark.parametrize("shape", [(250,), (250, 7), (250, 31, 3)])
@pytest.mark.parametrize("order", [1, 2, 4, 7])
def test_butterworth_direct_path_equals_pipeline_bit_for_bit(shape: Tuple[int, ...], order: int) -> None:
    x = np.random.default_rng(order).normal(size=shape).cumsum(axis=0)
    got, flags = skelfilt.butterworth(x, fs=120.0, cutoff=9.0, order=order, return_flags=True)
    want, want_flags = pipeline_path(x, "butterworth", 120.0, cutoff_hz=9.0, order=order, zero_phase=True)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(flags, want_flags)
    assert flags.dtype == np.uint8 and (flags == 1).all()
    np.testing.assert_allclose(got, ss.sosfiltfilt(ss.butter(order, 9.0, fs=120.0, output="sos"), x, axis=0), atol=1e-9)


@pytest.mark.parametrize("shape", [(250,), (250, 7), (250, 31, 3)])
@pytest.mark.parametrize(("window", "order", "deriv"), [(15, 3, 0), (15, 3, 1), (10, 4, 2), (5, 1, 0)])
def test_savgol_direct_path_equals_pipeline_bit_for_bit(
    shape: Tuple[int, ...], window: int, order: int, deriv: int
) -> None:
    x = np.random.default_rng(window + deriv).normal(size=shape).cumsum(axis=0)
    got, flags = skelfilt.savgol(x, window=window, order=order, deriv=deriv, fs=120.0, return_flags=True)
    if deriv == 0:
        params = {"window": window, "polyorder": order, "centred": True, "max_gap": 0}
        want, want_flags = pipeline_path(x, "savgol", 120.0, **params)
    else:
        want, want_flags = skelfilt._skelfilt._savgol_segments(
            x, window=window, polyorder=order, deriv=deriv, fs=120.0, max_gap=0
        )
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(flags, want_flags)
    ref = ss.savgol_filter(x, window, order, deriv=deriv, delta=1 / 120.0, axis=0, mode="interp")
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * max(1.0, np.abs(ref).max()))


def test_direct_paths_leave_gaps_and_bad_parameters_to_the_pipeline() -> None:
    x = noisy((300, 2, 3), seed=11)
    x[100:104, 1, :] = np.nan
    bw, bw_flags = skelfilt.butterworth(x, fs=100.0, cutoff=6.0, max_gap=5, return_flags=True)
    want, want_flags = pipeline_path(x, "butterworth", 100.0, cutoff_hz=6.0, order=4, zero_phase=True, max_gap=5)
    np.testing.assert_array_equal(bw, want)
    np.testing.assert_array_equal(bw_flags, want_flags)
    assert (bw_flags[100:104, 1] == 2).all() and np.isfinite(bw).all()
    sg = skelfilt.savgol(x, window=9, order=2)
    assert np.isnan(sg[100:104, 1]).all() and np.isfinite(sg[:, 0]).all()
    with pytest.raises(ValueError, match="cutoff"):
        skelfilt.butterworth(noisy((300,)), fs=100.0, cutoff=60.0)
    with pytest.raises(ValueError, match="polyorder|window"):
        skelfilt.savgol(noisy((300,)), window=5, order=7)
    # Too short for the direct path: the pipeline leaves the segment unfiltered, as before.
    short = noisy((10,))
    np.testing.assert_array_equal(skelfilt.butterworth(short, fs=100.0, cutoff=6.0), short)


def test_online_butterworth_equals_sosfilt_with_carried_state() -> None:
    x = noisy((300, 5, 3), seed=12)
    sos = ss.butter(2, 8.0, fs=100.0, output="sos")
    flat = x.reshape(300, -1)
    zi = ss.sosfilt_zi(sos)[:, :, None] * flat[0][None, None, :]
    want, _ = ss.sosfilt(sos, flat, axis=0, zi=zi)
    f = skelfilt.Butterworth(fs=100.0, cutoff=8.0, order=2)
    got = np.array([f.update(frame) for frame in x])
    assert got.shape == x.shape
    np.testing.assert_allclose(got.reshape(300, -1), want, rtol=0, atol=1e-9)
    # out= is filled in place and returned; the frame itself may be the output.
    g = skelfilt.Butterworth(fs=100.0, cutoff=8.0, order=2)
    out = np.empty((5, 3))
    for t in range(300):
        assert g.update(x[t], out=out) is out
        np.testing.assert_array_equal(out, got[t])
    h = skelfilt.Butterworth(fs=100.0, cutoff=8.0, order=2)
    inplace = x.copy()
    for t in range(300):
        h.update(inplace[t], out=inplace[t])
    np.testing.assert_array_equal(inplace, got)


def test_online_butterworth_equals_pipeline_update_with_gaps_and_flags() -> None:
    x = noisy((200, 4, 3), seed=13)
    x[50:53, 2, :] = np.nan  # bridged (max_gap 10)
    x[120:140, 0, :] = np.nan  # too long: missing, then a restart
    x[80, 1, 0] = np.inf
    f = skelfilt.Butterworth(fs=100.0, cutoff=6.0, order=4)
    p = skelfilt.Pipeline.from_toml('[[stage]]\nkind = "butterworth"\ncutoff_hz = 6.0\norder = 4\n', rate=100.0)
    for t in range(200):
        ts = None if t < 150 else 10_000_000 * t + (20_000_000 if t >= 170 else 0)  # a dropped frame at 170
        values, flags = f.update(x[t], ts, return_flags=True)
        want, want_flags = p.update(x[t], ts)
        np.testing.assert_array_equal(values, want)
        np.testing.assert_array_equal(flags, want_flags)
    assert set(np.unique(flags)) <= {1, 3, 5}
    f.update(x[199], 10_000_000 * 199 + 20_000_000)
    assert f.stale_timestamps == 1  # the repeated timestamp


def test_online_butterworth_rejects_bad_frames_and_outputs() -> None:
    f = skelfilt.Butterworth(fs=100.0, cutoff=6.0)
    f.update(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="reset"):
        f.update(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="shape"):
        f.update(np.zeros((4, 3)), out=np.zeros((3, 4)))
    with pytest.raises(TypeError, match="float64"):
        f.update(np.zeros((4, 3)), out=np.zeros((4, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="C-contiguous"):
        f.update(np.zeros((4, 3)), out=np.zeros((3, 4)).T)
    readonly = np.zeros((4, 3))
    readonly.flags.writeable = False
    with pytest.raises(ValueError, match="writeable"):
        f.update(np.zeros((4, 3)), out=readonly)
    # A list converts; reset starts a stream of another size.
    np.testing.assert_array_equal(f.update([[1.0, 2.0, 3.0]] * 4).shape, (4, 3))
    f.reset()
    assert f.update(np.ones(7)).shape == (7,)
    # A scalar stream gives one-value arrays (as `Pipeline.update`); an empty frame an empty array.
    g = skelfilt.Butterworth(fs=100.0, cutoff=6.0)
    assert g.update(2.5).shape == (1,) and g.update(2.5)[0] == pytest.approx(2.5)
    e = skelfilt.Butterworth(fs=100.0, cutoff=6.0)
    assert e.update(np.zeros((0, 3))).shape == (0, 3) and e.update(np.zeros((0, 3))).size == 0
    with pytest.raises(ValueError, match="cutoff"):
        skelfilt.Butterworth(fs=100.0, cutoff=50.0)
