"""PNG figures of closed-loop runs, after the paper's Figs. 3-8 (Section IV.A).

Every function builds its own :class:`matplotlib.figure.Figure` on an Agg canvas (no pyplot, no
global state), so figures can be drawn from several threads or processes at once. matplotlib
is imported inside the functions: importing this module is cheap.

Units: time [s], positions and errors [rad] (m for prismatic joints), torques [N m] (N),
sliding variable S = e_dot + C1 F(e) + C2 Sig^beta(e) (eq. 36) [rad/s].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

    from ..simulation.results import SimulationResult

#: Figure size [in] and resolution [dots per inch] of every PNG.
FIGSIZE = (8.0, 4.5)
DPI = 110

#: Overlay signals: attribute of SimulationResult -> (figure title, y label).
OVERLAY_SIGNALS = {
    "q": ("Joint positions (paper Fig. 3)", "q [rad]"),
    "e": ("Tracking errors (paper Figs. 4, 5, 7, 8)", "e [rad]"),
    "tau": ("Requested torques (paper Fig. 6)", "tau [N m]"),
}

_LINE = {"lw": 1.0}
_REF = {"ls": "--", "lw": 0.8, "color": "k"}


def zoom_limits(
    t: np.ndarray, y: np.ndarray, after: float, pad: float = 0.05
) -> tuple[float, float] | None:
    """y-limits fitting the finite samples of ``y`` at times ``t >= after``.

    Args:
        t: Sample times (K+1,) [s].
        y: Values (K+1,) or (K+1, m), any unit.
        after: Start of the window [s].
        pad: Margin added on each side, as a fraction of the data range.

    Returns:
        ``(low, high)`` in the unit of ``y``, or None when the window holds no finite sample.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.shape[:1] != t.shape:
        raise ValueError(f"y has {y.shape[:1]} rows, t has {t.shape}")
    window = y[t >= after]
    finite = window[np.isfinite(window)]
    if finite.size == 0:
        return None
    low, high = float(finite.min()), float(finite.max())
    margin = pad * (high - low) if high > low else max(pad * abs(high), 1e-12)
    return low - margin, high + margin


def plot_positions(result: SimulationResult, path: str | Path) -> Path:
    """Joint positions q_i against the reference q_d,i [rad] (paper Fig. 3); returns ``path``."""
    fig = _figure(_grid_shape(result.n)[0])
    fig.suptitle(f"Joint positions, {result.controller} (paper Fig. 3)")
    axes = _joint_axes(fig, _names(result), "q [rad]")
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.q[:, i], label="q", **_LINE)
        ax.plot(result.t, result.q_d[:, i], label="q_d", **_REF)
    axes[0].legend(fontsize="small")
    return _save(fig, path)


def plot_errors(
    result: SimulationResult,
    path: str | Path,
    zoom_after: float = 2.0,
    delta: float | None = None,
) -> Path:
    """Tracking errors e_i [rad] (Fig. 4) and their zoom for t >= ``zoom_after`` [s] (Fig. 5).

    ``delta`` [rad], when given, is drawn as the dashed band +-delta on the main panel.
    Returns ``path``.
    """
    return _save(_errors_figure(result, zoom_after, delta), path)


def plot_torques(
    result: SimulationResult,
    path: str | Path,
    effort_limit: float | Sequence[float] | np.ndarray | None = None,
) -> Path:
    """Requested torques tau_i [N m] per joint (paper Fig. 6); returns ``path``.

    ``effort_limit`` (scalar or one per joint [N m]): the finite, positive ones are drawn as
    dashed lines at +-limit. When the limits clipped the command, the unclipped command is
    drawn dotted.
    """
    limits = _effort_limits(effort_limit, result.n)
    fig = _figure(_grid_shape(result.n)[0])
    fig.suptitle(f"Requested torques, {result.controller} (paper Fig. 6)")
    axes = _joint_axes(fig, _names(result), "tau [N m]")
    clipped = bool(np.any(result.saturated))
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.tau[:, i], drawstyle="steps-post", label="tau", **_LINE)
        if clipped:
            ax.plot(result.t, result.tau_commanded[:, i], ":", lw=0.8, label="commanded")
        if math.isfinite(limits[i]) and limits[i] > 0:
            ax.axhline(limits[i], label="effort limit", **_REF)
            ax.axhline(-limits[i], **_REF)
    axes[0].legend(fontsize="small")
    return _save(fig, path)


def plot_sliding(result: SimulationResult, path: str | Path) -> Path | None:
    """Sliding variable S_i (eq. 36) [rad/s] and ||S|| on a log scale; returns ``path``.

    Returns None and writes nothing when S is all NaN (the controller reports none).
    """
    S = np.asarray(result.S, dtype=float)
    if not np.any(np.isfinite(S)):
        return None
    fig = _figure(1)
    fig.suptitle(f"Sliding variable, {result.controller} (eq. 36)")
    left, right = fig.subplots(1, 2)
    for i, name in enumerate(_names(result)):
        left.plot(result.t, S[:, i], label=name, **_LINE)
    left.set(title="S_i", xlabel="time [s]", ylabel="S [rad/s]")
    left.legend(fontsize="small")
    norm = np.linalg.norm(S, axis=1)
    right.plot(result.t, np.where(norm > 0, norm, np.nan), color="k", **_LINE)
    if np.any(norm > 0):
        right.set_yscale("log")
    right.set(title="||S|| (log scale)", xlabel="time [s]", ylabel="||S|| [rad/s]")
    for ax in (left, right):
        ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_overlay(
    results: Mapping[str, SimulationResult],
    path: str | Path,
    signal: str = "e",
    zoom_after: float | None = None,
) -> Path:
    """Several runs on the same axes: one panel per joint, one line per run (Figs. 3-8).

    Args:
        results: Label (legend entry, e.g. the controller or the initial state) -> run; all
            runs have the same joints.
        path: PNG to write.
        signal: ``"q"`` (with the first run's q_d dashed), ``"e"`` or ``"tau"``.
        zoom_after: When given, a companion grid zoomed on t >= zoom_after [s].

    Returns ``path``.
    """
    if signal not in OVERLAY_SIGNALS:
        raise ValueError(f"signal = {signal!r}; expected one of {sorted(OVERLAY_SIGNALS)}")
    if not results:
        raise ValueError("plot_overlay needs at least one result")
    first = next(iter(results.values()))
    if any(r.n != first.n for r in results.values()):
        raise ValueError("plot_overlay: the results have different numbers of joints")
    title, ylabel = OVERLAY_SIGNALS[signal]
    fig = _figure(_grid_shape(first.n)[0], wide=zoom_after is not None)
    fig.suptitle(f"{title}, comparison")
    panes = [fig] if zoom_after is None else list(fig.subfigures(1, 2))
    axes = _joint_axes(panes[0], _names(first), ylabel)
    _overlay_lines(axes, results, signal, after=None)
    if signal == "q":
        for i, ax in enumerate(axes):
            ax.plot(first.t, first.q_d[:, i], label="q_d", **_REF)
    axes[0].legend(fontsize="small")
    if zoom_after is not None:
        panes[1].suptitle(f"zoom, t >= {zoom_after:g} s", fontsize="medium")
        zoomed = _joint_axes(panes[1], _names(first), ylabel)
        _overlay_lines(zoomed, results, signal, after=zoom_after)
        for i, ax in enumerate(zoomed):
            data = [(r.t, getattr(r, signal)[:, i]) for r in results.values()]
            _apply_zoom(ax, data, zoom_after)
    return _save(fig, path)


def write_run_plots(
    result: SimulationResult,
    directory: str | Path,
    delta: float | None = None,
    effort_limit: float | Sequence[float] | np.ndarray | None = None,
    zoom_after: float = 2.0,
) -> list[Path]:
    """Write positions.png, errors.png, torques.png and (when S exists) sliding.png.

    ``delta`` [rad], ``effort_limit`` [N m] and ``zoom_after`` [s] as in :func:`plot_errors`
    and :func:`plot_torques`. Returns the paths written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = [
        plot_positions(result, directory / "positions.png"),
        plot_errors(result, directory / "errors.png", zoom_after=zoom_after, delta=delta),
        plot_torques(result, directory / "torques.png", effort_limit=effort_limit),
    ]
    sliding = plot_sliding(result, directory / "sliding.png")
    return paths if sliding is None else [*paths, sliding]


# -- helpers -------------------------------------------------------------------------------


def _errors_figure(result: SimulationResult, zoom_after: float, delta: float | None) -> Figure:
    fig = _figure(1)
    fig.suptitle(f"Tracking errors, {result.controller}")
    main, zoom = fig.subplots(1, 2)
    after = result.t >= zoom_after
    for i, name in enumerate(_names(result)):
        main.plot(result.t, result.e[:, i], label=name, **_LINE)
        zoom.plot(result.t[after], result.e[after, i], **_LINE)
    if delta is not None:
        main.axhline(delta, label="delta-ball", **_REF)
        main.axhline(-delta, **_REF)
    main.set(title="Tracking errors (paper Fig. 4)", xlabel="time [s]", ylabel="e [rad]")
    main.legend(fontsize="small")
    zoom.set(title=f"Zoomed, t >= {zoom_after:g} s (paper Fig. 5)", xlabel="time [s]")
    _apply_zoom(zoom, [(result.t, result.e)], zoom_after)
    for ax in (main, zoom):
        ax.grid(alpha=0.3)
    return fig


def _overlay_lines(
    axes: list[Axes], results: Mapping[str, SimulationResult], signal: str, after: float | None
) -> None:
    style = {"drawstyle": "steps-post"} if signal == "tau" else {}
    for label, r in results.items():
        keep = slice(None) if after is None else r.t >= after
        y = getattr(r, signal)
        for i, ax in enumerate(axes):
            ax.plot(r.t[keep], y[keep, i], label=label, **style, **_LINE)


def _apply_zoom(ax: Axes, data: list[tuple[np.ndarray, np.ndarray]], after: float) -> None:
    """Fit the axes to t >= after (the union over ``data``), or say that it is empty."""
    limits = [lim for t, y in data if (lim := zoom_limits(t, y, after)) is not None]
    if not limits:
        ax.text(0.5, 0.5, f"no samples at t >= {after:g} s", ha="center", transform=ax.transAxes)
        return
    t_end = max(float(t[-1]) for t, _ in data)
    if t_end > after:
        ax.set_xlim(after, t_end)
    ax.set_ylim(min(lo for lo, _ in limits), max(hi for _, hi in limits))


def _grid_shape(n: int) -> tuple[int, int]:
    """(rows, columns) of the joint panels: a column for n <= 3, a wide grid beyond."""
    if n <= 3:
        return n, 1
    rows = max(2, round(math.sqrt(n * FIGSIZE[1] / FIGSIZE[0])))
    return rows, math.ceil(n / rows)


def _figure(rows: int, wide: bool = False) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width = FIGSIZE[0] * (1.5 if wide else 1.0)
    fig = Figure(figsize=(width, max(FIGSIZE[1], 1.8 * rows)), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _joint_axes(parent: Figure | SubFigure, names: list[str], ylabel: str) -> list[Axes]:
    """One titled panel per joint on the grid of :func:`_grid_shape`; spare cells hidden."""
    n = len(names)
    rows, cols = _grid_shape(n)
    grid = parent.subplots(rows, cols, squeeze=False).ravel()
    for ax in grid[n:]:
        ax.set_visible(False)
    for k, (ax, name) in enumerate(zip(grid, names, strict=False)):
        ax.set_title(name, fontsize="small")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize="small")
        if k + cols >= n:
            ax.set_xlabel("time [s]", fontsize="small")
        if k % cols == 0:
            ax.set_ylabel(ylabel, fontsize="small")
    return list(grid[:n])


def _names(result: SimulationResult) -> list[str]:
    names = [str(name) for name in result.joint_names]
    return names if len(names) == result.n else [f"joint {i + 1}" for i in range(result.n)]


def _effort_limits(effort_limit: float | Sequence[float] | np.ndarray | None, n: int) -> np.ndarray:
    if effort_limit is None:
        return np.full(n, np.nan)
    limits = np.asarray(effort_limit, dtype=float)
    if limits.ndim > 1 or limits.size not in (1, n):
        raise ValueError(f"effort_limit has shape {limits.shape}; expected a scalar or ({n},)")
    return np.broadcast_to(limits, (n,))


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    fig.savefig(path, format="png", dpi=DPI)
    return path
