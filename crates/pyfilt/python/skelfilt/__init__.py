"""skelfilt: real-time denoising and gap filling of 3D human skeleton streams.

numpy in, numpy out: arrays have time on axis 0, shapes ``(T,)``, ``(T, D)`` or ``(T, J, 3)``; missing samples
are ``NaN``. Every function is a thin wrapper over the Rust library ``skelfilt``.
"""

from __future__ import annotations

from . import filters, metrics, noise
from ._skelfilt import Butterworth, Motion, Pipeline, __version__, read, write
from .filters import (
    Kalman,
    OneEuro,
    butterworth,
    ema,
    fill_gaps,
    gaussian,
    hampel,
    holt,
    kalman,
    one_euro,
    rpca,
    rts_smooth,
    savgol,
    sma,
    soft_impute,
    svt_complete,
    truncated_svd,
)

__all__ = [
    "Butterworth",
    "Kalman",
    "Motion",
    "OneEuro",
    "Pipeline",
    "__version__",
    "butterworth",
    "ema",
    "fill_gaps",
    "filters",
    "gaussian",
    "hampel",
    "holt",
    "kalman",
    "metrics",
    "noise",
    "one_euro",
    "read",
    "rpca",
    "rts_smooth",
    "savgol",
    "sma",
    "soft_impute",
    "svt_complete",
    "truncated_svd",
    "write",
]
