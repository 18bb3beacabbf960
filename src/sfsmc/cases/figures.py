"""PNG figures of closed-loop runs, after the paper's Figs. 3-8 (Section IV.A).

Every function builds its own :class:`matplotlib.figure.Figure` on an Agg canvas (no pyplot, no
global state), so figures can be drawn from several threads or processes at once. matplotlib
is imported inside the functions: importing this module is cheap.

A line is drawn with what its pixels can show: :func:`envelope` keeps, in every pixel column of
its panel, the smallest and the largest sample (in the order they come), so no peak is lost and
a 10 000-sample run costs a few hundred points a line. The margins are fixed (no layout engine:
it cost more than the drawing) and sized for the titles, which wrap to the figure's width.

Units: time [s], positions and errors [rad] (m for prismatic joints), torques [N m] (N),
sliding variable S = e_dot + C1 F(e) + C2 Sig^beta(e) (eq. 36) [rad/s].
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import signal
import sys
from collections.abc import Callable, Mapping, Sequence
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

#: Fixed margins [in]: room for the y tick labels and label, the x label, the panel titles.
_LEFT, _RIGHT, _BOTTOM, _PANEL_TOP = 0.8, 0.15, 0.5, 0.3
#: Height of one line of the figure's title [in], and the characters one inch of it holds.
_TITLE_LINE, _TITLE_CHARS_PER_INCH = 0.24, 10.5


def envelope(t: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to what ``columns`` pixel columns can show, every peak kept.

    The samples are cut into ``columns`` runs of consecutive samples; each run keeps its
    smallest and its largest value, in the order they occur, with their own times. A line
    through them covers, column by column, exactly the pixels the full line covers, so a
    single-sample spike survives. Non-finite samples are dropped. Runs of at most
    ``2 columns`` samples are returned as they are.

    Args:
        t: Sample times (K,) [s].
        y: Values (K,), any unit.
        columns: Pixel columns of the panel the line is drawn in.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    keep = np.isfinite(y)
    if not keep.all():
        t, y = t[keep], y[keep]
    columns = max(int(columns), 1)
    if len(y) <= 2 * columns:
        return t, y
    edges = np.linspace(0, len(y), columns + 1).astype(int)
    starts = edges[:-1]
    lows = np.minimum.reduceat(y, starts)
    highs = np.maximum.reduceat(y, starts)
    # the index of each run's extreme: the first sample equal to it within the run
    run = np.repeat(np.arange(columns), np.diff(edges))
    low_at = _first_index(y == lows[run], run, columns)
    high_at = _first_index(y == highs[run], run, columns)
    picked = np.sort(np.concatenate([low_at, high_at]))
    picked = picked[np.concatenate([[True], np.diff(picked) > 0])]
    return t[picked], y[picked]


def _first_index(mask: np.ndarray, run: np.ndarray, columns: int) -> np.ndarray:
    """For each run, the index of its first sample where ``mask`` holds (every run has one)."""
    hits = np.flatnonzero(mask)
    runs, first = np.unique(run[hits], return_index=True)
    out = np.zeros(columns, dtype=int)
    out[runs] = hits[first]
    return out


def upper_envelope(t: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """The largest sample of each of ``columns`` runs, at the run's middle time."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if len(y) <= 2 * columns:
        return t, y
    edges = np.linspace(0, len(y), max(int(columns), 1) + 1).astype(int)
    highs = np.fmax.reduceat(y, edges[:-1])
    middle = t[(edges[:-1] + edges[1:] - 1) // 2]
    return middle, highs


def _columns(ax: Axes) -> int:
    """Pixel columns of a panel."""
    return max(int(ax.get_window_extent().width), 1)


def _plot(ax: Axes, t: np.ndarray, y: np.ndarray, *args, **kwargs):
    """``ax.plot`` of one line reduced to the panel's pixel columns (:func:`envelope`)."""
    tt, yy = envelope(t, y, _columns(ax))
    return ax.plot(tt, yy, *args, **kwargs)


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
    lines = _title(fig, f"Joint positions (paper Fig. 3): {result.controller}")
    axes = _joint_axes(fig, _names(result), "q [rad]", title_lines=lines)
    for i, ax in enumerate(axes):
        _plot(ax, result.t, result.q[:, i], label="q", **_LINE)
        _plot(ax, result.t, result.q_d[:, i], label="q_d", **_REF)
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
    lines = _title(fig, f"Requested torques (paper Fig. 6): {result.controller}")
    axes = _joint_axes(fig, _names(result), "tau [N m]", title_lines=lines)
    clipped = bool(np.any(result.saturated))
    for i, ax in enumerate(axes):
        _plot(ax, result.t, result.tau[:, i], label="tau", **_LINE)
        if clipped:
            _plot(ax, result.t, result.tau_commanded[:, i], ":", lw=0.8, label="commanded")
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
    lines = _title(fig, f"Sliding variable (eq. 36): {result.controller}")
    left, right = fig.subplots(1, 2)
    _margins(fig, 1, 2, lines)
    for i, name in enumerate(_names(result)):
        _plot(left, result.t, S[:, i], label=name, **_LINE)
    _dress(left, title="S_i", xlabel="time [s]", ylabel="S [rad/s]")
    left.legend(fontsize="small")
    norm = np.linalg.norm(S, axis=1)
    _plot(right, result.t, np.where(norm > 0, norm, np.nan), color="k", **_LINE)
    if np.any(norm > 0):
        right.set_yscale("log")
    _dress(right, title="||S|| (log scale)", xlabel="time [s]", ylabel="||S|| [rad/s]")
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
    lines = _title(fig, f"{title}, comparison")
    panes = [fig] if zoom_after is None else list(fig.subfigures(1, 2))
    axes = _joint_axes(panes[0], _names(first), ylabel, title_lines=lines)
    _overlay_lines(axes, results, signal, after=None)
    if signal == "q":
        for i, ax in enumerate(axes):
            _plot(ax, first.t, first.q_d[:, i], label="q_d", **_REF)
    axes[0].legend(fontsize="small")
    if zoom_after is not None:
        zoomed = _joint_axes(panes[1], _names(first), ylabel, title_lines=lines)
        zoomed[0].annotate(
            f"zoom, t >= {zoom_after:g} s",
            (0.5, 1.0),
            xycoords=panes[1].transSubfigure,
            xytext=(0, -4),
            textcoords="offset points",
            ha="center",
            va="top",
        )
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


def run_plot_jobs(
    result: SimulationResult,
    directory: Path,
    delta: float | None = None,
    effort_limit: float | Sequence[float] | np.ndarray | None = None,
    zoom_after: float = 2.0,
) -> list[Callable[[], Path | None]]:
    """The figures of :func:`write_run_plots` as jobs for :func:`draw`, heaviest first."""
    return [
        functools.partial(plot_positions, result, directory / "positions.png"),
        functools.partial(plot_torques, result, directory / "torques.png", effort_limit),
        functools.partial(plot_errors, result, directory / "errors.png", zoom_after, delta),
        functools.partial(plot_sliding, result, directory / "sliding.png"),
    ]


def draw(jobs: Sequence[Callable[[], object]]) -> None:
    """Run figure jobs (each writes its own PNG), half of them in a forked process.

    A figure costs matplotlib's Python (its artists, ticks and text) far more than the pixels
    of its lines, and runs on one core; with two cores or more and a ``fork``, every other job
    (heaviest first) is drawn by a child process on another core while this one draws the
    rest. The child writes only its own files and ends with ``os._exit``; a job it could not
    finish (an error, Ctrl-C) is drawn here again, and this process waits for it (killing it
    on an interrupt) before it returns or raises, so nothing it writes outlives the call.
    """
    jobs = list(jobs)
    if len(jobs) < 2 or not _can_fork():
        for job in jobs:
            job()
        return
    _prepare_matplotlib()  # once, here: the child inherits it instead of importing it again
    mine, theirs = jobs[0::2], jobs[1::2]
    pid = os.fork()
    if pid == 0:  # the child: its jobs, then gone without running any of the parent's cleanup
        status = 1
        try:
            for job in theirs:
                job()
            status = 0
        except BaseException:
            pass
        finally:
            os._exit(status)
    try:
        for job in mine:
            job()
    except BaseException:
        _stop(pid)
        raise
    if _wait(pid) != 0:
        for job in theirs:
            job()


def _prepare_matplotlib() -> None:
    """Import what drawing needs and load the default font (0.5 to 1 s the first time)."""
    from matplotlib import font_manager
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    from matplotlib.figure import Figure  # noqa: F401
    from matplotlib.ticker import MaxNLocator  # noqa: F401

    font_manager.get_font(font_manager.findfont(font_manager.FontProperties()))


def _can_fork() -> bool:
    """A ``fork`` that is cheap and safe here (Linux) and a second core to run the child on."""
    if not hasattr(os, "fork") or not sys.platform.startswith("linux"):
        return False
    return len(os.sched_getaffinity(0)) > 1


def _wait(pid: int) -> int:
    """The child's exit status (its jobs are then written, or it failed)."""
    while True:
        try:
            _, status = os.waitpid(pid, 0)
        except ChildProcessError:
            return 1
        except InterruptedError:
            continue
        return os.waitstatus_to_exitcode(status)


def _stop(pid: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGKILL)
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)


# -- helpers -------------------------------------------------------------------------------


def _errors_figure(result: SimulationResult, zoom_after: float, delta: float | None) -> Figure:
    """e_i over the run (Fig. 4) and, for t >= ``zoom_after``, each joint's envelope (Fig. 5).

    The zoom draws, per joint and pixel column, the smallest and the largest error as two thin
    lines of the joint's colour: a fast ripple then reads as its amplitude, and a joint with a
    smaller one shows inside the others instead of being painted over by their zig-zag.
    """
    fig = _figure(1)
    lines = _title(fig, f"Tracking errors: {result.controller}")
    main, zoom = fig.subplots(1, 2)
    _margins(fig, 1, 2, lines)
    after = result.t >= zoom_after
    columns = _columns(zoom)
    for i, name in enumerate(_names(result)):
        (line,) = _plot(main, result.t, result.e[:, i], label=name, **_LINE)
        if after.any():
            t_late, e_late = result.t[after], result.e[after, i]
            tt, high = upper_envelope(t_late, e_late, columns)
            _, low = upper_envelope(t_late, -e_late, columns)
            zoom.plot(tt, high, color=line.get_color(), lw=0.8)
            zoom.plot(tt, -low, color=line.get_color(), lw=0.8)
    if delta is not None:
        main.axhline(delta, label="delta-ball", **_REF)
        main.axhline(-delta, **_REF)
    _dress(
        main, title="Tracking errors (paper Fig. 4)", xlabel="time [s]", ylabel="e [rad]", pad=14
    )
    main.legend(fontsize="small")
    _dress(
        zoom, title=f"Zoomed, t >= {zoom_after:g} s (Fig. 5): min, max", xlabel="time [s]", pad=14
    )
    _apply_zoom(zoom, [(result.t, result.e)], zoom_after)
    for ax in (main, zoom):
        ax.grid(alpha=0.3)
    return fig


def _overlay_lines(
    axes: list[Axes], results: Mapping[str, SimulationResult], signal: str, after: float | None
) -> None:
    """One line per run and joint; on a zoom (``after``), each run's min and max per pixel
    column as two thin lines (as :func:`_errors_figure`), so one run's ripple hides no other."""
    for label, r in results.items():
        keep = slice(None) if after is None else r.t >= after
        y = getattr(r, signal)
        for i, ax in enumerate(axes):
            (line,) = _plot(ax, r.t[keep], y[keep, i], label=label, **_LINE)
            if after is not None and np.any(keep):
                line.remove()
                tt, high = upper_envelope(r.t[keep], y[keep, i], _columns(ax))
                _, low = upper_envelope(r.t[keep], -y[keep, i], _columns(ax))
                ax.plot(tt, high, color=line.get_color(), lw=0.8, label=label)
                ax.plot(tt, -low, color=line.get_color(), lw=0.8)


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
    fig = Figure(figsize=(width, max(FIGSIZE[1], 1.8 * rows)), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _title(fig: Figure, text: str) -> int:
    """The figure's title, wrapped to its width so that it stays inside the image; its lines."""
    import textwrap

    width = int(fig.get_figwidth() * _TITLE_CHARS_PER_INCH)
    wrapped = textwrap.wrap(text, width=width, break_on_hyphens=False) or [""]
    fig.suptitle("\n".join(wrapped), fontsize="medium", y=1.0 - 0.06 / fig.get_figheight())
    return len(wrapped)


def _margins(parent: Figure | SubFigure, rows: int, cols: int, title_lines: int) -> None:
    """Fixed margins in inches (room for the title's lines, tick labels, axis labels)."""
    width, height = _size(parent)
    top = _PANEL_TOP + 0.1 + title_lines * _TITLE_LINE
    row_height = (height - top - _BOTTOM) / rows
    parent.subplots_adjust(
        left=_LEFT / width,
        right=1.0 - _RIGHT / width,
        bottom=_BOTTOM / height,
        top=1.0 - top / height,
        wspace=(1.0 if cols > 1 else 0.0) / max((width - _LEFT - _RIGHT) / cols, 0.1),
        hspace=0.65 / max(row_height, 0.1) if rows > 1 else 0.0,
    )


def _size(parent: Figure | SubFigure) -> tuple[float, float]:
    """Width and height of a figure or subfigure [in]."""
    root = getattr(parent, "figure", None) or parent
    if parent is root:
        return root.get_figwidth(), root.get_figheight()
    return parent.bbox.width / root.dpi, parent.bbox.height / root.dpi


def _joint_axes(
    parent: Figure | SubFigure, names: list[str], ylabel: str, title_lines: int = 1
) -> list[Axes]:
    """One titled panel per joint on the grid of :func:`_grid_shape`; spare cells hidden."""
    n = len(names)
    rows, cols = _grid_shape(n)
    grid = parent.subplots(rows, cols, squeeze=False).ravel()
    _margins(parent, rows, cols, title_lines)
    for ax in grid[n:]:
        ax.set_visible(False)
    for k, (ax, name) in enumerate(zip(grid, names, strict=False)):
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize="small")
        _dress(
            ax,
            title=name,
            xlabel="time [s]" if k + cols >= n else None,
            ylabel=ylabel if k % cols == 0 else None,
            fontsize="small",
        )
    return list(grid[:n])


def _dress(
    ax: Axes,
    *,
    title: str | None = None,
    xlabel: str | None = None,
    ylabel: str | None = None,
    fontsize: str = "medium",
    pad: float = 6.0,
) -> None:
    """Title and axis labels at fixed places, and at most 5 ticks an axis (``pad`` [points]
    between the panel and its title: room for a tick multiplier such as 1e-5).

    matplotlib otherwise measures every tick label to place the title and the axis labels, at
    each draw: most of a figure's cost. The margins of :func:`_margins` leave room for them.
    """
    from matplotlib.ticker import MaxNLocator

    width, height = _axes_size(ax)
    if title is not None:
        ax.set_title(title, fontsize=fontsize, y=1.0, pad=pad)
    if xlabel is not None:
        ax.set_xlabel(xlabel, fontsize=fontsize)
        ax.xaxis.set_label_coords(0.5, -0.27 / height)
    if ylabel is not None:
        ax.set_ylabel(ylabel, fontsize=fontsize)
        ax.yaxis.set_label_coords(-0.5 / width, 0.5)
    ax.xaxis.set_major_locator(MaxNLocator(4))
    if ax.get_yscale() == "linear":
        ax.yaxis.set_major_locator(MaxNLocator(4))


def _axes_size(ax: Axes) -> tuple[float, float]:
    """Width and height of a panel [in]."""
    dpi = (getattr(ax.figure, "figure", None) or ax.figure).dpi
    return ax.bbox.width / dpi, ax.bbox.height / dpi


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
    fig.savefig(path, format="png", dpi=DPI, pil_kwargs={"compress_level": 1})
    return path
