"""PNG figures of runs, on synthetic SimulationResults (no simulation is run)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sfsmc.cases import figures
from sfsmc.simulation.results import SimulationResult

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
HEIGHT, WIDTH = round(figures.FIGSIZE[1] * figures.DPI), round(figures.FIGSIZE[0] * figures.DPI)


def synthetic(
    n: int,
    *,
    steps: int = 400,
    dt: float = 0.01,
    scale: float = 1.0,
    with_s: bool = True,
    saturate: bool = False,
) -> SimulationResult:
    """Exponentially converging errors with a small chattering tail, ``steps`` samples."""
    t = np.arange(steps + 1) * dt
    phase = np.arange(n)[None, :]
    q_d = 1.25 + np.sin(t[:, None] + phase)
    e = scale * 0.5 * np.exp(-3 * t[:, None]) * np.cos(t[:, None] + phase)
    e += 1e-4 * np.sin(200 * np.pi * t[:, None])
    tau = 10 * np.cos(2 * t[:, None] + phase) + np.sin(300 * t[:, None])
    zeros = np.zeros_like(e)
    return SimulationResult(
        t=t,
        q=q_d + e,
        v=zeros,
        q_d=q_d,
        v_d=zeros,
        a_d=zeros,
        tau=np.clip(tau, -9, 9) if saturate else tau,
        tau_commanded=tau,
        e=e,
        S=-3 * e if with_s else np.full_like(e, np.nan),
        disturbance=zeros,
        joint_names=tuple(f"joint{i + 1}" for i in range(n)),
        dt=dt,
        substeps=1,
        controller="sfsmc",
    )


def assert_png(path, shape=(HEIGHT, WIDTH)):
    from matplotlib.image import imread

    assert path.is_file()
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = imread(path)
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    if shape is not None:
        assert image.shape[:2] == shape
    assert float(image[..., :3].std()) > 0


@pytest.fixture
def result():
    """n = 7 (a panel grid); n = 2 goes through test_write_run_plots and the overlays."""
    return synthetic(7)


def test_plot_positions(result, tmp_path):
    assert_png(figures.plot_positions(result, tmp_path / "q.png"))


def test_plot_errors(result, tmp_path):
    assert_png(figures.plot_errors(result, tmp_path / "e.png", zoom_after=2.0, delta=0.05))


def test_plot_torques(tmp_path):
    r = synthetic(7, saturate=True)  # the commanded torque is drawn too
    limit = [9.0] + [np.inf] * 6  # joints without a finite limit get no line
    assert_png(figures.plot_torques(r, tmp_path / "tau.png", effort_limit=limit))
    with pytest.raises(ValueError, match="effort_limit"):
        figures.plot_torques(r, tmp_path / "bad.png", effort_limit=[1.0, 2.0, 3.0])


def test_plot_sliding(result, tmp_path):
    assert_png(figures.plot_sliding(result, tmp_path / "s.png"))


def test_plot_sliding_skips_all_nan(tmp_path):
    path = tmp_path / "s.png"
    assert figures.plot_sliding(synthetic(2, with_s=False), path) is None
    assert not path.exists()


def test_plot_overlay_three_results(tmp_path):
    runs = {name: synthetic(2, scale=s) for name, s in (("SFSMC", 1), ("ITSMC", 2), ("FTSMC", 3))}
    for signal, zoom_after in (("q", None), ("e", 2.0), ("tau", None)):
        path = figures.plot_overlay(runs, tmp_path / f"{signal}.png", signal, zoom_after)
        assert_png(path, shape=None if zoom_after else (HEIGHT, WIDTH))


def test_plot_overlay_n7_and_bad_input(tmp_path):
    runs = {
        "case 1": synthetic(7),
        "case 2": synthetic(7, scale=-1),
        "case 3": synthetic(7, scale=2),
    }
    assert_png(figures.plot_overlay(runs, tmp_path / "o.png", signal="q"))
    with pytest.raises(ValueError, match="signal"):
        figures.plot_overlay(runs, tmp_path / "x.png", signal="v")
    with pytest.raises(ValueError, match="at least one"):
        figures.plot_overlay({}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="joints"):
        figures.plot_overlay({"a": synthetic(2), "b": synthetic(7)}, tmp_path / "x.png")


def test_write_run_plots(tmp_path, monkeypatch):
    """n = 2: every per-run figure, drawn for real."""
    r = synthetic(2, saturate=True)
    paths = figures.write_run_plots(r, tmp_path / "run", delta=0.1, effort_limit=9.0)
    assert [p.name for p in paths] == ["positions.png", "errors.png", "torques.png", "sliding.png"]
    for p in paths:
        assert_png(p)
    for name in ("plot_positions", "plot_errors", "plot_torques"):  # only sliding is drawn
        monkeypatch.setattr(figures, name, lambda result, path, **kw: path)
    paths = figures.write_run_plots(synthetic(2, with_s=False), tmp_path / "no_s")
    assert [p.name for p in paths] == ["positions.png", "errors.png", "torques.png"]
    assert not (tmp_path / "no_s" / "sliding.png").exists()


def test_zoom_limits_fit_late_data():
    t = np.linspace(0, 10, 1001)
    y = np.where(t < 2, 5.0, 0.0) + np.where(t >= 2, 1e-3 * np.sin(t), 0.0)
    low, high = figures.zoom_limits(t, y, after=2.0, pad=0.0)
    late = y[t >= 2]
    assert (low, high) == (late.min(), late.max())
    padded = figures.zoom_limits(t, np.column_stack([y, 2 * y]), after=2.0)
    assert padded[0] < 2 * late.min() and padded[1] > 2 * late.max() and padded[1] < 0.01


def test_zoom_limits_edge_cases():
    t = np.arange(5.0)
    assert figures.zoom_limits(t, np.ones(5), after=10.0) is None
    assert figures.zoom_limits(t, np.full(5, np.nan), after=0.0) is None
    low, high = figures.zoom_limits(t, np.full(5, 2.0), after=1.0)
    assert low < 2.0 < high
    with pytest.raises(ValueError):
        figures.zoom_limits(t, np.ones(4), after=0.0)


def test_error_figure_zoom_panel_uses_late_data():
    r = synthetic(2)
    fig = figures._errors_figure(r, zoom_after=2.0, delta=0.05)
    main, zoom = fig.axes
    late = r.e[r.t >= 2.0]
    low, high = zoom.get_ylim()
    assert low <= late.min() and high >= late.max()
    assert high - low < 0.1 * np.ptp(r.e)  # much tighter than the transient
    assert zoom.get_xlim() == (2.0, r.t[-1])
    assert "delta-ball" in [h.get_label() for h in main.get_legend().legend_handles]


def test_errors_zoom_beyond_the_run(tmp_path):
    assert_png(figures.plot_errors(synthetic(2), tmp_path / "e.png", zoom_after=100.0))


# -- drawn with what the pixels can show (issue 22) -----------------------------------------------
def test_a_single_sample_spike_survives_the_decimation():
    t = np.arange(20001) * 1e-3
    y = 1e-3 * np.sin(7 * t)
    y[12345], y[777] = 5.0, -2.0  # one sample each
    tt, yy = figures.envelope(t, y, columns=300)
    assert len(tt) <= 600 and np.all(np.diff(tt) > 0)
    assert yy.max() == 5.0 and tt[np.argmax(yy)] == t[12345]
    assert yy.min() == -2.0 and tt[np.argmin(yy)] == t[777]
    # every pixel column keeps its own extremes
    edges = np.linspace(0, len(y), 301).astype(int)
    for lo, hi in itertools.pairwise(edges):
        inside = (tt >= t[lo]) & (tt <= t[hi - 1])
        assert yy[inside].max() == y[lo:hi].max() and yy[inside].min() == y[lo:hi].min()
    short = figures.envelope(t[:100], y[:100], columns=300)
    assert np.array_equal(short[1], y[:100])


def test_a_drawn_line_holds_no_more_points_than_its_pixels_and_keeps_its_spike():
    r = synthetic(2, steps=20000, dt=1e-3)
    r.tau[15000, 1] = 1e3
    fig = figures._figure(2)
    axes = figures._joint_axes(fig, ["a", "b"], "tau")
    (line,) = figures._plot(axes[1], r.t, r.tau[:, 1])
    width = axes[1].get_window_extent().width
    assert len(line.get_xdata()) <= 2 * width + 2 and max(line.get_ydata()) == 1e3


def test_titles_stay_inside_the_image(tmp_path):
    r = synthetic(6)
    object.__setattr__(r, "controller", "SFSMC(" + ", ".join(f"k{i}={i}" for i in range(30)) + ")")
    fig = figures._figure(2)
    figures._title(fig, f"Joint positions (paper Fig. 3): {r.controller}")
    fig.canvas.draw()
    box = fig._suptitle.get_window_extent()
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height
