"""Adaptive measurement noise through the Python wrappers: the keyword reaches the pipeline and changes the
result when the configured noise is far off."""

import numpy as np
import pytest

import skelfilt
from skelfilt.filters import stage_toml


def _noisy_track(seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(2000) / 100.0
    truth = np.stack([0.3 * np.sin(1.3 * t), 0.2 * np.cos(0.7 * t), 0.1 * np.sin(2.1 * t)], axis=-1)[:, None, :]
    return truth, truth + rng.uniform(-0.03, 0.03, truth.shape)


def test_adaptive_noise_is_written_as_an_inline_table() -> None:
    assert "adaptive_noise = {}" in stage_toml("kalman", adaptive_noise={})
    text = stage_toml("kalman", adaptive_noise={"forgetting": 0.99, "warmup": 5})
    assert "adaptive_noise = { forgetting = 0.99, warmup = 5 }" in text


def test_adaptive_noise_rescues_a_gate_told_ten_times_too_little_noise() -> None:
    truth, noisy = _noisy_track()
    kwargs = dict(fs=100.0, measurement_std=0.0017, bandwidth_hz=6.0, gate_probability=0.999)
    fixed = skelfilt.kalman(noisy, **kwargs)
    learned = skelfilt.kalman(noisy, adaptive_noise=True, **kwargs)
    right = skelfilt.kalman(noisy, fs=100.0, measurement_std=0.017, bandwidth_hz=6.0, gate_probability=0.999)

    def err(x: np.ndarray) -> float:
        return float(np.nanmean(np.linalg.norm(x - truth, axis=-1)))

    assert err(learned) < 0.5 * err(fixed)
    assert err(learned) < 1.2 * err(right)
    online = skelfilt.Kalman(fs=100.0, adaptive_noise={"forgetting": 0.995}, measurement_std=0.0017)
    assert online is not None


def test_bad_adaptive_noise_names_the_key() -> None:
    _, noisy = _noisy_track()
    with pytest.raises(ValueError, match="forgetting"):
        skelfilt.kalman(noisy, fs=100.0, adaptive_noise={"forgetting": 1.5})
