"""Pipelines: online equals offline, every function equals its TOML stage, flags, low-rank completion."""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Tuple

import numpy as np
import pytest

import skelfilt
from skelfilt.filters import stage_toml


def skeleton(t: int = 300, j: int = 5, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    time = np.arange(t)[:, None, None] / 100.0
    base = rng.normal(size=(1, j, 3))
    phase = np.arange(j * 3).reshape(1, j, 3)
    return base + 0.3 * np.sin(2 * np.pi * 1.1 * time + phase) + 0.01 * rng.normal(size=(t, j, 3))


CAUSAL = ["kalman", "kinect", "mediapipe"]


@pytest.mark.parametrize("preset", CAUSAL)
def test_online_update_loop_equals_offline_run(preset: str) -> None:
    x = skeleton()
    x[50:53, 2, :] = np.nan
    x[120, 0, 1] = 5.0
    p = skelfilt.Pipeline.preset(preset, rate=100.0)
    assert p.lookahead == 0
    frames, flags = zip(*(p.update(x[t]) for t in range(len(x))))
    off, off_flags = p.run(x, return_flags=True)
    np.testing.assert_array_equal(np.array(frames), off)
    np.testing.assert_array_equal(np.array(flags), off_flags)
    assert np.array(frames).shape == x.shape
    # The same through a Motion.
    refined = p.run(skelfilt.Motion(x, rate=100.0))
    np.testing.assert_array_equal(refined.positions, off)
    np.testing.assert_array_equal(refined.provenance, off_flags)
    # Reset starts over: the first frame of a new stream passes through.
    p.reset()
    first, _ = p.update(x[10])
    np.testing.assert_array_equal(first, x[10])


@pytest.mark.parametrize("preset", ["imm", "imm_smoother"])
def test_imm_presets_online_equal_offline_with_their_lookahead(preset: str) -> None:
    x = skeleton()
    x[50:53, 2, :] = np.nan
    x[120, 0, 1] = 5.0
    p = skelfilt.Pipeline.preset(preset, rate=100.0)
    lag = p.lookahead
    assert lag == (10 if preset == "imm_smoother" else 0)
    frames = np.array([p.update(x[t])[0] for t in range(len(x))])
    off = p.run(x)
    assert off.shape == x.shape
    # Online, the frame returned for input t describes frame t - lag; the first lag outputs are missing.
    assert np.isnan(frames[:lag]).all()
    np.testing.assert_array_equal(frames[lag:], off[: len(x) - lag])
    # The outlier at frame 120 is gated: the refined value stays near the track.
    assert abs(off[120, 0, 1] - x[119, 0, 1]) < 0.5


def test_explicit_timestamps_equal_the_rate_clock() -> None:
    x = skeleton(100)
    a = skelfilt.Pipeline.preset("mediapipe", rate=100.0)
    b = skelfilt.Pipeline.preset("mediapipe", rate=100.0)
    for t in range(100):
        va, _ = a.update(x[t])
        vb, _ = b.update(x[t], t * 10_000_000)
        np.testing.assert_array_equal(va, vb)
    # A repeated timestamp returns the previous output and is counted.
    again, _ = b.update(x[0], 99 * 10_000_000)
    np.testing.assert_array_equal(again, vb)
    assert b.stale_timestamps == 1


def test_offline_pipeline_reports_lookahead_and_refuses_update() -> None:
    p = skelfilt.Pipeline.preset("pose2sim", rate=100.0)
    assert p.lookahead is None
    assert p.kinds == ["fill", "butterworth"]
    with pytest.raises(ValueError, match="offline-only"):
        p.update(np.zeros((3, 3)))
    x = skeleton()
    x[40:45, 1] = np.nan
    out = p.run(x)
    assert np.isfinite(out).all()


def test_offline_imm_smoother_is_offline_only_and_beats_a_short_lag() -> None:
    rng = np.random.default_rng(3)
    clean = skeleton(400, seed=3)
    x = clean + rng.uniform(-0.05, 0.05, clean.shape)
    x[200:205, 1, :] = np.nan
    imm = '[[stage]]\nkind = "imm"\nmeasurement_std = 0.03\nbandwidths_hz = [2, 10]\n'
    offline = skelfilt.Pipeline.from_toml(imm + "offline = true\n", rate=100.0)
    assert offline.lookahead is None
    assert skelfilt.Pipeline.preset("imm_offline", rate=100.0).lookahead is None
    with pytest.raises(ValueError, match="offline"):
        offline.update(x[0])
    y, flags = offline.run(x, return_flags=True)
    fixed_lag = skelfilt.Pipeline.from_toml(imm + "lag = 1\n", rate=100.0).run(x)

    def error(a: np.ndarray) -> float:
        return float(np.nanmean(np.linalg.norm(a - clean, axis=-1)))

    assert error(y) < 0.8 * error(fixed_lag)
    assert error(fixed_lag) < 0.6 * error(x)
    # The gap is bridged and flagged filled (code 2); the measured samples are filtered (code 1).
    assert np.isfinite(y[200:205, 1]).all()
    assert (flags[200:205, 1] == 2).all()
    assert (flags[:200, 0] == 1).all()


def test_presets_are_listed() -> None:
    names = [n for n, _ in skelfilt.Pipeline.presets()]
    assert {"pose2sim", "biomech", "kinect", "mediapipe", "kalman", "imm", "imm_smoother", "imm_offline"} <= set(names)


BUTTER = {"cutoff_hz": 5.0, "order": 4, "zero_phase": True}
FUNCTIONS: List[Tuple[Callable[[np.ndarray], np.ndarray], str, Dict[str, Any]]] = [
    (lambda x: skelfilt.butterworth(x, fs=100.0, cutoff=5.0), "butterworth", BUTTER),
    (
        lambda x: skelfilt.butterworth(x, fs=100.0, cutoff=5.0, zero_phase=False, order=2),
        "butterworth",
        {"cutoff_hz": 5.0, "order": 2},
    ),
    (lambda x: skelfilt.savgol(x, window=9, order=2), "savgol", {"window": 9, "polyorder": 2, "centred": True}),
    (lambda x: skelfilt.one_euro(x, fs=100.0, beta=0.5), "one_euro", {"beta": 0.5}),
    (lambda x: skelfilt.kalman(x, fs=100.0), "kalman", {}),
    (lambda x: skelfilt.rts_smooth(x, fs=100.0, order=2), "rts", {"order": 2}),
    (lambda x: skelfilt.fill_gaps(x, fs=100.0), "fill", {}),
    (lambda x: skelfilt.hampel(x), "hampel", {}),
    (lambda x: skelfilt.gaussian(x, sigma=3.0), "gaussian", {"sigma_frames": 3.0}),
    (lambda x: skelfilt.sma(x, window=4), "sma", {"window": 4}),
    (lambda x: skelfilt.ema(x, alpha=0.3), "ema", {"alpha": 0.3}),
    (lambda x: skelfilt.holt(x, fs=100.0), "holt", {}),
    (lambda x: skelfilt.svt_complete(x), "svt", {}),
    (lambda x: skelfilt.svt_complete(x, noise=0.002), "svt", {"noise": 0.002}),
    (lambda x: skelfilt.soft_impute(x), "soft_impute", {}),
    (lambda x: skelfilt.rpca(x), "rpca", {}),
    (lambda x: skelfilt.truncated_svd(x, rank=3), "truncated_svd", {"rank": 3}),
    (lambda x: skelfilt.truncated_svd(x, rank=3, outliers=3.0), "truncated_svd", {"rank": 3, "outliers": 3.0}),
]


@pytest.mark.parametrize(
    ("function", "kind", "params"), FUNCTIONS, ids=[f"{k}{i}" for i, (_, k, _) in enumerate(FUNCTIONS)]
)
def test_function_equals_its_pipeline_stage(
    function: Callable[[np.ndarray], np.ndarray], kind: str, params: Dict[str, Any]
) -> None:
    x = skeleton(200, 4, seed=3)
    x[30:34, 1, :] = np.nan
    toml = "[[stage]]\n" + f'kind = "{kind}"\n' + "".join(
        f"{k} = {str(v).lower() if isinstance(v, bool) else v}\n" for k, v in params.items()
    )
    p = skelfilt.Pipeline.from_toml(toml)
    want = p.run(x, rate=100.0)
    got = function(x)
    assert got.shape == x.shape
    np.testing.assert_array_equal(got, want)
    assert not np.array_equal(np.nan_to_num(got), np.nan_to_num(x))
    # (T, D) input runs the same per-channel filter: columns of a complete (T, 12) array equal the skeleton's.
    if kind not in {"svt", "soft_impute", "rpca", "truncated_svd", "kalman", "rts"}:
        complete = skeleton(200, 4, seed=4)
        np.testing.assert_array_equal(function(complete.reshape(200, 12)), function(complete).reshape(200, 12))


def test_channels_with_gaps_do_not_disturb_each_other() -> None:
    import scipy.signal as ss

    x = skeleton(300, 1, seed=5)[:, 0, :2].copy()
    x[100:110, 0] = np.nan
    got = skelfilt.butterworth(x, fs=100.0, cutoff=6.0)
    sos = ss.butter(4, 6.0, fs=100.0, output="sos")
    np.testing.assert_allclose(got[:, 1], ss.sosfiltfilt(sos, x[:, 1]), atol=1e-9)
    np.testing.assert_allclose(got[:100, 0], ss.sosfiltfilt(sos, x[:100, 0]), atol=1e-9)
    assert np.isnan(got[100:110, 0]).all()


def test_hampel_rejects_a_spike_and_flags_it() -> None:
    rng = np.random.default_rng(11)
    x = np.sin(np.arange(300) / 10.0) + 0.05 * rng.normal(size=300)
    x[150] = 10.0
    out, flags = skelfilt.hampel(x, return_flags=True)
    assert flags[150] == 4
    assert out[150] == np.median(x[144:151])
    assert (flags == 4).mean() < 0.1
    np.testing.assert_array_equal(out[flags != 4], x[flags != 4])


def test_kalman_gate_rejects_outliers() -> None:
    x = skeleton(200, 2, seed=6)
    x[100, 0, 0] += 2.0
    out, flags = skelfilt.kalman(x, fs=100.0, gate_probability=0.999, return_flags=True)
    assert flags[100, 0, 0] == 4
    assert abs(out[100, 0, 0] - x[99, 0, 0]) < 0.1


def low_rank(t: int = 200, d: int = 12, rank: int = 2, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(t, rank)) @ rng.normal(size=(rank, d))


@pytest.mark.parametrize("method", ["svt", "soft", "tsvd"])
def test_low_rank_methods_complete_missing_entries(method: str) -> None:
    truth = low_rank()
    rng = np.random.default_rng(8)
    x = truth.copy()
    mask = rng.random(x.shape) < 0.2
    mask[0] = False
    x[mask] = np.nan
    if method == "svt":
        out = skelfilt.svt_complete(x)
    elif method == "soft":
        out = skelfilt.soft_impute(x, lambda_relative=1e-3)
    else:
        out = skelfilt.truncated_svd(x, rank=2)
    err = np.abs(out[mask] - truth[mask]).max()
    assert err < 0.05 * np.abs(truth).max(), err
    # A naive fill (column means) is much worse.
    naive = np.where(mask, np.nanmean(x, axis=0), x)
    assert np.abs(naive[mask] - truth[mask]).max() > 5 * err


def test_robust_truncated_svd_removes_outliers() -> None:
    # Robust PCA by alternating projections: sparse large errors on a low-rank matrix with small dense noise are
    # found and re-estimated; the plain truncated SVD spreads them over the fit.
    truth = low_rank(300, 60, seed=13)
    rng = np.random.default_rng(14)
    x = truth + 0.01 * np.abs(truth).max() * rng.uniform(-1, 1, truth.shape)
    spikes = rng.random(x.shape) < 0.05
    x[spikes] += np.abs(truth).max() * rng.choice([-1.0, 1.0], size=int(spikes.sum()))
    plain = skelfilt.truncated_svd(x, rank=2)
    robust = skelfilt.truncated_svd(x, rank=2, outliers=3.0)
    e_plain = np.sqrt(np.mean((plain - truth) ** 2))
    e_robust = np.sqrt(np.mean((robust - truth) ** 2))
    assert e_robust < 0.3 * e_plain, (e_robust, e_plain)
    with pytest.raises(ValueError, match="keep_observed"):
        skelfilt.truncated_svd(x, outliers=3.0, keep_observed=True)


def test_noisy_svt_denoises_observed_entries() -> None:
    # SVT for noisy data: with the true noise level (or the Gavish-Donoho estimate) the observed entries are
    # closer to the truth than the noisy input; exact SVT reproduces them.
    truth = low_rank(300, 60, seed=11)
    rng = np.random.default_rng(12)
    x = truth + 0.05 * rng.standard_normal(truth.shape)
    mask = rng.random(x.shape) < 0.2
    mask[0] = False
    x[mask] = np.nan
    seen = ~mask
    exact = skelfilt.svt_complete(x)
    noisy = skelfilt.svt_complete(x, noise=0.05, tolerance=1e-3)
    err = lambda y: float(np.sqrt(np.mean((y[seen] - truth[seen]) ** 2)))  # noqa: E731
    assert err(exact) > 0.9 * err(x)
    assert err(noisy) < 0.9 * err(exact)
    # The streaming operator takes the same keys; both at once is an error naming them.
    win = skelfilt.svt_complete(x, window=40, noise_gd=1.0)
    assert win.shape == x.shape and np.isfinite(win[40:]).all()
    with pytest.raises(ValueError, match="noise"):
        skelfilt.svt_complete(x, window=40, noise=0.05, noise_gd=1.0)


def test_accelerated_svt_gives_the_same_completion() -> None:
    # `accelerated=True`: the Nesterov-accelerated dual ascent, same fixed point as the paper's iteration.
    truth = low_rank(300, 60, seed=13)
    rng = np.random.default_rng(14)
    x = truth.copy()
    x[rng.random(x.shape) < 0.2] = np.nan
    plain = skelfilt.svt_complete(x, tolerance=1e-7, max_iterations=100_000)
    fast = skelfilt.svt_complete(x, tolerance=1e-7, max_iterations=100_000, accelerated=True)
    assert np.abs(fast - plain).max() < 1e-4 * np.abs(plain).max()
    # The streaming operator takes the key too, and the result follows the plain one's within its tolerance.
    win_plain = skelfilt.svt_complete(x, window=30, tolerance=1e-6, max_iterations=20_000)
    win_fast = skelfilt.svt_complete(x, window=30, tolerance=1e-6, max_iterations=20_000, accelerated=True)
    assert np.isfinite(win_fast[30:]).all()
    assert np.abs(win_fast[30:] - win_plain[30:]).max() < 1e-2 * np.abs(win_plain[30:]).max()
    with pytest.raises(ValueError, match="accelerated"):
        skelfilt._skelfilt._streaming_lowrank(
            x, method="soft_impute", window=30, lag=0, hankel_depth=1, max_iterations=10, tolerance=1e-3,
            accelerated=True,
        )


def test_rpca_removes_sparse_outliers() -> None:
    truth = low_rank(300, 60, seed=9)
    x = truth.copy()
    rng = np.random.default_rng(10)
    idx = rng.random(x.shape) < 0.03
    x[idx] += 20.0
    out = skelfilt.rpca(x)
    assert np.abs(out - truth).max() < 1e-3 * np.abs(x - truth).max()
    # The pipeline on the same data as (T, J, 3): the same matrix, the same answer.
    np.testing.assert_array_equal(skelfilt.rpca(x.reshape(300, 20, 3)).reshape(300, 60), out)


def test_stage_toml_formats_values() -> None:
    text = stage_toml("fill", method="pchip", max_gap=4, neighbours=None, keep=True, tol=1e-5)
    assert text == '[[stage]]\nkind = "fill"\nmethod = "pchip"\nmax_gap = 4\nkeep = true\ntol = 1e-05\n'


@pytest.mark.parametrize("method", ["svt", "soft_impute", "rpca"])
def test_windowed_low_rank_is_causal_and_completes(method: str) -> None:
    truth = low_rank(240, 30, rank=2, seed=12)
    rng = np.random.default_rng(13)
    x = truth.copy()
    mask = rng.random(x.shape) < 0.1
    x[mask] = np.nan
    run = {
        "svt": lambda a: skelfilt.svt_complete(a, window=40, return_flags=True),
        "soft_impute": lambda a: skelfilt.soft_impute(a, window=40, lambda_relative=1e-3, return_flags=True),
        "rpca": lambda a: skelfilt.rpca(a, window=40, return_flags=True),
    }[method]
    out, flags = run(x)
    assert out.shape == x.shape and flags.shape == x.shape
    # Causal: the first 100 outputs do not change when the rest of the recording is cut off.
    head, _ = run(x[:100])
    np.testing.assert_array_equal(head, out[:100])
    # Before the window fills, measurements pass through and gaps stay missing.
    np.testing.assert_array_equal(out[:39][~mask[:39]], x[:39][~mask[:39]])
    assert np.isnan(out[:39][mask[:39]]).all()
    # Once it is full, missing entries get low-rank estimates, flagged filled.
    late = mask.copy()
    late[:40] = False
    if method != "rpca":
        assert (flags[late] == 2).all()
        err = np.abs(out[late] - truth[late]).max()
        assert err < 0.1 * np.abs(truth).max(), err
    else:
        assert np.isfinite(out[late]).mean() > 0.99


def test_windowed_low_rank_lag_and_arguments() -> None:
    x = low_rank(120, 12, seed=14)
    causal = skelfilt.svt_complete(x, window=30)
    lagged = skelfilt.svt_complete(x, window=30, lag=5)
    assert lagged.shape == x.shape
    assert not np.array_equal(causal, lagged)
    with pytest.raises(ValueError, match="window="):
        skelfilt.svt_complete(x, lag=3)
    with pytest.raises(ValueError, match="window"):
        skelfilt.rpca(x, window=1)
    with pytest.raises(ValueError, match="not both"):
        skelfilt.svt_complete(x, window=10, tau=1.0, tau_relative=0.1)


def test_run_on_a_motion_refuses_array_arguments() -> None:
    m = skelfilt.Motion(skeleton(50), rate=100.0)
    p = skelfilt.Pipeline.preset("kalman")
    with pytest.raises(ValueError, match="for arrays"):
        p.run(m, rate=50.0)
    with pytest.raises(ValueError, match="for arrays"):
        p.run(m, return_flags=True)
    assert isinstance(p.run(m), skelfilt.Motion)


def test_online_ppca_stage_denoises_fills_and_runs_online_as_offline() -> None:
    rng = np.random.default_rng(5)
    clean = skeleton(400, j=8, seed=5)
    x = clean + rng.uniform(-0.05, 0.05, clean.shape)
    x[200:210, 3, :] = np.nan
    p = skelfilt.Pipeline.from_toml('[[stage]]\nkind = "online_ppca"\n', rate=100.0)
    assert p.lookahead == 0
    y, flags = p.run(x, return_flags=True)
    frames, online_flags = zip(*(p.update(x[t]) for t in range(len(x))))
    np.testing.assert_array_equal(np.array(frames), y)
    np.testing.assert_array_equal(np.array(online_flags), flags)

    def error(a: np.ndarray) -> float:
        return float(np.nanmean(np.linalg.norm(a[20:] - clean[20:], axis=-1)))

    assert error(y) < 0.8 * error(x)
    # The gap is filled from the other points (code 2), its error near the measured points' noise.
    assert (flags[200:210, 3] == 2).all()
    assert float(np.linalg.norm(y[200:210, 3] - clean[200:210, 3], axis=-1).mean()) < 0.1
