"""Offline filters over whole arrays, and online filter objects.

Every function builds the one-stage pipeline of the Rust library (``kind = "..."`` with the same parameter names
and defaults) and runs it, so ``skelfilt.butterworth(x, fs=100, cutoff=6)`` equals the TOML stage
``{kind = "butterworth", cutoff_hz = 6, order = 4, zero_phase = true}`` on the same data. Arrays have time on axis 0
and shape ``(T,)``, ``(T, D)`` or ``(T, J, 3)``; ``NaN`` marks a missing sample. Each function returns an array of
the input's shape, or ``(values, flags)`` with ``return_flags=True`` (uint8 provenance codes: 0 measured,
1 filtered, 2 filled, 3 predicted, 4 rejected, 5 missing).

Online objects filter one frame per ``update`` call: ``Butterworth`` (compiled, with ``out=`` to fill an array in
place and flags only with ``return_flags=True``), ``OneEuro`` and ``Kalman`` (one-stage online pipelines).

Lengths (``measurement_std``, noise levels) are in metres: give ``units="mm"`` for millimetre data. ``max_gap`` is
in frames.
"""

from __future__ import annotations

import json
import math
import warnings
from typing import Any, Dict, Literal, Mapping, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

from . import _skelfilt
from ._skelfilt import Butterworth, Pipeline

__all__ = [
    "butterworth",
    "savgol",
    "one_euro",
    "kalman",
    "rts_smooth",
    "fill_gaps",
    "hampel",
    "gaussian",
    "sma",
    "ema",
    "holt",
    "svt_complete",
    "soft_impute",
    "rpca",
    "truncated_svd",
    "stage_toml",
    "Butterworth",
    "OneEuro",
    "Kalman",
]

Array = npt.NDArray[np.float64]
Flags = npt.NDArray[np.uint8]
Result = Union[Array, Tuple[Array, Flags]]
Timestamps = Optional[Union[Sequence[int], npt.NDArray[np.int64]]]
AdaptiveNoise = Union[bool, Mapping[str, float]]


def _toml_value(key: str, value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, Mapping):
        items = ", ".join(f"{k} = {_toml_value(f'{key}.{k}', v)}" for k, v in value.items() if v is not None)
        return "{ " + items + " }" if items else "{}"
    raise TypeError(f"{key}: expected a number, bool, string or mapping, got {type(value).__name__}")


def stage_toml(kind: str, **params: Any) -> str:
    """The TOML text of a one-stage pipeline: ``kind`` and the parameters that are not ``None``."""
    lines = ["[[stage]]", f"kind = {json.dumps(kind)}"]
    lines += [f"{k} = {_toml_value(k, v)}" for k, v in params.items() if v is not None]
    return "\n".join(lines) + "\n"


def _run(
    x: npt.ArrayLike,
    kind: str,
    params: Dict[str, Any],
    *,
    fs: Optional[float],
    timestamps: Timestamps = None,
    units: str = "m",
    return_flags: bool,
) -> Result:
    pipeline = Pipeline.from_toml(stage_toml(kind, **params), units=units)
    ts = None if timestamps is None else [int(t) for t in np.asarray(timestamps, dtype=np.int64)]
    rate = 1.0 if fs is None and ts is None else fs
    out: Result = pipeline.run(x, rate=rate, timestamps=ts, return_flags=return_flags)
    return out


def _opt_float(v: Optional[float]) -> Optional[float]:
    return None if v is None else float(v)


@overload
def butterworth(
    x: npt.ArrayLike,
    *,
    fs: float,
    cutoff: float,
    order: int = 4,
    zero_phase: bool = True,
    max_gap: Optional[int] = None,
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def butterworth(
    x: npt.ArrayLike,
    *,
    fs: float,
    cutoff: float,
    order: int = 4,
    zero_phase: bool = True,
    max_gap: Optional[int] = None,
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def butterworth(
    x: npt.ArrayLike,
    *,
    fs: float,
    cutoff: float,
    order: int = 4,
    zero_phase: bool = True,
    max_gap: Optional[int] = None,
    return_flags: bool,
) -> Result: ...
def butterworth(
    x: npt.ArrayLike,
    *,
    fs: float,
    cutoff: float,
    order: int = 4,
    zero_phase: bool = True,
    max_gap: Optional[int] = None,
    return_flags: bool = False,
) -> Result:
    """Butterworth low-pass of design ``order`` at ``cutoff`` Hz.

    ``zero_phase=True`` runs it forward and backward (``scipy.signal.sosfiltfilt``, odd padding) over each
    segment; gaps up to ``max_gap`` frames (default 0) are filled (cubic) and filtered through. ``zero_phase=False``
    is the causal filter (``scipy.signal.sosfilt`` from ``sosfilt_zi(sos) * x[0]``), bridging gaps up to
    ``max_gap`` frames (default 10)."""
    if zero_phase:
        # Complete data: one call over all channels; data with gaps (or bad parameters) go through the pipeline.
        complete = _skelfilt._butterworth_complete(
            x, fs=float(fs), cutoff=float(cutoff), order=order, return_flags=return_flags
        )
        if complete is not None:
            return complete
    params = {"cutoff_hz": float(cutoff), "order": order, "zero_phase": zero_phase, "max_gap": max_gap}
    return _run(x, "butterworth", params, fs=float(fs), return_flags=return_flags)


@overload
def savgol(
    x: npt.ArrayLike,
    *,
    window: int,
    order: int,
    deriv: int = 0,
    fs: Optional[float] = None,
    max_gap: int = 0,
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def savgol(
    x: npt.ArrayLike,
    *,
    window: int,
    order: int,
    deriv: int = 0,
    fs: Optional[float] = None,
    max_gap: int = 0,
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def savgol(
    x: npt.ArrayLike,
    *,
    window: int,
    order: int,
    deriv: int = 0,
    fs: Optional[float] = None,
    max_gap: int = 0,
    return_flags: bool,
) -> Result: ...
def savgol(
    x: npt.ArrayLike,
    *,
    window: int,
    order: int,
    deriv: int = 0,
    fs: Optional[float] = None,
    max_gap: int = 0,
    return_flags: bool = False,
) -> Result:
    """Centred Savitzky-Golay smoothing (``scipy.signal.savgol_filter(x, window, order, deriv, delta=1/fs,
    axis=0, mode='interp')``) over each segment; gaps up to ``max_gap`` frames are filled (cubic) first.
    Derivatives are per second when ``fs`` is given, per frame otherwise."""
    rate = 1.0 if fs is None else float(fs)
    complete = _skelfilt._savgol_complete(
        x, window=window, polyorder=order, deriv=deriv, fs=rate, return_flags=return_flags
    )
    if complete is not None:
        return complete
    if deriv == 0:
        params = {"window": window, "polyorder": order, "centred": True, "max_gap": max_gap}
        return _run(x, "savgol", params, fs=rate, return_flags=return_flags)
    values, flags = _skelfilt._savgol_segments(
        x, window=window, polyorder=order, deriv=deriv, fs=rate, max_gap=max_gap
    )
    return (values, flags) if return_flags else values


@overload
def one_euro(
    x: npt.ArrayLike,
    *,
    fs: Optional[float] = None,
    timestamps: Timestamps = None,
    min_cutoff: float = 1.0,
    beta: float = 0.0,
    d_cutoff: float = 1.0,
    max_gap: Optional[int] = None,
    units: str = "m",
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def one_euro(
    x: npt.ArrayLike,
    *,
    fs: Optional[float] = None,
    timestamps: Timestamps = None,
    min_cutoff: float = 1.0,
    beta: float = 0.0,
    d_cutoff: float = 1.0,
    max_gap: Optional[int] = None,
    units: str = "m",
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def one_euro(
    x: npt.ArrayLike,
    *,
    fs: Optional[float] = None,
    timestamps: Timestamps = None,
    min_cutoff: float = 1.0,
    beta: float = 0.0,
    d_cutoff: float = 1.0,
    max_gap: Optional[int] = None,
    units: str = "m",
    return_flags: bool,
) -> Result: ...
def one_euro(
    x: npt.ArrayLike,
    *,
    fs: Optional[float] = None,
    timestamps: Timestamps = None,
    min_cutoff: float = 1.0,
    beta: float = 0.0,
    d_cutoff: float = 1.0,
    max_gap: Optional[int] = None,
    units: str = "m",
    return_flags: bool = False,
) -> Result:
    """One Euro filter (Casiez et al. 2012), causal, at rate ``fs`` or at ``timestamps`` (int64 ns per frame).
    ``beta`` is per metre per second (``units`` converts millimetre data)."""
    if fs is None and timestamps is None:
        raise ValueError("one_euro: give fs= (Hz) or timestamps= (int64 ns)")
    params = {
        "min_cutoff": float(min_cutoff),
        "beta": float(beta),
        "d_cutoff": float(d_cutoff),
        "max_gap": max_gap,
    }
    return _run(
        x, "one_euro", params, fs=_opt_float(fs), timestamps=timestamps, units=units, return_flags=return_flags
    )


def _kalman_params(
    order: int,
    measurement_std: float,
    bandwidth_hz: float,
    process_noise: Optional[float],
    gate_probability: Optional[float],
    huber: bool,
    max_rejections: int,
    max_gap: Optional[int],
    adaptive_noise: AdaptiveNoise = False,
) -> Dict[str, Any]:
    if adaptive_noise is True:
        adaptive: Optional[Mapping[str, float]] = {}
    elif adaptive_noise is False:
        adaptive = None
    else:
        adaptive = {k: float(v) if k != "warmup" else int(v) for k, v in adaptive_noise.items()}
    return {
        "order": order,
        "measurement_std": float(measurement_std),
        "bandwidth_hz": float(bandwidth_hz),
        "process_noise": _opt_float(process_noise),
        "gate_probability": _opt_float(gate_probability),
        "huber": huber,
        "max_rejections": max_rejections,
        "max_gap": max_gap,
        "adaptive_noise": adaptive,
    }


@overload
def kalman(
    x: npt.ArrayLike,
    *,
    fs: float,
    order: int = 1,
    measurement_std: float = 0.01,
    bandwidth_hz: float = 6.0,
    process_noise: Optional[float] = None,
    gate_probability: Optional[float] = None,
    huber: bool = True,
    max_rejections: int = 5,
    max_gap: Optional[int] = None,
    adaptive_noise: AdaptiveNoise = False,
    timestamps: Timestamps = None,
    units: str = "m",
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def kalman(
    x: npt.ArrayLike,
    *,
    fs: float,
    order: int = 1,
    measurement_std: float = 0.01,
    bandwidth_hz: float = 6.0,
    process_noise: Optional[float] = None,
    gate_probability: Optional[float] = None,
    huber: bool = True,
    max_rejections: int = 5,
    max_gap: Optional[int] = None,
    adaptive_noise: AdaptiveNoise = False,
    timestamps: Timestamps = None,
    units: str = "m",
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def kalman(
    x: npt.ArrayLike,
    *,
    fs: float,
    order: int = 1,
    measurement_std: float = 0.01,
    bandwidth_hz: float = 6.0,
    process_noise: Optional[float] = None,
    gate_probability: Optional[float] = None,
    huber: bool = True,
    max_rejections: int = 5,
    max_gap: Optional[int] = None,
    adaptive_noise: AdaptiveNoise = False,
    timestamps: Timestamps = None,
    units: str = "m",
    return_flags: bool,
) -> Result: ...
def kalman(
    x: npt.ArrayLike,
    *,
    fs: float,
    order: int = 1,
    measurement_std: float = 0.01,
    bandwidth_hz: float = 6.0,
    process_noise: Optional[float] = None,
    gate_probability: Optional[float] = None,
    huber: bool = True,
    max_rejections: int = 5,
    max_gap: Optional[int] = None,
    adaptive_noise: AdaptiveNoise = False,
    timestamps: Timestamps = None,
    units: str = "m",
    return_flags: bool = False,
) -> Result:
    """Causal Kalman filter per point: order 0 (random walk), 1 (constant velocity) or 2 (constant
    acceleration), continuous white-noise model of spectral density ``process_noise`` (m^2 / s^(2 order + 1)),
    or chosen from ``measurement_std`` (m) and ``bandwidth_hz``. ``gate_probability`` adds a chi-square gate.
    ``adaptive_noise=True`` (or a mapping of ``forgetting``, ``warmup``, ``min_std``, ``max_std``) learns each
    coordinate's measurement noise online, starting at ``measurement_std`` (docs/pipeline.md)."""
    params = _kalman_params(
        order,
        measurement_std,
        bandwidth_hz,
        process_noise,
        gate_probability,
        huber,
        max_rejections,
        max_gap,
        adaptive_noise,
    )
    return _run(x, "kalman", params, fs=float(fs), timestamps=timestamps, units=units, return_flags=return_flags)


@overload
def rts_smooth(
    x: npt.ArrayLike,
    *,
    fs: float,
    order: int = 1,
    measurement_std: float = 0.01,
    bandwidth_hz: float = 6.0,
    process_noise: Optional[float] = None,
    gate_probability: Optional[float] = None,
    huber: bool = True,
    max_rejections: int = 5,
    max_gap: Optional[int] = None,
    adaptive_noise: AdaptiveNoise = False,
    timestamps: Timestamps = None,
    units: str = "m",
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def rts_smooth(
    x: npt.ArrayLike,
    *,
    fs: float,
    order: int = 1,
    measurement_std: float = 0.01,
    bandwidth_hz: float = 6.0,
    process_noise: Optional[float] = None,
    gate_probability: Optional[float] = None,
    huber: bool = True,
    max_rejections: int = 5,
    max_gap: Optional[int] = None,
    adaptive_noise: AdaptiveNoise = False,
    timestamps: Timestamps = None,
    units: str = "m",
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def rts_smooth(
    x: npt.ArrayLike,
    *,
    fs: float,
    order: int = 1,
    measurement_std: float = 0.01,
    bandwidth_hz: float = 6.0,
    process_noise: Optional[float] = None,
    gate_probability: Optional[float] = None,
    huber: bool = True,
    max_rejections: int = 5,
    max_gap: Optional[int] = None,
    adaptive_noise: AdaptiveNoise = False,
    timestamps: Timestamps = None,
    units: str = "m",
    return_flags: bool,
) -> Result: ...
def rts_smooth(
    x: npt.ArrayLike,
    *,
    fs: float,
    order: int = 1,
    measurement_std: float = 0.01,
    bandwidth_hz: float = 6.0,
    process_noise: Optional[float] = None,
    gate_probability: Optional[float] = None,
    huber: bool = True,
    max_rejections: int = 5,
    max_gap: Optional[int] = None,
    adaptive_noise: AdaptiveNoise = False,
    timestamps: Timestamps = None,
    units: str = "m",
    return_flags: bool = False,
) -> Result:
    """Rauch-Tung-Striebel smoother: the Kalman filter of :func:`kalman` forward, then backward (offline)."""
    params = _kalman_params(
        order,
        measurement_std,
        bandwidth_hz,
        process_noise,
        gate_probability,
        huber,
        max_rejections,
        max_gap,
        adaptive_noise,
    )
    return _run(x, "rts", params, fs=float(fs), timestamps=timestamps, units=units, return_flags=return_flags)


@overload
def fill_gaps(
    x: npt.ArrayLike,
    *,
    method: str = "cubic",
    max_gap: int = 10,
    edges: str = "leave",
    neighbours: Optional[int] = None,
    fs: Optional[float] = None,
    timestamps: Timestamps = None,
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def fill_gaps(
    x: npt.ArrayLike,
    *,
    method: str = "cubic",
    max_gap: int = 10,
    edges: str = "leave",
    neighbours: Optional[int] = None,
    fs: Optional[float] = None,
    timestamps: Timestamps = None,
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def fill_gaps(
    x: npt.ArrayLike,
    *,
    method: str = "cubic",
    max_gap: int = 10,
    edges: str = "leave",
    neighbours: Optional[int] = None,
    fs: Optional[float] = None,
    timestamps: Timestamps = None,
    return_flags: bool,
) -> Result: ...
def fill_gaps(
    x: npt.ArrayLike,
    *,
    method: str = "cubic",
    max_gap: int = 10,
    edges: str = "leave",
    neighbours: Optional[int] = None,
    fs: Optional[float] = None,
    timestamps: Timestamps = None,
    return_flags: bool = False,
) -> Result:
    """Fills gaps of up to ``max_gap`` frames by interpolation: ``"linear"``, ``"cubic"`` (not-a-knot,
    ``scipy.interpolate.CubicSpline``), ``"natural"`` or ``"pchip"``, through all measured samples or the nearest
    ``neighbours`` on each side; ``edges`` ``"leave"``, ``"hold"`` or ``"extrapolate"``. Longer gaps stay NaN."""
    params = {"method": method, "max_gap": max_gap, "edges": edges, "neighbours": neighbours}
    return _run(x, "fill", params, fs=_opt_float(fs), timestamps=timestamps, return_flags=return_flags)


@overload
def hampel(
    x: npt.ArrayLike,
    *,
    window: int = 7,
    n_sigmas: float = 3.0,
    max_gap: Optional[int] = None,
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def hampel(
    x: npt.ArrayLike,
    *,
    window: int = 7,
    n_sigmas: float = 3.0,
    max_gap: Optional[int] = None,
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def hampel(
    x: npt.ArrayLike,
    *,
    window: int = 7,
    n_sigmas: float = 3.0,
    max_gap: Optional[int] = None,
    return_flags: bool,
) -> Result: ...
def hampel(
    x: npt.ArrayLike,
    *,
    window: int = 7,
    n_sigmas: float = 3.0,
    max_gap: Optional[int] = None,
    return_flags: bool = False,
) -> Result:
    """Causal Hampel gate: a sample farther than ``n_sigmas`` scaled MADs from the median of the last ``window``
    samples is replaced by that median (flagged rejected)."""
    params = {"window": window, "n_sigmas": float(n_sigmas), "max_gap": max_gap}
    return _run(x, "hampel", params, fs=None, return_flags=return_flags)


@overload
def gaussian(
    x: npt.ArrayLike,
    *,
    sigma: float,
    fs: Optional[float] = None,
    degree: int = 2,
    truncate: float = 3.0,
    fill_missing: bool = False,
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def gaussian(
    x: npt.ArrayLike,
    *,
    sigma: float,
    fs: Optional[float] = None,
    degree: int = 2,
    truncate: float = 3.0,
    fill_missing: bool = False,
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def gaussian(
    x: npt.ArrayLike,
    *,
    sigma: float,
    fs: Optional[float] = None,
    degree: int = 2,
    truncate: float = 3.0,
    fill_missing: bool = False,
    return_flags: bool,
) -> Result: ...
def gaussian(
    x: npt.ArrayLike,
    *,
    sigma: float,
    fs: Optional[float] = None,
    degree: int = 2,
    truncate: float = 3.0,
    fill_missing: bool = False,
    return_flags: bool = False,
) -> Result:
    """Least-squares Gaussian smoothing: a local polynomial of ``degree`` fitted with Gaussian weights of
    ``sigma`` frames (seconds when ``fs`` is given), window ``truncate`` sigmas each side (offline)."""
    key = "sigma_frames" if fs is None else "sigma_s"
    params = {key: float(sigma), "degree": degree, "truncate": float(truncate), "fill_missing": fill_missing}
    return _run(x, "gaussian", params, fs=_opt_float(fs), return_flags=return_flags)


@overload
def sma(
    x: npt.ArrayLike, *, window: int = 5, max_gap: Optional[int] = None, return_flags: Literal[False] = False
) -> Array: ...
@overload
def sma(
    x: npt.ArrayLike, *, window: int = 5, max_gap: Optional[int] = None, return_flags: Literal[True]
) -> Tuple[Array, Flags]: ...
@overload
def sma(
    x: npt.ArrayLike, *, window: int = 5, max_gap: Optional[int] = None, return_flags: bool
) -> Result: ...
def sma(
    x: npt.ArrayLike, *, window: int = 5, max_gap: Optional[int] = None, return_flags: bool = False
) -> Result:
    """Causal simple moving average of the last ``window`` (1 to 32) measured samples."""
    return _run(x, "sma", {"window": window, "max_gap": max_gap}, fs=None, return_flags=return_flags)


@overload
def ema(
    x: npt.ArrayLike,
    *,
    alpha: Optional[float] = None,
    time_constant_s: Optional[float] = None,
    fs: Optional[float] = None,
    max_gap: Optional[int] = None,
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def ema(
    x: npt.ArrayLike,
    *,
    alpha: Optional[float] = None,
    time_constant_s: Optional[float] = None,
    fs: Optional[float] = None,
    max_gap: Optional[int] = None,
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def ema(
    x: npt.ArrayLike,
    *,
    alpha: Optional[float] = None,
    time_constant_s: Optional[float] = None,
    fs: Optional[float] = None,
    max_gap: Optional[int] = None,
    return_flags: bool,
) -> Result: ...
def ema(
    x: npt.ArrayLike,
    *,
    alpha: Optional[float] = None,
    time_constant_s: Optional[float] = None,
    fs: Optional[float] = None,
    max_gap: Optional[int] = None,
    return_flags: bool = False,
) -> Result:
    """Causal exponential moving average: ``alpha`` per frame (default 0.5) or ``time_constant_s`` seconds."""
    params = {"alpha": _opt_float(alpha), "time_constant_s": _opt_float(time_constant_s), "max_gap": max_gap}
    return _run(x, "ema", params, fs=_opt_float(fs), return_flags=return_flags)


@overload
def holt(
    x: npt.ArrayLike,
    *,
    fs: float,
    smoothing: float = 0.5,
    correction: float = 0.5,
    prediction: float = 0.5,
    jitter_radius: float = 0.05,
    max_deviation_radius: float = 0.04,
    units: str = "m",
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def holt(
    x: npt.ArrayLike,
    *,
    fs: float,
    smoothing: float = 0.5,
    correction: float = 0.5,
    prediction: float = 0.5,
    jitter_radius: float = 0.05,
    max_deviation_radius: float = 0.04,
    units: str = "m",
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def holt(
    x: npt.ArrayLike,
    *,
    fs: float,
    smoothing: float = 0.5,
    correction: float = 0.5,
    prediction: float = 0.5,
    jitter_radius: float = 0.05,
    max_deviation_radius: float = 0.04,
    units: str = "m",
    return_flags: bool,
) -> Result: ...
def holt(
    x: npt.ArrayLike,
    *,
    fs: float,
    smoothing: float = 0.5,
    correction: float = 0.5,
    prediction: float = 0.5,
    jitter_radius: float = 0.05,
    max_deviation_radius: float = 0.04,
    units: str = "m",
    return_flags: bool = False,
) -> Result:
    """Holt double exponential smoothing with the Kinect SDK's jitter removal (radii in metres), causal."""
    params = {
        "smoothing": float(smoothing),
        "correction": float(correction),
        "prediction": float(prediction),
        "jitter_radius": float(jitter_radius),
        "max_deviation_radius": float(max_deviation_radius),
    }
    return _run(x, "holt", params, fs=float(fs), units=units, return_flags=return_flags)


def _windowed(
    x: npt.ArrayLike,
    method: str,
    *,
    window: Optional[int],
    lag: int,
    hankel_depth: int,
    units: str = "m",
    return_flags: bool,
    **params: Any,
) -> Result:
    """A low-rank method ``method`` with its parameters ``params`` (``None`` = default): over the whole
    recording (the pipeline stage) when ``window`` is ``None``, else the causal streaming windowed operator."""
    if window is None:
        if lag != 0 or hankel_depth != 1:
            raise ValueError(f"{method}: lag and hankel_depth need window= (the streaming windowed operator)")
        # `lambda` is a Python keyword: the stage's `lambda` is `lambda_` here, as in the streaming function.
        stage = {("lambda" if k == "lambda_" else k): v for k, v in params.items()}
        return _run(x, method, stage, fs=None, units=units, return_flags=return_flags)
    values, flags, failed = _skelfilt._streaming_lowrank(
        x, method=method, window=window, lag=lag, hankel_depth=hankel_depth, units=units, **params
    )
    if failed:
        warnings.warn(
            f"{method}: {failed} window solves did not converge; those frames pass the measurements through "
            "(flagged measured or missing)",
            RuntimeWarning,
            stacklevel=3,
        )
    return (values, flags) if return_flags else values


@overload
def svt_complete(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    tau: Optional[float] = None,
    tau_relative: Optional[float] = None,
    step: Optional[float] = None,
    max_iterations: int = 2000,
    tolerance: float = 1e-4,
    keep_observed: bool = False,
    noise: Optional[float] = None,
    noise_gd: Optional[float] = None,
    accelerated: bool = False,
    units: str = "m",
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def svt_complete(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    tau: Optional[float] = None,
    tau_relative: Optional[float] = None,
    step: Optional[float] = None,
    max_iterations: int = 2000,
    tolerance: float = 1e-4,
    keep_observed: bool = False,
    noise: Optional[float] = None,
    noise_gd: Optional[float] = None,
    accelerated: bool = False,
    units: str = "m",
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def svt_complete(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    tau: Optional[float] = None,
    tau_relative: Optional[float] = None,
    step: Optional[float] = None,
    max_iterations: int = 2000,
    tolerance: float = 1e-4,
    keep_observed: bool = False,
    noise: Optional[float] = None,
    noise_gd: Optional[float] = None,
    accelerated: bool = False,
    units: str = "m",
    return_flags: bool,
) -> Result: ...
def svt_complete(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    tau: Optional[float] = None,
    tau_relative: Optional[float] = None,
    step: Optional[float] = None,
    max_iterations: int = 2000,
    tolerance: float = 1e-4,
    keep_observed: bool = False,
    noise: Optional[float] = None,
    noise_gd: Optional[float] = None,
    accelerated: bool = False,
    units: str = "m",
    return_flags: bool = False,
) -> Result:
    """Singular value thresholding matrix completion (Cai, Candes & Shen 2010) of the whole recording, the
    ``T x D`` matrix of channels; ``tau`` in metres (default: the Frobenius norm of the observed entries).

    With ``window=W`` it is the causal streaming operator instead: SVT over the last ``W`` frames (optionally
    delay-embedded ``hankel_depth`` deep), warm-started frame to frame, outputting the frame ``lag`` frames old;
    frames before the window fills pass the measurements through.

    ``noise`` (metres, the per-entry standard deviation of the observed entries) or ``noise_gd`` (a multiple of
    the Gavish-Donoho noise estimate of each window) turn it into SVT for noisy data (the paper's eq. 3.13):
    ``||P_Omega(X - M)||_F <= noise * sqrt(|Omega|)`` instead of exact completion, so observed entries are
    denoised instead of reproduced.

    ``accelerated=True`` runs the Nesterov-accelerated dual ascent with restart (step 1 by default): the same
    completion in fewer iterations (about half per streaming push, a third or less offline); exact completion
    only, the noisy form runs the plain iteration."""
    return _windowed(
        x,
        "svt",
        window=window,
        lag=lag,
        hankel_depth=hankel_depth,
        units=units,
        return_flags=return_flags,
        tau=_opt_float(tau),
        tau_relative=_opt_float(tau_relative),
        step=_opt_float(step),
        max_iterations=max_iterations,
        tolerance=float(tolerance),
        keep_observed=keep_observed,
        noise=_opt_float(noise),
        noise_gd=_opt_float(noise_gd),
        accelerated=bool(accelerated),
    )


@overload
def soft_impute(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    lambda_: Optional[float] = None,
    lambda_relative: float = 0.01,
    max_iterations: int = 1000,
    tolerance: float = 1e-9,
    keep_observed: bool = False,
    units: str = "m",
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def soft_impute(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    lambda_: Optional[float] = None,
    lambda_relative: float = 0.01,
    max_iterations: int = 1000,
    tolerance: float = 1e-9,
    keep_observed: bool = False,
    units: str = "m",
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def soft_impute(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    lambda_: Optional[float] = None,
    lambda_relative: float = 0.01,
    max_iterations: int = 1000,
    tolerance: float = 1e-9,
    keep_observed: bool = False,
    units: str = "m",
    return_flags: bool,
) -> Result: ...
def soft_impute(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    lambda_: Optional[float] = None,
    lambda_relative: float = 0.01,
    max_iterations: int = 1000,
    tolerance: float = 1e-9,
    keep_observed: bool = False,
    units: str = "m",
    return_flags: bool = False,
) -> Result:
    """SoftImpute completion (Mazumder, Hastie & Tibshirani 2010) of the whole recording: shrinkage ``lambda_``
    in metres, or ``lambda_relative`` times the observed data's Frobenius norm. ``window=W``: the causal
    streaming operator over the last ``W`` frames (see :func:`svt_complete`)."""
    return _windowed(
        x,
        "soft_impute",
        window=window,
        lag=lag,
        hankel_depth=hankel_depth,
        units=units,
        return_flags=return_flags,
        lambda_=_opt_float(lambda_),
        lambda_relative=float(lambda_relative),
        max_iterations=max_iterations,
        tolerance=float(tolerance),
        keep_observed=keep_observed,
    )


@overload
def rpca(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    lambda_: Optional[float] = None,
    rho: float = 1.5,
    max_iterations: int = 1000,
    tolerance: float = 1e-7,
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def rpca(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    lambda_: Optional[float] = None,
    rho: float = 1.5,
    max_iterations: int = 1000,
    tolerance: float = 1e-7,
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def rpca(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    lambda_: Optional[float] = None,
    rho: float = 1.5,
    max_iterations: int = 1000,
    tolerance: float = 1e-7,
    return_flags: bool,
) -> Result: ...
def rpca(
    x: npt.ArrayLike,
    *,
    window: Optional[int] = None,
    lag: int = 0,
    hankel_depth: int = 1,
    lambda_: Optional[float] = None,
    rho: float = 1.5,
    max_iterations: int = 1000,
    tolerance: float = 1e-7,
    return_flags: bool = False,
) -> Result:
    """Robust PCA (Candes et al. 2011, inexact ALM): the low-rank part of the whole recording, outliers removed;
    ``lambda_`` defaults to ``1 / sqrt(observed fraction * max(T, D))``. ``window=W``: the causal streaming
    operator over the last ``W`` frames (see :func:`svt_complete`)."""
    return _windowed(
        x,
        "rpca",
        window=window,
        lag=lag,
        hankel_depth=hankel_depth,
        return_flags=return_flags,
        lambda_=_opt_float(lambda_),
        rho=float(rho),
        max_iterations=max_iterations,
        tolerance=float(tolerance),
    )


@overload
def truncated_svd(
    x: npt.ArrayLike,
    *,
    rank: Optional[int] = None,
    energy: Optional[float] = None,
    max_iterations: int = 500,
    tolerance: float = 1e-10,
    keep_observed: bool = False,
    outliers: Optional[float] = None,
    outlier_passes: int = 3,
    return_flags: Literal[False] = False,
) -> Array: ...
@overload
def truncated_svd(
    x: npt.ArrayLike,
    *,
    rank: Optional[int] = None,
    energy: Optional[float] = None,
    max_iterations: int = 500,
    tolerance: float = 1e-10,
    keep_observed: bool = False,
    outliers: Optional[float] = None,
    outlier_passes: int = 3,
    return_flags: Literal[True],
) -> Tuple[Array, Flags]: ...
@overload
def truncated_svd(
    x: npt.ArrayLike,
    *,
    rank: Optional[int] = None,
    energy: Optional[float] = None,
    max_iterations: int = 500,
    tolerance: float = 1e-10,
    keep_observed: bool = False,
    outliers: Optional[float] = None,
    outlier_passes: int = 3,
    return_flags: bool,
) -> Result: ...
def truncated_svd(
    x: npt.ArrayLike,
    *,
    rank: Optional[int] = None,
    energy: Optional[float] = None,
    max_iterations: int = 500,
    tolerance: float = 1e-10,
    keep_observed: bool = False,
    outliers: Optional[float] = None,
    outlier_passes: int = 3,
    return_flags: bool = False,
) -> Result:
    """Truncated-SVD denoising and gap filling of the whole recording: ``rank`` triplets, or the fewest reaching
    ``energy``; default the Gavish-Donoho optimal hard threshold. ``outliers=k`` makes it a robust PCA by
    alternating projections: coordinates more than ``k`` robust standard deviations from the low-rank fit are
    re-estimated as if missing, up to ``outlier_passes`` times (needs ``keep_observed=False``)."""
    params = {
        "rank": rank,
        "energy": _opt_float(energy),
        "max_iterations": max_iterations,
        "tolerance": float(tolerance),
        "keep_observed": keep_observed,
        "outliers": _opt_float(outliers),
        "outlier_passes": None if outliers is None else int(outlier_passes),
    }
    return _run(x, "truncated_svd", params, fs=None, return_flags=return_flags)


class _Online:
    """A one-stage online pipeline fed frame by frame."""

    def __init__(self, kind: str, params: Dict[str, Any], fs: float, units: str) -> None:
        self._pipeline = Pipeline.from_toml(stage_toml(kind, **params), rate=float(fs), units=units)

    def update(self, x: npt.ArrayLike, t_ns: Optional[int] = None) -> Tuple[Array, Flags]:
        """Filters one sample or frame (any shape, fixed by the first call) taken at ``t_ns`` (int64 ns; default
        one period after the previous one); returns ``(values, flags)`` shaped like it."""
        return self._pipeline.update(x, t_ns)

    def reset(self) -> None:
        """Forgets the stream's state."""
        self._pipeline.reset()

    @property
    def pipeline(self) -> Pipeline:
        """The underlying one-stage pipeline."""
        return self._pipeline


class OneEuro(_Online):
    """Online One Euro filter (Casiez et al. 2012) with the parameters of :func:`one_euro`."""

    def __init__(
        self,
        *,
        fs: float,
        min_cutoff: float = 1.0,
        beta: float = 0.0,
        d_cutoff: float = 1.0,
        max_gap: Optional[int] = None,
        units: str = "m",
    ) -> None:
        params = {
            "min_cutoff": float(min_cutoff),
            "beta": float(beta),
            "d_cutoff": float(d_cutoff),
            "max_gap": max_gap,
        }
        super().__init__("one_euro", params, fs, units)


class Kalman(_Online):
    """Online Kalman filter with the parameters of :func:`kalman`."""

    def __init__(
        self,
        *,
        fs: float,
        order: int = 1,
        measurement_std: float = 0.01,
        bandwidth_hz: float = 6.0,
        process_noise: Optional[float] = None,
        gate_probability: Optional[float] = None,
        huber: bool = True,
        max_rejections: int = 5,
        max_gap: Optional[int] = None,
        adaptive_noise: AdaptiveNoise = False,
        units: str = "m",
    ) -> None:
        params = _kalman_params(
            order,
            measurement_std,
            bandwidth_hz,
            process_noise,
            gate_probability,
            huber,
            max_rejections,
            max_gap,
            adaptive_noise,
        )
        super().__init__("kalman", params, fs, units)
