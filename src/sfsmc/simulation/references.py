"""Reference trajectories q_d(t) with analytic velocity and acceleration.

Every reference is at least C2 in time, so the tracking error e = q - q_d and its derivative
(eq 36) never jump because of the reference, and evaluates q_d, v_d = dq_d/dt and
a_d = d2q_d/dt2 analytically (no finite differences). ``evaluate(t)`` takes a time in [s]
(a float, giving three arrays of shape (n,)) or a 1-D array of times (giving three arrays of
shape (len(t), n)). Positions are in [rad] (or [m] for prismatic joints), velocities in
[rad/s] and accelerations in [rad/s^2].

References
----------
- :class:`PaperExponential` -- eq 73 (2-DOF arm) and its first joint (Section V, 1-DOF link).
- :class:`Sinusoid` -- offset + amplitude sin(2 pi f t + phase) per joint; eq 91 is
  ``Sinusoid(0, 1, 0.25, 0)`` (sin(0.5 pi t)).
- :class:`Quintic` -- rest-to-rest point to point move, holding its end points outside.
- :class:`MinimumJerkSpline` -- minimum-jerk (quintic) spline through waypoints, at rest at
  both ends, holding its end points outside.
- :class:`CsvReference` -- sampled data from a CSV file, smoothed by a cubic smoothing spline.

Spec format
-----------
:func:`reference_from_spec` builds a reference from a TOML table such as::

    [reference]
    kind = "quintic"
    start = [0.0, 0.5]      # [rad]; a scalar is used for every joint
    goal = 1.0              # [rad]
    duration = 2.0          # [s], > 0
    t0 = 0.5                # [s], optional (0)

Keys per kind (``kind`` is always required); every number must be finite, a scalar is
broadcast to the n joints and a vector must have exactly n entries:

- ``paper``: no other key; the robot must have 1 or 2 joints (eq 73, Section V).
- ``sinusoid``: ``amplitude`` [rad], ``frequency`` [Hz] (>= 0), optional ``offset`` [rad]
  (0) and ``phase`` [rad] (0).
- ``quintic``: ``start`` [rad], ``goal`` [rad], ``duration`` [s] (> 0), optional ``t0`` [s] (0).
- ``minimum_jerk``: ``times`` [s] (k >= 2 strictly increasing values) and ``positions``
  [rad] (k entries, each a scalar or a list of n values).
- ``csv``: ``file`` (a path, relative to the scenario file's folder) and optional
  ``smoothing`` (the smoothing spline's penalty weight lambda [s^3], >= 0; omitted: chosen per
  joint by generalised cross-validation). See :class:`CsvReference` for the file format.
"""

from __future__ import annotations

import csv
import math
import re
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import MissingFileError, ScenarioError

if TYPE_CHECKING:  # scipy.interpolate costs 0.7 s to import: only the splines below need it
    from scipy.interpolate import BSpline
from ..specs import (
    FieldError,
    as_scalar,
    as_vector,
    check_keys,
    check_kind,
    finite_float,
    float_array,
    fmt,
    spec_scalar,
    spec_vector,
    under,
)

__all__ = [
    "CsvReference",
    "MinimumJerkSpline",
    "PaperExponential",
    "Quintic",
    "Reference",
    "Sinusoid",
    "reference_from_spec",
]

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


# --- references ------------------------------------------------------------------------------


class Reference(ABC):
    """A C2 reference trajectory q_d(t) for ``n`` joints.

    Subclasses implement :meth:`_evaluate` on a 1-D array of times; :meth:`evaluate` adds the
    scalar/vector dispatch. ``n`` is provided by each subclass (a field or a property).
    """

    n: int

    @property
    def span(self) -> tuple[float, float]:
        """Times [s] at which the reference is defined (everywhere unless overridden)."""
        return (-math.inf, math.inf)

    def evaluate(self, t: float | np.ndarray) -> Triple:
        """Desired position, velocity and acceleration at time ``t`` in [s].

        A scalar ``t`` gives three arrays of shape (n,); a 1-D array gives shape (len(t), n).
        """
        times = np.asarray(t, dtype=float)
        if times.ndim > 1:
            raise ValueError(f"t must be a scalar or a 1-D array, got shape {times.shape}")
        q, v, a = self._evaluate(np.atleast_1d(times))
        if times.ndim == 0:
            return q[0], v[0], a[0]
        return q, v, a

    @abstractmethod
    def _evaluate(self, t: np.ndarray) -> Triple:
        """(q_d, v_d, a_d), each of shape (len(t), n), for a 1-D array of times [s]."""


@dataclass(frozen=True)
class PaperExponential(Reference):
    """The paper's reference, eq 73 (and Section V for ``joints=1``), in [rad].

    q_d1 = 1.25 - 7/5 e^-t + 7/20 e^-4t and q_d2 = 1.25 + e^-t - 1/4 e^-4t, so
    q_d(0) = [0.2, 2.0], v_d(0) = 0 and q_d -> [1.25, 1.25] as t -> inf. ``joints=1`` keeps
    q_d1 only (the 1-DOF link of Section V). The formula is used for t < 0 too (it grows
    like e^-4t there); the paper's runs start at t = 0.
    """

    joints: int = 2

    # rows: joints; columns: constant, coefficient of e^-t, coefficient of e^-4t
    _COEFFS = np.array([[1.25, -7 / 5, 7 / 20], [1.25, 1.0, -1 / 4]])

    def __post_init__(self) -> None:
        if isinstance(self.joints, bool) or self.joints not in (1, 2):
            raise FieldError(
                "PaperExponential", "joints", f" = {fmt(self.joints)} must be 1 or 2 (eq 73)"
            )

    @property
    def n(self) -> int:
        return self.joints

    def _evaluate(self, t: np.ndarray) -> Triple:
        e1, e4 = np.exp(-t), np.exp(-4 * t)
        one, zero = np.ones_like(t), np.zeros_like(t)
        # basis (1, e^-t, e^-4t) and its first two time derivatives, shape (3, len(t), 3)
        basis = np.array([[one, e1, e4], [zero, -e1, -4 * e4], [zero, e1, 16 * e4]])
        q, v, a = basis.transpose(0, 2, 1) @ self._COEFFS[: self.joints].T
        return q, v, a


@dataclass(frozen=True, eq=False)
class Sinusoid(Reference):
    """q_d,i(t) = offset_i + amplitude_i sin(2 pi frequency_i t + phase_i).

    offset and amplitude in [rad], frequency in [Hz] (>= 0), phase in [rad]. Each argument
    is a scalar or a sequence of n values; scalars are broadcast to the common length.
    """

    offset: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray

    def __post_init__(self) -> None:
        keys = ("offset", "amplitude", "frequency", "phase")
        arrays = [float_array("Sinusoid", k, getattr(self, k), 1) for k in keys]
        try:
            arrays = np.broadcast_arrays(*arrays)
        except ValueError:
            lengths = ", ".join(f"{k}: {len(a)}" for k, a in zip(keys, arrays, strict=True))
            raise FieldError(
                "Sinusoid", "amplitude", f" and the other arguments have lengths {lengths}"
            ) from None
        for key, arr in zip(keys, arrays, strict=True):
            arr = np.array(arr)  # broadcast views are not contiguous copies
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        if np.any(self.frequency < 0):
            raise FieldError("Sinusoid", "frequency", f" = {fmt(self.frequency)} must be >= 0")

    @property
    def n(self) -> int:
        return len(self.offset)

    def _evaluate(self, t: np.ndarray) -> Triple:
        w = 2 * np.pi * self.frequency  # [rad/s]
        arg = w * t[:, None] + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return self.offset + self.amplitude * s, self.amplitude * w * c, -self.amplitude * w**2 * s


def _quintic_blend(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its first two derivatives, tau in [0, 1].

    s' and s'' vanish at tau = 0 and 1, so clipping tau outside [0, 1] holds the end points
    with zero velocity and acceleration and keeps the result C2.
    """
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10 + tau * (-15 + 6 * tau))
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


@dataclass(frozen=True, eq=False)
class Quintic(Reference):
    """Rest-to-rest quintic move from ``start`` to ``goal`` (both [rad], length n).

    Starts at ``t0`` [s] and lasts ``duration`` [s] (> 0), with zero velocity and acceleration
    at both ends; q_d = start before t0 and q_d = goal after t0 + duration. C2 everywhere
    (the jerk jumps at the two ends).
    """

    start: np.ndarray
    goal: np.ndarray
    duration: float
    t0: float = 0.0

    def __post_init__(self) -> None:
        start = float_array("Quintic", "start", self.start, 1)
        goal = float_array("Quintic", "goal", self.goal, 1)
        if start.shape != goal.shape:
            raise FieldError("Quintic", "goal", f" has {len(goal)} values, start has {len(start)}")
        duration = finite_float("Quintic", "duration", self.duration)
        if duration <= 0:
            raise FieldError("Quintic", "duration", f" = {fmt(duration)} must be > 0")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", goal)
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "t0", finite_float("Quintic", "t0", self.t0))

    @property
    def n(self) -> int:
        return len(self.start)

    def _evaluate(self, t: np.ndarray) -> Triple:
        s, ds, dds = _quintic_blend((t - self.t0) / self.duration)
        step = self.goal - self.start
        q = self.start + step * s[:, None]
        v = step * (ds / self.duration)[:, None]
        a = step * (dds / self.duration**2)[:, None]
        return q, v, a


@dataclass(frozen=True, eq=False)
class MinimumJerkSpline(Reference):
    """Minimum-jerk trajectory through waypoints, at rest at both ends.

    ``times`` [s]: k >= 2 strictly increasing values; ``positions`` [rad]: shape (k, n) (or
    (k,) for one joint). The curve minimising the integral of the squared jerk through the
    waypoints with zero end velocity and acceleration is the quintic spline with knots at
    the waypoints (C4 inside, built with ``make_interp_spline(k=5)``); with two waypoints it
    is :class:`Quintic`. Outside [times[0], times[-1]] the end points are held (zero velocity
    and acceleration, so the whole curve stays C2).
    """

    times: np.ndarray
    positions: np.ndarray
    _splines: tuple[BSpline, BSpline, BSpline] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        times = float_array("MinimumJerkSpline", "times", self.times, 1)
        try:
            positions = np.array(self.positions, dtype=float)
        except (TypeError, ValueError):
            raise FieldError(
                "MinimumJerkSpline", "positions", f" = {fmt(self.positions)} must be numbers"
            ) from None
        if positions.ndim == 1:  # one joint
            positions = positions[:, None]
        positions = float_array("MinimumJerkSpline", "positions", positions, 2)
        if len(times) < 2:
            raise FieldError(
                "MinimumJerkSpline", "times", f" = {fmt(times)} must have at least 2 values"
            )
        if positions.shape[0] != len(times):
            raise FieldError(
                "MinimumJerkSpline",
                "positions",
                f" has {positions.shape[0]} waypoints, times has {len(times)}",
            )
        steps = np.diff(times)
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0)) + 1
            raise FieldError(
                "MinimumJerkSpline",
                "times",
                f"[{i}] = {fmt(times[i])} must be > times[{i - 1}] = {fmt(times[i - 1])}",
            )
        rest = [(1, np.zeros(positions.shape[1])), (2, np.zeros(positions.shape[1]))]
        from scipy.interpolate import make_interp_spline

        spline = make_interp_spline(times, positions, k=5, bc_type=(rest, rest))
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "_splines", (spline, spline.derivative(1), spline.derivative(2)))

    @property
    def n(self) -> int:
        return self.positions.shape[1]

    def _evaluate(self, t: np.ndarray) -> Triple:
        inside = (t >= self.times[0]) & (t <= self.times[-1])
        tc = np.clip(t, self.times[0], self.times[-1])
        p, dp, ddp = self._splines
        # at the ends the spline's derivatives are ~1e-16, not 0; outside they are exactly 0
        return p(tc), dp(tc) * inside[:, None], ddp(tc) * inside[:, None]


_TIME_HEADER = re.compile(r"^\s*(t|time)\s*([\[(][^\])]*[\])])?\s*$", re.IGNORECASE)
_MIN_CSV_ROWS = 5  # make_smoothing_spline needs at least 5 samples


@dataclass(frozen=True, eq=False)
class CsvReference(Reference):
    """A reference read from a CSV file of samples (t, q_1, ..., q_n), smoothed.

    File format: comma-separated, a header row first whose first column is ``t`` or ``time``
    (a unit such as ``t [s]`` is allowed) followed by one column per joint, then at least 5
    rows of finite numbers with strictly increasing t [s]. Blank lines and lines starting with
    ``#`` are skipped. Error messages name the file and the row (its line number in the file).

    Each joint is fitted with a cubic smoothing spline (``scipy.interpolate.
    make_smoothing_spline``, C2, knots at the samples); ``smoothing`` is its penalty weight
    lambda [s^3] (>= 0, 0 interpolates the samples), or None to choose lambda per joint by
    generalised cross-validation. The fit is a natural spline: its acceleration is pulled to 0
    at the first and last sample, so keep some data beyond the time window that matters.

    The reference is not extrapolated: evaluating outside the sampled span [t_first, t_last]
    (see :attr:`span`) raises :class:`ScenarioError`. Holding the last value would make the
    velocity jump (the fit does not end at rest), which the controller would see as a step in
    the error derivative; supply samples covering the whole run (from t <= 0) instead.
    """

    file: Path
    n: int | None = None
    smoothing: float | None = None
    _spline: tuple[BSpline, BSpline, BSpline] = field(init=False, repr=False)
    _span: tuple[float, float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        path = Path(self.file).expanduser()
        object.__setattr__(self, "file", path)
        if self.n is not None and (
            isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1
        ):
            raise FieldError("CsvReference", "n", f" = {fmt(self.n)} must be an integer >= 1")
        if self.smoothing is not None:
            lam = finite_float("CsvReference", "smoothing", self.smoothing)
            if lam < 0:
                raise FieldError("CsvReference", "smoothing", f" = {fmt(lam)} must be >= 0")
            object.__setattr__(self, "smoothing", lam)
        t, q = _read_samples(path, self.n)
        object.__setattr__(self, "n", q.shape[1])
        from scipy.interpolate import BSpline, make_smoothing_spline

        fits = [make_smoothing_spline(t, q[:, j], lam=self.smoothing) for j in range(q.shape[1])]
        # the knots depend on t only, so the joints share them: one vector-valued spline
        knots = fits[0].t
        assert all(np.array_equal(f.t, knots) for f in fits)
        spline = BSpline(knots, np.column_stack([f.c for f in fits]), fits[0].k)
        object.__setattr__(self, "_spline", (spline, spline.derivative(1), spline.derivative(2)))
        object.__setattr__(self, "_span", (float(t[0]), float(t[-1])))

    @property
    def span(self) -> tuple[float, float]:
        """First and last sample times [s]; the reference is defined only in between."""
        return self._span

    def _evaluate(self, t: np.ndarray) -> Triple:
        lo, hi = self._span
        slack = 1e-9 * max(1.0, hi - lo)  # accept round-off in the caller's time grid
        outside = (t < lo - slack) | (t > hi + slack)
        if np.any(outside):
            bad = float(t[np.argmax(outside)])
            raise ScenarioError(
                f"{self.file}: t = {bad:.6g} [s] is outside the sampled span "
                f"[{lo:.6g}, {hi:.6g}] [s]; the csv reference is not extrapolated"
            )
        tc = np.clip(t, lo, hi)
        p, dp, ddp = self._spline
        return p(tc), dp(tc), ddp(tc)


def _read_samples(path: Path, n: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Validated (t, q) from a reference CSV file: shapes (k,) and (k, n)."""
    if not path.exists():
        raise MissingFileError(f"reference file {path} does not exist")
    if not path.is_file():
        raise ScenarioError(f"{path}: not a file")
    rows: list[tuple[int, list[str]]] = []  # (line number, cells), blank and # lines dropped
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            reader = csv.reader(handle, skipinitialspace=True)
            for row in reader:
                cells = [cell.strip() for cell in row]
                if any(cells) and not cells[0].startswith("#"):
                    rows.append((reader.line_num, cells))
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({err.reason})") from None
    except csv.Error as err:
        raise ScenarioError(f"{path}: not a valid CSV file ({err})") from None
    if not rows:
        raise ScenarioError(f"{path}: empty file, expected a header row 't, q_1, ..., q_n'")

    line, header = rows[0]
    if any(_is_number(cell) for cell in header):
        raise ScenarioError(
            f"{path}: row {line}: expected a header row 't, q_1, ..., q_n', got numbers"
        )
    if not _TIME_HEADER.match(header[0]):
        raise ScenarioError(
            f"{path}: row {line}: the first column must be the time 't' or 'time', "
            f"got {header[0]!r}"
        )
    if len(header) < 2:
        raise ScenarioError(f"{path}: row {line}: no joint column after {header[0]!r}")
    if n is not None and len(header) - 1 != n:
        raise ScenarioError(
            f"{path}: row {line}: {len(header) - 1} joint columns, expected n = {n}"
        )

    data = np.empty((len(rows) - 1, len(header)))
    for i, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise ScenarioError(
                f"{path}: row {line}: {len(row)} values, expected {len(header)} (as in the header)"
            )
        for j, cell in enumerate(row):
            try:
                value = float(cell)
            except ValueError:
                raise ScenarioError(
                    f"{path}: row {line}, column {header[j]!r}: {cell!r} is not a number"
                ) from None
            if not math.isfinite(value):
                raise ScenarioError(
                    f"{path}: row {line}, column {header[j]!r}: {cell!r} is not finite"
                )
            data[i, j] = value
        if i > 0 and data[i, 0] <= data[i - 1, 0]:
            raise ScenarioError(
                f"{path}: row {line}: t = {data[i, 0]:.6g} is not greater than "
                f"t = {data[i - 1, 0]:.6g} on row {rows[i][0]}; time must be strictly increasing"
            )
    if len(data) < _MIN_CSV_ROWS:
        raise ScenarioError(
            f"{path}: {len(data)} data rows, the smoothing spline needs at least {_MIN_CSV_ROWS}"
        )
    return data[:, 0], data[:, 1:]


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


# --- spec ------------------------------------------------------------------------------------

_KINDS = ("paper", "sinusoid", "quintic", "minimum_jerk", "csv")


def reference_from_spec(
    spec: Mapping[str, Any], n: int, base_dir: Path | None = None, *, where: str = "reference"
) -> Reference:
    """Build a reference for ``n`` joints from a TOML table (format in the module docstring).

    ``base_dir`` is the folder relative paths (``file`` of kind ``csv``) are resolved against,
    normally the scenario file's folder; None means the current directory. ``where`` is the
    table's name used in error messages. Raises :class:`ScenarioError` (one line naming the
    key, its value and the rule) or :class:`MissingFileError`.
    """
    kind = check_kind(spec, where, _KINDS)
    with under(where):
        if kind == "paper":
            check_keys(spec, where, [])
            if n not in (1, 2):
                raise ScenarioError(
                    f"{where}.kind = 'paper' (eq 73) defines 1 or 2 joints, the robot has n = {n}"
                )
            return PaperExponential(joints=n)
        if kind == "sinusoid":
            check_keys(spec, where, ["amplitude", "frequency"], ["offset", "phase"])
            return Sinusoid(
                offset=spec_vector(spec, "offset", where, n, 0.0),
                amplitude=spec_vector(spec, "amplitude", where, n),
                frequency=spec_vector(spec, "frequency", where, n),
                phase=spec_vector(spec, "phase", where, n, 0.0),
            )
        if kind == "quintic":
            check_keys(spec, where, ["start", "goal", "duration"], ["t0"])
            return Quintic(
                start=spec_vector(spec, "start", where, n),
                goal=spec_vector(spec, "goal", where, n),
                duration=spec_scalar(spec, "duration", where),
                t0=spec_scalar(spec, "t0", where, 0.0),
            )
        if kind == "minimum_jerk":
            check_keys(spec, where, ["times", "positions"])
            times, positions = spec["times"], spec["positions"]
            if not isinstance(times, list | tuple):
                raise ScenarioError(f"{where}.times = {fmt(times)} must be a list of numbers")
            if not isinstance(positions, list | tuple) or len(positions) != len(times):
                count = len(positions) if isinstance(positions, list | tuple) else "not a list"
                raise ScenarioError(
                    f"{where}.positions must be a list of {len(times)} waypoints "
                    f"(one per entry of times), got {count}"
                )
            rows = [as_vector(p, f"{where}.positions[{i}]", n) for i, p in enumerate(positions)]
            stamps = [as_scalar(v, f"{where}.times[{i}]") for i, v in enumerate(times)]
            return MinimumJerkSpline(times=np.array(stamps), positions=np.array(rows))
        # kind == "csv"
        check_keys(spec, where, ["file"], ["smoothing"])
        file = spec["file"]
        if not isinstance(file, str) or not file:
            raise ScenarioError(f"{where}.file = {fmt(file)} must be a non-empty path string")
        path = Path(file).expanduser()
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        return CsvReference(file=path, n=n, smoothing=spec_scalar(spec, "smoothing", where))
