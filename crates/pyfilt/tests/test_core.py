"""Motion, noise and metrics: the Python side equals the Rust library and the protocol's definitions."""

import os
from pathlib import Path

import numpy as np
import pytest

import skelfilt
from skelfilt import metrics, noise


def walker(t: int = 300, j: int = 12) -> np.ndarray:
    rng = np.random.default_rng(0)
    base = rng.normal(size=(1, j, 3))
    time = np.arange(t)[:, None, None] / 50.0
    return base + 0.2 * np.sin(2 * np.pi * 1.3 * time + np.arange(j)[None, :, None])


def test_motion_round_trips_arrays_and_metadata() -> None:
    x = walker()
    m = skelfilt.Motion(x, rate=50.0, names=[f"j{i}" for i in range(12)], units="m", bones=[(0, 1)])
    np.testing.assert_array_equal(m.positions, x)
    assert m.positions.shape == (300, 12, 3)
    assert m.rate == 50.0
    assert m.timestamps[1] == 20_000_000
    assert m.names[3] == "j3"
    assert m.bones == [(0, 1)]
    assert len(m) == 300
    np.testing.assert_allclose(m.to_units("mm").positions, x * 1000.0)
    assert (m.provenance == 0).all()


def test_motion_reports_gaps_and_flags_missing() -> None:
    x = walker(20, 2)
    x[5:8, 1, :] = np.nan
    m = skelfilt.Motion(x, rate=10.0)
    assert m.gaps() == [("p0", []), ("p1", [(5, 3, "interior")])]
    assert (m.provenance[5:8, 1] == 5).all()


def test_resample_matches_scipy_cubic_spline_and_keeps_gaps() -> None:
    from scipy.interpolate import CubicSpline

    x = walker(240, 3)  # 50 Hz
    x[100:110, 2, 0] = np.nan  # one coordinate of one point missing for 10 frames
    m = skelfilt.Motion(x, rate=50.0, names=["a", "b", "c"], bones=[(0, 1)])
    r = m.resample(30.0)
    assert r.rate == 30.0 and r.names == ["a", "b", "c"] and r.bones == [(0, 1)]
    t_src = np.arange(240) / 50.0
    t_new = r.timestamps / 1e9
    assert len(r) == 144 and t_new[-1] <= t_src[-1]
    # A channel without gaps: scipy's not-a-knot spline through all its samples.
    want = CubicSpline(t_src, x[:, 0, 1])(t_new)
    np.testing.assert_allclose(r.positions[:, 0, 1], want, rtol=0, atol=1e-12)
    # Grid times on a source sample keep it exactly, with its flag (every 3rd 30 Hz frame is a 50 Hz one).
    np.testing.assert_array_equal(r.positions[::3], x[::5])
    assert (r.provenance[::3] == m.provenance[::5]).all()
    assert (r.provenance[1::3, 0] == 1).all()  # interpolated: filtered
    # The gapped channel: one spline per measured run, NaN inside the gap (frames 99..110 at 50 Hz).
    gap = (t_new > t_src[99]) & (t_new < t_src[110])
    assert np.isnan(r.positions[gap, 2, 0]).all() and (r.provenance[gap, 2, 0] == 5).all()
    before = t_new <= t_src[99]
    want = CubicSpline(t_src[:100], x[:100, 2, 0])(t_new[before])
    np.testing.assert_allclose(r.positions[before, 2, 0], want, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="frame rate"):
        m.resample(0.0)


def test_motion_rejects_bad_input_with_messages() -> None:
    with pytest.raises(ValueError, match=r"\(T, J, 3\)"):
        skelfilt.Motion(np.zeros((10, 4)), rate=10.0)
    with pytest.raises(ValueError, match="rate"):
        skelfilt.Motion(np.zeros((10, 4, 3)))
    with pytest.raises(ValueError, match="timestamp"):
        skelfilt.Motion(np.zeros((2, 1, 3)), timestamps=[5, 5])
    with pytest.raises(ValueError, match="units"):
        skelfilt.Motion(np.zeros((2, 1, 3)), rate=1.0, units="inch")


def test_non_contiguous_and_integer_input_is_converted() -> None:
    x = walker()
    view = x[::2]
    assert not view.flags["C_CONTIGUOUS"]
    m = skelfilt.Motion(view, rate=25.0)
    np.testing.assert_array_equal(m.positions, view)
    ints = np.ones((4, 2, 3), dtype=np.int32)
    np.testing.assert_array_equal(skelfilt.Motion(ints, rate=1.0).positions, ints.astype(float))


def test_lej_matches_protocol_and_is_seeded() -> None:
    x = walker()
    a = noise.lej(x, seed=3)
    b = noise.lej(x, seed=3)
    c = noise.lej(x, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    err = a - x
    assert np.abs(err).max() <= 0.1
    assert np.abs(err).max() > 0.099
    # Variance of U(-h, h) is h^2 / 3.
    assert abs(err.var() / (0.1**2 / 3) - 1) < 0.05
    # Millimetre input gets the same noise scaled by 1000.
    np.testing.assert_allclose(noise.lej(x * 1000, seed=3, units="mm") - x * 1000, err * 1000, atol=1e-9)


def test_mk_mke_hej() -> None:
    x = walker(1000)
    m = noise.mk(x, seed=1)
    assert np.isfinite(m[0]).all()
    frac = np.isnan(m[1:]).mean()
    assert abs(frac - 0.1) < 0.01
    np.testing.assert_array_equal(m[np.isfinite(m)], x[np.isfinite(m)])
    e = noise.mke(x, seed=1)
    lej = noise.lej(x, seed=1)
    np.testing.assert_array_equal(e[np.isfinite(e)], lej[np.isfinite(e)])
    h = noise.hej(x, seed=2)
    assert np.abs(h - x).max() <= 0.5
    assert abs((np.abs(h - x) > 0.1).mean() - 0.08) < 0.01
    with pytest.raises(ValueError, match="unknown noise kind"):
        noise.corrupt(x, "gaussian")
    with pytest.raises(ValueError, match="unknown noise parameter"):
        noise.lej(x, jitter=5)


def test_swap_uses_names() -> None:
    x = walker(2000, 4)
    names = ["LKNE", "RKNE", "head", "root"]
    s = noise.swap(x, names=names, seed=0)
    swapped = np.all(s[:, 0] == x[:, 1], axis=1)
    assert swapped.any()
    np.testing.assert_array_equal(s[:, 2:], x[:, 2:])


def test_metrics_known_values() -> None:
    x = walker()
    est = x + np.array([0.003, 0.004, 0.0])
    s = metrics.score(est, x)
    assert s["mpjpe_mm"] == pytest.approx(5.0)
    assert s["mae_mm"] == pytest.approx(7.0 / 3.0)
    assert s["rmse_mm"] == pytest.approx(np.sqrt(25.0 / 3.0))
    assert abs(s["accel_mm_per_frame2"]) < 1e-6
    assert metrics.mpjpe(est, x) == pytest.approx(5.0)
    # MPJPE equals the numpy definition on random data.
    noisy = noise.lej(x, seed=9)
    ref = np.linalg.norm((noisy - x) * 1000, axis=2).mean()
    assert metrics.mpjpe(noisy, x) == pytest.approx(ref, rel=1e-12)
    acc_ref = np.linalg.norm(np.diff(noisy * 1000, 2, axis=0) - np.diff(x * 1000, 2, axis=0), axis=2).mean()
    assert metrics.accel_error(noisy, x) == pytest.approx(acc_ref, rel=1e-12)
    assert metrics.accel_error(noisy, x, rate=50.0) == pytest.approx(acc_ref * 2500, rel=1e-12)
    bl = metrics.bone_length_error(est * np.array([1.0, 1.0, 1.0]), x, bones=[(0, 1)])
    assert bl is not None and bl < 1e-9
    with pytest.raises(ValueError, match="shape"):
        metrics.score(x[:10], x)


def test_missing_estimate_lowers_coverage() -> None:
    x = walker(100, 3)
    est = x.copy()
    est[10, 1, 0] = np.nan
    s = metrics.score(est, x)
    assert s["coverage"] == pytest.approx(1 - 1 / 300)
    assert s["samples"] == 299


def test_return_flags_overloads_give_array_or_tuple_types(tmp_path: Path) -> None:
    """mypy sees ``return_flags=True`` as a ``(values, flags)`` tuple and the default as an array."""
    api = pytest.importorskip("mypy.api")
    snippet = (
        "import numpy as np\n"
        "import skelfilt\n"
        "x = np.zeros((100, 3))\n"
        "reveal_type(skelfilt.butterworth(x, fs=100.0, cutoff=5.0))\n"
        "reveal_type(skelfilt.savgol(x, window=5, order=2, return_flags=True))\n"
        "flag: bool = bool(x.size)\n"
        "reveal_type(skelfilt.kalman(x, fs=100.0, return_flags=flag))\n"
        "reveal_type(skelfilt.Pipeline.preset('kalman').run(x, rate=100.0, return_flags=True))\n"
        "reveal_type(skelfilt.Butterworth(fs=100.0, cutoff=5.0).update(x[0]))\n"
        "reveal_type(skelfilt.Butterworth(fs=100.0, cutoff=5.0).update(x[0], return_flags=True))\n"
    )
    path = tmp_path / "types_check.py"
    path.write_text(snippet)
    stdout, stderr, _ = api.run([os.fspath(path), "--no-incremental", "--follow-imports=silent"])
    revealed = [line.split("Revealed type is ", 1)[1] for line in stdout.splitlines() if "Revealed type" in line]
    assert len(revealed) == 6, stdout + stderr
    kinds = ["Union" if " | " in r else r.strip('"').split("[", 1)[0] for r in revealed]
    # Default and False: the array; True: the (values, uint8 flags) pair; a plain bool: either.
    assert kinds == ["numpy.ndarray", "tuple", "Union", "tuple", "numpy.ndarray", "tuple"], revealed
    assert all("unsignedinteger" in revealed[i] and "8Bit" in revealed[i] for i in (1, 3, 5)), revealed
    assert "float64" in revealed[0] and "float64" in revealed[4], revealed
