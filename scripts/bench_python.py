#!/usr/bin/env python3
"""Side-by-side timings of the Python package against scipy, filterpy, OneEuroFilter, numpy and fancyimpute.

Every pair runs in this one process on the same data (a real recording from $SKELFILT_DATA), each timed with
timeit (best of `--repeat` runs), and the outputs of each pair are compared. Writes docs/benchmarks-python.md.

Usage (scripts/test-python.sh installs a dev-profile wheel into target/py-venv; time a release wheel):
    target/py-venv/bin/maturin build --release -m crates/pyfilt/Cargo.toml -o target/wheels-release
    target/py-venv/bin/pip install --force-reinstall --no-deps target/wheels-release/skelfilt-*.whl
    target/py-venv/bin/pip install OneEuroFilter fancyimpute 'scikit-learn<1.8'   # fancyimpute 0.7 needs < 1.8
    target/py-venv/bin/python scripts/bench_python.py [--repeat 5] [--out docs/benchmarks-python.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import timeit
from pathlib import Path
from typing import Callable, List, Tuple

import numpy as np
import scipy
import scipy.signal as ss
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from OneEuroFilter import OneEuroFilter

import skelfilt

ROOT = Path(__file__).resolve().parents[1]
RECORDING = "clean/cmu_01_01_joints.trc"


def best(f: Callable[[], object], repeat: int) -> float:
    """Best wall time of `repeat` calls of `f`, seconds."""
    return min(timeit.repeat(f, number=1, repeat=repeat))


def pair(
    reference: Callable[[], object], ours: Callable[[], object], repeat_ref: int, repeat_ours: int
) -> Tuple[float, float, float]:
    """Best wall times (seconds) of the reference and of skelfilt, timed alternately (one run of each per round)
    so that both see the same machine load, and the largest absolute difference between their outputs (of the
    last timed runs, compared entry by entry in C order, so a `(T, J, 3)` result matches a `(T, 3J)` one)."""
    t_ref, t_ours = [], []
    last = {}

    def keep(name: str, f: Callable[[], object]) -> Callable[[], None]:
        def run() -> None:
            last[name] = f()

        return run

    run_ref, run_ours = keep("ref", reference), keep("ours", ours)
    for i in range(max(repeat_ref, repeat_ours)):
        if i < repeat_ref:
            t_ref.append(best(run_ref, 1))
        if i < repeat_ours:
            t_ours.append(best(run_ours, 1))
    diff = np.abs(np.asarray(last["ref"]).reshape(-1) - np.asarray(last["ours"]).reshape(-1)).max()
    return min(t_ref), min(t_ours), float(diff)


def numpy_soft_impute(x: np.ndarray, lam: float, max_iterations: int, tolerance: float) -> np.ndarray:
    """SoftImpute (Mazumder, Hastie & Tibshirani 2010) in numpy: Z <- S_lam(P_obs(X) + P_miss(Z))."""
    observed = ~np.isnan(x)
    filled = np.where(observed, x, 0.0)
    z = filled.copy()
    for _ in range(max_iterations):
        u, s, vt = np.linalg.svd(np.where(observed, x, z), full_matrices=False)
        z_new = (u * np.maximum(s - lam, 0.0)) @ vt
        change = float(np.linalg.norm(z_new - z)) ** 2 / max(float(np.linalg.norm(z)) ** 2, 1e-300)
        z = z_new
        if change < tolerance:
            break
    return z


def numpy_svt(x: np.ndarray, max_iterations: int, tolerance: float) -> np.ndarray:
    """SVT (Cai, Candes & Shen 2010, Algorithm 1, kicking start of section 5.1.2) in numpy, skelfilt's defaults:
    tau = ||P_Omega(M)||_F, delta = 1.2 m n / |Omega|, stop when ||P_Omega(X - M)||_F / ||P_Omega(M)||_F < tol."""
    observed = ~np.isnan(x)
    pm = np.where(observed, x, 0.0)
    norm_pm = float(np.linalg.norm(pm))
    tau = norm_pm
    delta = 1.2 * x.size / observed.sum()
    y = np.ceil(tau / (delta * np.linalg.norm(pm, 2))) * delta * pm
    for _ in range(max_iterations):
        u, s, vt = np.linalg.svd(y, full_matrices=False)
        xk = (u * np.maximum(s - tau, 0.0)) @ vt
        r = np.where(observed, pm - xk, 0.0)
        if float(np.linalg.norm(r)) / norm_pm < tolerance:
            break
        y += delta * r
    return xk


def numpy_rpca(d: np.ndarray, rho: float, max_iterations: int, tolerance: float) -> np.ndarray:
    """Robust PCA by the inexact ALM of Lin, Chen & Ma (2010), Algorithm 5 (A, then E), in numpy with skelfilt's
    defaults: lambda = 1 / sqrt(max(m, n)), mu_0 = 1.25 / ||D||_2, mu capped at 1e7 mu_0; returns A."""
    lam = 1.0 / np.sqrt(max(d.shape))
    spectral = float(np.linalg.norm(d, 2))
    y = d / max(spectral, float(np.abs(d).max()) / lam)
    e = np.zeros_like(d)
    mu = 1.25 / spectral
    mu_max = mu * 1e7
    d_norm = float(np.linalg.norm(d))
    for _ in range(max_iterations):
        u, s, vt = np.linalg.svd(d - e + y / mu, full_matrices=False)
        a = (u * np.maximum(s - 1.0 / mu, 0.0)) @ vt
        t = d - a + y / mu
        e = np.sign(t) * np.maximum(np.abs(t) - lam / mu, 0.0)
        z = d - a - e
        y += mu * z
        if float(np.linalg.norm(z)) / d_norm < tolerance:
            break
        mu = min(mu * rho, mu_max)
    return a


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks-python.md")
    args = ap.parse_args()
    data = Path(os.environ.get("SKELFILT_DATA", ROOT.parent / "shared" / "data"))
    motion = skelfilt.read(data / RECORDING).to_units("m")
    x = motion.positions
    fs = float(motion.rate or 120.0)
    if not np.isfinite(x).all():
        x = np.asarray(skelfilt.fill_gaps(x, max_gap=10_000, edges="hold"))
    frames, points, _ = x.shape
    flat = np.ascontiguousarray(x.reshape(frames, -1))
    channels = flat.shape[1]
    rows: List[Tuple[str, str, float, float, float]] = []

    def add(task: str, reference: str, t_ref: float, t_ours: float, diff: float) -> None:
        rows.append((task, reference, t_ref, t_ours, diff))
        print(f"{task:45s} {reference:38s} {t_ref * 1e3:10.2f} ms {t_ours * 1e3:10.2f} ms  x{t_ref / t_ours:7.1f}")

    # Butterworth, causal, frame by frame.
    sos = ss.butter(2, 6.0, fs=fs, output="sos")
    zi0 = ss.sosfilt_zi(sos)[:, :, None] * flat[0][None, None, :]

    def scipy_online() -> np.ndarray:
        zi = zi0.copy()
        out = np.empty_like(flat)
        for t in range(frames):
            y, zi = ss.sosfilt(sos, flat[t : t + 1], axis=0, zi=zi)
            out[t] = y[0]
        return out

    def ours_online_out() -> np.ndarray:
        f = skelfilt.Butterworth(fs=fs, cutoff=6.0, order=2)
        out = np.empty_like(x)
        for t in range(frames):
            f.update(x[t], out=out[t])
        return out.reshape(frames, -1)

    def ours_online_new() -> np.ndarray:
        f = skelfilt.Butterworth(fs=fs, cutoff=6.0, order=2)
        out = np.empty_like(x)
        for t in range(frames):
            out[t] = f.update(x[t])
        return out.reshape(frames, -1)

    toml = '[[stage]]\nkind = "butterworth"\ncutoff_hz = 6.0\norder = 2\n'

    def ours_online_pipeline() -> np.ndarray:
        p = skelfilt.Pipeline.from_toml(toml, rate=fs)
        out = np.empty_like(x)
        for t in range(frames):
            out[t] = p.update(x[t])[0]
        return out.reshape(frames, -1)

    for api, ours in [
        ("`Butterworth.update(frame, out=...)`", ours_online_out),
        ("`Butterworth.update(frame)`", ours_online_new),
        ("`Pipeline.update(frame)`", ours_online_pipeline),
    ]:
        add(
            f"Butterworth causal, online, {frames} frames x {points} points: {api}",
            "scipy sosfilt per frame, carried zi",
            *pair(scipy_online, ours, args.repeat, args.repeat),
        )

    # Butterworth, zero phase, offline.
    sos4 = ss.butter(4, 6.0, fs=fs, output="sos")
    add(
        f"Butterworth zero-phase, offline, {frames} x {channels}",
        "scipy sosfiltfilt",
        *pair(
            lambda: ss.sosfiltfilt(sos4, flat, axis=0),
            lambda: skelfilt.butterworth(x, fs=fs, cutoff=6.0, order=4),
            args.repeat,
            args.repeat,
        ),
    )

    # Savitzky-Golay, offline.
    add(
        f"Savitzky-Golay w=15 p=3, offline, {frames} x {channels}",
        "scipy savgol_filter(mode='interp')",
        *pair(
            lambda: ss.savgol_filter(flat, 15, 3, axis=0, mode="interp"),
            lambda: skelfilt.savgol(x, window=15, order=3),
            args.repeat,
            args.repeat,
        ),
    )
    add(
        f"Savitzky-Golay velocity w=15 p=3, offline, {frames} x {channels}",
        "scipy savgol_filter(deriv=1)",
        *pair(
            lambda: ss.savgol_filter(flat, 15, 3, deriv=1, delta=1 / fs, axis=0),
            lambda: skelfilt.savgol(x, window=15, order=3, deriv=1, fs=fs),
            args.repeat,
            args.repeat,
        ),
    )

    # Kalman, constant velocity, online, per channel (filterpy is one filter per channel).
    kframes = min(frames, 600)  # filterpy takes about 3 ms a frame here
    q, std = 5.0, 0.01
    dt = 1.0 / fs

    def filterpy_online() -> np.ndarray:
        filters = []
        for c in range(channels):
            kf = KalmanFilter(dim_x=2, dim_z=1)
            kf.F = np.array([[1.0, dt], [0.0, 1.0]])
            kf.H = np.array([[1.0, 0.0]])
            kf.Q = Q_continuous_white_noise(2, dt, q)
            kf.R = np.array([[std * std]])
            kf.x = np.array([[flat[0, c]], [0.0]])
            kf.P = np.diag([std * std, 2 * std * std / 0.01**2])
            filters.append(kf)
        out = np.empty((kframes, channels))
        out[0] = flat[0]
        for t in range(1, kframes):
            for c, kf in enumerate(filters):
                kf.predict()
                kf.update(flat[t, c])
                out[t, c] = kf.x[0, 0]
        return out

    def ours_kalman() -> np.ndarray:
        k = skelfilt.Kalman(fs=fs, process_noise=q, measurement_std=std)
        return np.array([k.update(x[t])[0] for t in range(kframes)]).reshape(kframes, -1)

    add(
        f"Kalman CV, online, {kframes} frames x {channels} channels",
        "filterpy KalmanFilter per channel",
        *pair(filterpy_online, ours_kalman, max(1, args.repeat // 2), args.repeat),
    )

    # One Euro, online.
    def package_one_euro() -> np.ndarray:
        filters = [OneEuroFilter(fs, mincutoff=1.0, beta=0.1, dcutoff=1.0) for _ in range(channels)]
        out = np.empty_like(flat)
        for t in range(frames):
            ts = t / fs
            row = flat[t]
            for c, f in enumerate(filters):
                out[t, c] = f(row[c], ts)
        return out

    def ours_one_euro() -> np.ndarray:
        f = skelfilt.OneEuro(fs=fs, min_cutoff=1.0, beta=0.1)
        return np.array([f.update(x[t])[0] for t in range(frames)]).reshape(frames, -1)

    add(
        f"One Euro, online, {frames} frames x {channels} channels",
        "OneEuroFilter (PyPI) per channel",
        *pair(package_one_euro, ours_one_euro, args.repeat, args.repeat),
    )

    # SoftImpute, offline, 10 % missing.
    rng = np.random.default_rng(0)
    holes = flat.copy()
    holes[1:][rng.random(holes[1:].shape) < 0.1] = np.nan
    lam = 0.01 * float(np.linalg.norm(np.nan_to_num(holes)))
    add(
        f"SoftImpute, 10 % missing, {frames} x {channels}",
        "numpy SoftImpute (same lambda, tol)",
        *pair(
            lambda: numpy_soft_impute(holes, lam, 1000, 1e-9),
            lambda: skelfilt.soft_impute(holes),
            max(1, args.repeat // 2),
            args.repeat,
        ),
    )

    # SVT and robust PCA on the first 400 frames (one full SVD per iteration; SVT takes hundreds of iterations,
    # so numpy's SVT is timed once).
    short = flat[:400]
    svt_holes = short.copy()
    svt_holes[1:][rng.random(svt_holes[1:].shape) < 0.2] = np.nan
    add(
        f"SVT completion, 20 % missing, {short.shape[0]} x {channels}",
        "numpy SVT (same tau, step, tol)",
        *pair(
            lambda: numpy_svt(svt_holes, 2000, 1e-3),
            lambda: skelfilt.svt_complete(svt_holes, tolerance=1e-3),
            1,
            max(1, args.repeat // 2),
        ),
    )
    add(
        f"SVT completion, 20 % missing, {short.shape[0]} x {channels}, skelfilt accelerated",
        "numpy SVT (same tau, kick, tol; its step)",
        *pair(
            lambda: numpy_svt(svt_holes, 2000, 1e-3),
            lambda: skelfilt.svt_complete(svt_holes, tolerance=1e-3, accelerated=True),
            1,
            max(1, args.repeat // 2),
        ),
    )
    corrupted = short.copy()
    spikes = rng.random(corrupted.shape) < 0.05
    corrupted[spikes] += rng.choice([-1.0, 1.0], spikes.sum()) * rng.uniform(0.05, 0.1, spikes.sum())
    add(
        f"Robust PCA, 5 % outliers, {short.shape[0]} x {channels}",
        "numpy inexact ALM (same lambda, mu, rho, tol)",
        *pair(
            lambda: numpy_rpca(corrupted, 1.5, 1000, 1e-7),
            lambda: skelfilt.rpca(corrupted),
            max(1, args.repeat // 2),
            args.repeat,
        ),
    )

    # The same input through fancyimpute's SoftImpute (full SVDs, zero start, the same lambda), if installed. Both
    # run to the fixed point here (the rows above stop early, at a relative change of 3e-5, about 0.8 mm from it):
    # fancyimpute until its missing entries change by less than 1e-9 of their norm, skelfilt until the squared
    # relative change is below 1e-18; both keep the observed entries.
    try:
        import warnings

        import fancyimpute  # type: ignore[import-not-found]
    except ImportError:
        print("fancyimpute not installed: no fancyimpute row (pip install fancyimpute 'scikit-learn<1.8')")
    else:

        def fancy() -> np.ndarray:
            solver = fancyimpute.SoftImpute(
                shrinkage_value=lam, convergence_threshold=1e-9, max_iters=20_000, init_fill_method="zero", verbose=False
            )
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)  # sklearn's force_all_finite rename
                return np.asarray(solver.fit_transform(holes.copy()))

        def ours_converged() -> np.ndarray:
            return np.asarray(
                skelfilt.soft_impute(holes, lambda_=lam, max_iterations=20_000, tolerance=1e-18, keep_observed=True)
            )

        add(
            f"SoftImpute to convergence, 10 % missing, {frames} x {channels}",
            f"fancyimpute {fancyimpute.__version__} SoftImpute (same lambda)",
            *pair(fancy, ours_converged, max(1, args.repeat // 2), args.repeat),
        )

    lines = [
        "# Python benchmarks: skelfilt against scipy, filterpy, OneEuroFilter, numpy and fancyimpute",
        "",
        "Generated by `scripts/bench_python.py` (timeit, best of "
        f"{args.repeat} runs; every pair measured side by side in one process on the same data, the reference and "
        "skelfilt timed alternately so that both see the same machine load). Input: "
        f"`{RECORDING}` from `$SKELFILT_DATA` (in metres), {frames} frames x {points} points at {fs:g} Hz. "
        "Online rows feed one frame per call from Python (a `(J, 3)` array to skelfilt, one value per channel to the per-channel "
        "reference filters); offline rows filter the whole `(T, J, 3)` array (the reference gets `(T, 3J)`).",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}, skelfilt {skelfilt.__version__}.",
        "",
        "| task | reference | reference (ms) | skelfilt (ms) | speed-up | max abs difference |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for task, ref, t_ref, t_ours, diff in rows:
        speed = t_ref / t_ours
        lines.append(f"| {task} | {ref} | {t_ref * 1e3:.2f} | {t_ours * 1e3:.2f} | {speed:.1f}x | {diff:.2e} |")
    lines += [
        "",
        "Notes:",
        "- The differences are outputs of the pair on the same input: the parity tests in `crates/pyfilt/tests` "
        "assert the exact tolerances (1e-9 against scipy and filterpy, 1e-4 against the casiez One Euro reference).",
        "- SoftImpute: both stop at a relative change of 1e-9 with lambda = 0.01 x the Frobenius norm of the "
        "observed data; the numpy version uses full SVDs, skelfilt its faer workspace. That rule stops about 0.8 mm "
        "from the fixed point (the iteration converges linearly). The fancyimpute row runs both to the fixed point: "
        "fancyimpute's `SoftImpute` (the same iteration with full numpy SVDs from a zero start) until the missing "
        "entries change by less than 1e-9 of their norm, skelfilt (`lambda_`, `tolerance=1e-18`, "
        "`keep_observed=True`) until the squared relative change is below 1e-18; both return the observed entries "
        "unchanged.",
        "- SVT and robust PCA rows: the first 400 frames. SVT: 20 % of the entries removed, skelfilt's defaults "
        "(tau = the Frobenius norm of the observed entries, step 1.2 m n / |Omega|, the kicking start) with the "
        "tolerance 1e-3 on ||P_Omega(X - M)||_F / ||P_Omega(M)||_F (at 1e-4 the plain iteration, numpy's and "
        "skelfilt's, does not converge within 2000 iterations on data in metres); numpy's is timed once (tens of "
        "seconds). The accelerated row runs skelfilt's "
        "Nesterov-accelerated iteration (`accelerated=True`, step 1, restart) against the same plain numpy SVT: both "
        "stop at the same tolerance on the same problem, so the completions agree only to what that tolerance "
        "allows (the difference column), not to rounding. Robust PCA: 5 % of the entries "
        "moved by +-U(5, 10) cm; the inexact ALM of Lin, Chen & Ma (2010, Algorithm 5) with lambda = "
        "1 / sqrt(max(m, n)), mu_0 = 1.25 / ||D||_2, rho = 1.5, tolerance 1e-7; the low-rank part is compared.",
        "- Online Butterworth rows: every call filters one `(31, 3)` frame (93 channels, order 2, carried state, "
        "steady-state start); the Python loop and the frame indexing `x[t]` are inside both timings. "
        "`Butterworth.update(frame, out=...)` is the lean path: the frame is read in place, the result written "
        "into the caller's array, no flags built and nothing allocated in Rust; `Butterworth.update(frame)` "
        "returns a new array per call; `Pipeline.update` is the general online pipeline (any stages, values and "
        "flags every call). Each skelfilt loop stores its outputs in a preallocated `(T, J, 3)` array. The reference "
        "is `scipy.signal.sosfilt` on a `(1, 93)` slice with the state `zi` carried from call to call. The ratio "
        "moves with the machine's load (scipy's per-call cost grows faster under load than skelfilt's): on this "
        "shared machine it measured from about 45x (lightly loaded) to 70x (busy) for the `out=` path.",
        "- Offline Butterworth and Savitzky-Golay rows: on complete (NaN-free) input `skelfilt.butterworth` "
        "(zero-phase) and `skelfilt.savgol` take a direct path that filters all channels of the `(T, J, 3)` "
        "array at once, frame by frame (channel-parallel recursions and dot products), with the GIL released; "
        "its values are bit-identical to the pipeline path (asserted in `crates/pyfilt/tests/test_parity.py`). "
        "Input with gaps runs the full pipeline stage (a `Motion`, segments at the gaps, gap fill, flags and a "
        "report), which is slower. scipy filters the `(T, 93)` array along axis 0.",
        "- Kalman and One Euro rows: the reference filters are pure Python, one object per channel, so their "
        "per-call cost dominates; skelfilt runs them through `Pipeline.update` (`skelfilt.Kalman`, "
        "`skelfilt.OneEuro`).",
        "- The machine is shared with other builds: ratios, not absolute times, are the result.",
        "",
    ]
    args.out.write_text("\n".join(lines))
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
