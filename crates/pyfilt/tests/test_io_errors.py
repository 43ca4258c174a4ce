"""Files, plots, errors and input conversion."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

import skelfilt


def data_dir() -> Path:
    return Path(os.environ.get("SKELFILT_DATA", Path(__file__).resolve().parents[3].parent / "shared" / "data"))


def test_read_real_trc_and_c3d() -> None:
    trc = skelfilt.read(data_dir() / "clean" / "cmu_02_01_walk_joints.trc")
    assert trc.positions.ndim == 3 and trc.positions.shape[2] == 3
    assert trc.rate is not None and trc.rate > 0
    assert len(trc.names) == trc.positions.shape[1]
    c3d = skelfilt.read(str(data_dir() / "gaps" / "ktk_tennis_serve_gaps.c3d"))
    assert np.isnan(c3d.positions).any()
    assert (c3d.provenance[np.isnan(c3d.positions)] == 5).all()


@pytest.mark.parametrize("ext", ["trc", "csv"])
def test_write_read_round_trip(tmp_path: Path, ext: str) -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(30, 3, 3))
    x[5, 1] = np.nan
    m = skelfilt.Motion(x, rate=50.0, names=["a", "b", "c"], units="mm")
    path = tmp_path / f"out.{ext}"
    skelfilt.write(path, m)
    back = skelfilt.read(path)
    assert back.names == ["a", "b", "c"]
    assert back.rate == pytest.approx(50.0)
    np.testing.assert_allclose(back.positions, x, atol=1e-3, equal_nan=True)


def test_file_errors_are_oserrors_with_the_path(tmp_path: Path) -> None:
    with pytest.raises(OSError, match="missing.trc"):
        skelfilt.read(tmp_path / "missing.trc")
    with pytest.raises(OSError, match="unknown format"):
        skelfilt.read(tmp_path / "x.xyz")
    with pytest.raises(OSError, match="x.xyz"):
        skelfilt.write(tmp_path / "x.xyz", skelfilt.Motion(np.zeros((2, 1, 3)), rate=1.0))
    bad = tmp_path / "bad.trc"
    bad.write_text("not a trc file\n")
    with pytest.raises(OSError, match="bad.trc"):
        skelfilt.read(bad)


def test_wrong_shape_names_the_expected_shape() -> None:
    with pytest.raises(ValueError, match=r"\(T,\), \(T, D\) or \(T, J, 3\)"):
        skelfilt.butterworth(np.zeros((10, 4, 2)), fs=100.0, cutoff=5.0)
    p = skelfilt.Pipeline.preset("kalman", rate=100.0)
    p.update(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="12 values"):
        p.update(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="confidence"):
        p.update(np.zeros((4, 3)), confidence=[1.0, 1.0])


def test_parameter_errors_carry_the_rust_message() -> None:
    with pytest.raises(ValueError, match="cutoff"):
        skelfilt.butterworth(np.zeros(100), fs=100.0, cutoff=80.0)
    with pytest.raises(ValueError, match="window"):
        skelfilt.savgol(np.zeros(100), window=3, order=5)
    with pytest.raises(ValueError, match="`fill`"):
        skelfilt.fill_gaps(np.zeros(10), method="quintic")
    with pytest.raises(ValueError, match="unknown preset"):
        skelfilt.Pipeline.preset("nope")
    with pytest.raises(ValueError, match="line 2"):
        skelfilt.Pipeline.from_toml('[[stage]]\nkind = "teleport"\n')
    with pytest.raises(ValueError, match="rate"):
        skelfilt.Pipeline.preset("kalman").update(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="timestamps"):
        skelfilt.one_euro(np.zeros(5), timestamps=[0, 1, 2])
    with pytest.raises(ValueError, match="fs="):
        skelfilt.one_euro(np.zeros(5))


def test_non_contiguous_integer_and_list_input_are_converted() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 6))
    view = x[:, ::2]
    assert not view.flags["C_CONTIGUOUS"]
    want = skelfilt.butterworth(np.ascontiguousarray(view), fs=100.0, cutoff=5.0)
    np.testing.assert_array_equal(skelfilt.butterworth(view, fs=100.0, cutoff=5.0), want)
    ints = (x * 100).astype(np.int32)
    np.testing.assert_array_equal(
        skelfilt.savgol(ints, window=5, order=2), skelfilt.savgol(ints.astype(float), window=5, order=2)
    )
    assert skelfilt.sma([1.0, 2.0, 3.0], window=2).tolist() == [1.0, 1.5, 2.5]
    with pytest.raises(ValueError, match="float64"):
        skelfilt.sma(np.array(["a", "b"]), window=2)


def test_plot_compare_draws_each_coordinate() -> None:
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import skelfilt.plot

    rng = np.random.default_rng(2)
    truth = np.cumsum(rng.normal(size=(100, 2, 3)), axis=0) * 0.01
    raw = truth + 0.01 * rng.normal(size=truth.shape)
    fig = skelfilt.plot.compare(raw, skelfilt.butterworth(raw, fs=100.0, cutoff=5.0), truth, point=1, fs=100.0)
    assert len(fig.axes) == 3
    assert len(fig.axes[0].lines) == 3
    np.testing.assert_array_equal(fig.axes[2].lines[0].get_ydata(), raw[:, 1, 2])
    with pytest.raises(ValueError, match="point 5"):
        skelfilt.plot.compare(raw, raw, point=5)


def test_plot_without_matplotlib_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    import skelfilt.plot

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match="pip install matplotlib"):
        skelfilt.plot.compare(np.zeros(5), np.zeros(5))


def test_readme_python_example_runs() -> None:
    readme = Path(__file__).resolve().parents[3] / "README.md"
    text = readme.read_text()
    start = text.index("```python\n") + len("```python\n")
    code = text[start : text.index("```", start)]
    namespace: dict = {}
    exec(compile(code, str(readme), "exec"), namespace)  # noqa: S102 - the README's own example
    assert "refined" in namespace
