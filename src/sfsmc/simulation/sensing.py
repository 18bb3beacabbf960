"""The measurement chain the controller sees: encoder, noise, velocity estimate, delay.

The plant integrates the true state; at every control sample the controller receives

    q_meas = round((q + w) / r) r,        w ~ N(0, sigma^2) white, seeded,
    v_meas = exact q_dot, or an estimate from the q_meas samples,

both delayed by ``delay`` samples. Quantization rounds to the nearest multiple of the
resolution r (an encoder of 2 pi / r counts per turn; ties to even, as ``numpy.rint``); the
noise is added before it (the sensor digitises a noisy signal), so q_meas stays on the grid.
The velocity estimators (``velocity``):

- ``exact``: the plant's q_dot (today's behaviour; a tachometer);
- ``difference``: the backward difference (q_meas,m - q_meas,m-1) / dt;
- ``filtered``: that difference through a first-order low-pass of cutoff f_c [Hz], discretized
  exactly for a piecewise-constant input: y_m = y_(m-1) + a (d_m - y_(m-1)), a = 1 -
  exp(-2 pi f_c dt);
- ``differentiator``: Levant's robust exact differentiator of order k (default 1) on q_meas,
  implicitly discretized (:mod:`sfsmc.simulation.differentiator`); its gain L is a number or
  ``"auto"``, derived per joint from the accelerations the run needs
  (:meth:`SensingSettings.resolve_gain`): those of the reaching phase until the design's
  bound on it, ``differentiator_switch_time``, then those of tracking,
  ``differentiator_tracking_gain`` (a variable gain, Levant and Livne 2018);
- ``observer``: the commanded torque through the nominal model's forward dynamics, corrected
  by q_meas (a steady-state Kalman filter of position, velocity and the acceleration the model
  misses, :mod:`sfsmc.simulation.observer`); ``observer_rate`` [rad/s^3] tunes how fast it
  believes that missed acceleration changes.

At the first sample after :meth:`Sensor.reset` the estimators have no past: they output the
initial velocity given to reset (what the controller knows at the start) and start from the
first measured position. A delay of d samples hands out the values measured d samples earlier;
before the start, the first sample's values.

The per-sample work is one compiled function (:func:`measure_sample`, numba), plus one for the
differentiator (:func:`sfsmc.simulation.differentiator.differentiator_step`).

Noise streams: run b of a batch draws from ``numpy.random.Generator(PCG64(SeedSequence(seed,
spawn_key=(b,))))``, the b-th child of ``SeedSequence(seed).spawn``, so a batch and the same
runs simulated one by one see the same noise (:func:`noise_generator`).

TOML (a ``[sensing]`` table; every key optional)::

    [sensing]
    position_resolution = 5.99e-6   # [rad or m]; 2 pi / 2^20, 0 = none
    position_noise = 5e-5           # standard deviation [rad or m], 0 = none
    velocity = "differentiator"     # exact | difference | filtered | differentiator | observer
    differentiator_order = 1        # differentiator only (1 to 5, default 1)
    differentiator_gain = "auto"    # differentiator only: "auto" or L [rad/s^(k+1)]
    # differentiator_tracking_gain = "auto"  # L after the switch time ("auto" with an auto gain)
    # differentiator_switch_time = "auto"    # [s]; "auto": the design's reaching bound T_r
    delay = 1                       # [samples], an integer >= 0
    seed = 0
    stream = 0                      # which of the seed's noise streams a single run draws
    # filter_cutoff = 50.0          # [Hz], required by (and only by) velocity = "filtered"
    # observer_rate = "auto"        # default; or [rad/s^3], one or per joint (observer only)
    # observer_resonance = "auto"   # default: the disturbance's dominant tone [Hz]; or "none"
    # observer_resonance_rate = "auto"  # how fast that tone may drift [rad/s^3], or per joint
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from ..control.measurement import (
    DEFAULT_OBSERVER_RATE,
    DEFAULT_ORDER,
    ESTIMATORS,
    MeasurementSetup,
    resonance_coefficients,
)
from ..exceptions import ScenarioError, SimulationError
from ..specs import FieldError, fmt, under
from .differentiator import (
    LEVANT_2003_LAMBDAS,
    Differentiator,
    differentiator_step,
    lipschitz_constant,
)
from .observer import Acceleration, JointObserver

if TYPE_CHECKING:
    pass

__all__ = [
    "VELOCITY_ESTIMATORS",
    "SensingSettings",
    "Sensor",
    "describe_sensing",
    "first_measurement",
    "noise_generator",
]

#: Velocity modes of :func:`measure_sample`.
POSITION_ONLY, DIFFERENCE, FILTERED = 0, 1, 2


@njit(cache=True)
def measure_sample(
    q_true: np.ndarray,
    noise: np.ndarray,
    settings: np.ndarray,
    mode: int,
    state: np.ndarray,
    q_out: np.ndarray,
    v_out: np.ndarray,
) -> None:
    """q_out = rint((q + std w) / r) r; then, by ``mode``, the velocity estimate in v_out.

    settings = (std, r, alpha, dt); state (2, N) = (previous q_meas, filter output), updated
    in place. ``POSITION_ONLY``: v_out and state untouched. ``DIFFERENCE``: v_out = (q_out -
    previous) / dt. ``FILTERED``: that difference d through filtered += alpha (d - filtered),
    v_out = filtered. std = 0 or r = 0 skip the noise (``noise`` is then not read) or the
    rounding.
    """
    std, resolution, alpha, dt = settings[0], settings[1], settings[2], settings[3]
    for i in range(q_true.shape[0]):
        x = q_true[i]
        if std > 0.0:
            x = x + std * noise[i]
        if resolution > 0.0:
            x = np.rint(x / resolution) * resolution
        q_out[i] = x
        if mode != POSITION_ONLY:
            difference = (x - state[0, i]) / dt
            state[0, i] = x
            if mode == FILTERED:
                state[1, i] = state[1, i] + alpha * (difference - state[1, i])
                v_out[i] = state[1, i]
            else:
                v_out[i] = difference


#: The velocity modes of :class:`Sensor` besides the kernel's (exact, differentiator, observer).
_EXACT, _DIFFERENTIATOR, _OBSERVER = -1, -2, -3

#: Header of :func:`sample_run`'s work array: std, resolution, alpha, dt, mode, delay, order,
#: and the sample at which the differentiator's tracking gain takes over (-1: none).
_HEADER = 8


@njit(cache=True)
def sample_run(
    k: int,
    q_true: np.ndarray,
    v_true: np.ndarray,
    noise: np.ndarray,
    seen: np.ndarray,
    work: np.ndarray,
) -> None:
    """Sample k >= 1 of one run's measurement on its loop's arrays (:meth:`Sensor.bind_run`):
    :func:`measure_sample`'s encoder on noise row k, the velocity of the mode (the exact one,
    the difference or filtered difference, or Levant's differentiator through
    :func:`differentiator_step`), then the delay line: rows k <= delay of ``seen`` (2, rows,
    n: q_seen, v_seen) take row 0's, this sample's estimate goes to row k + delay. The same
    calls, in the same order, as :meth:`Sensor.measure`; six arguments so that numba's
    dispatch stays cheap (about 0.13 us an array).

    work: header (std, resolution, alpha, dt, mode, delay, order, switch), then
    measure_sample's state (2, n), the sample's q and v (n each), and, for the differentiator,
    the tracking gain's L and 1 / (L h^(k+1)) (2, n), which replace the first 2n step
    constants at sample ``switch``, its implicit state (order + 3, n), its estimates
    (order + 1, n) and, to the end, its step constants (their layout is
    :func:`differentiator_step`'s own).
    """
    n = q_true.shape[0]
    mode, delay, order = int(work[4]), int(work[5]), int(work[6])
    at = _HEADER
    state = work[at : at + 2 * n].reshape((2, n))
    q = work[at + 2 * n : at + 3 * n]
    v = work[at + 3 * n : at + 4 * n]
    at += 4 * n
    row = noise[k] if work[0] > 0.0 else q  # q: not read when std = 0
    kernel_mode = mode if mode in (DIFFERENCE, FILTERED) else POSITION_ONLY
    measure_sample(q_true, row, work[:4], kernel_mode, state, q, v)
    if mode == _EXACT:
        v[:] = v_true
    elif mode == _DIFFERENTIATOR:
        tracking = work[at : at + 2 * n]
        at += 2 * n
        if k == int(work[7]):  # the reaching phase is over: the tracking gain from here on
            start = at + (order + 3) * n + (order + 1) * n
            work[start : start + 2 * n] = tracking
        implicit = work[at : at + (order + 3) * n].reshape((order + 3, n))
        at += (order + 3) * n
        estimates = work[at : at + (order + 1) * n].reshape((order + 1, n))
        differentiator_step(q, implicit, work[at + (order + 1) * n :], estimates)
        v[:] = estimates[1]
    if k <= delay:
        seen[:, k] = seen[:, 0]
    if k + delay < seen.shape[1]:
        seen[0, k + delay] = q
        seen[1, k + delay] = v


#: The accepted values of ``SensingSettings.velocity``.
VELOCITY_ESTIMATORS = ESTIMATORS  # exact, difference, filtered, differentiator, observer

#: Default order of the differentiator (readings item 35: order 1 has the smallest error)
DEFAULT_DIFFERENTIATOR_ORDER = DEFAULT_ORDER

#: Noise samples drawn per generator call (the stream does not depend on it).
NOISE_BLOCK = 512

_OWNER = "sensing"


#: Settings that only one estimator uses: key -> that estimator.
_ESTIMATOR_KEYS = {
    "filter_cutoff": "filtered",
    "differentiator_order": "differentiator",
    "differentiator_gain": "differentiator",
    "differentiator_tracking_gain": "differentiator",
    "differentiator_switch_time": "differentiator",
    "observer_rate": "observer",
    "observer_resonance": "observer",
    "observer_resonance_rate": "observer",
}


def _number(key: str, value: Any, unit: str, *, positive: bool = False) -> float:
    """A finite real >= 0 (or > 0), else a FieldError naming the key, the value and the rule."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise FieldError(_OWNER, key, f" = {fmt(value)} must be a number {unit}")
    value = float(value)
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        rule = "> 0" if positive else ">= 0"
        raise FieldError(_OWNER, key, f" = {fmt(value)} must be finite and {rule} {unit}")
    return value


def _integer(key: str, value: Any, rule: str, low: int, high: int | None = None) -> int:
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
    if not ok or value < low or (high is not None and value > high):
        raise FieldError(_OWNER, key, f" = {fmt(value)} must be {rule}")
    return int(value)


@dataclass(frozen=True)
class SensingSettings:
    """What the controller measures (module docstring), validated on construction.

    Attributes:
        position_resolution: Quantization step r [rad or m], >= 0; 0 = none.
        position_noise: Standard deviation of the white noise on q [rad or m], >= 0.
        velocity: One of :data:`VELOCITY_ESTIMATORS`.
        filter_cutoff: Cutoff f_c of ``filtered`` [Hz], > 0; required by it, refused otherwise.
        differentiator_order: k of ``differentiator`` (1 to 5; default 1); refused otherwise.
        differentiator_gain: L of ``differentiator``: ``"auto"`` (default; resolved from the
            robot by :meth:`resolve_gain`), a number > 0, or one per joint; refused otherwise.
            With a tracking gain, the L of the reaching phase only.
        differentiator_tracking_gain: L from ``differentiator_switch_time`` on: ``"auto"``
            (the default with an automatic gain under position noise or quantization: the
            accelerations of tracking, the reaching law's at |S| = 1 rad/s), a number > 0 or
            one per joint; None (the default with a gain given, or without noise): L stays
            ``differentiator_gain`` throughout.
        differentiator_switch_time: When the tracking gain takes over [s]: ``"auto"`` (the
            default with a tracking gain: the design's sampled bound on the reaching phase,
            T_r, valid from any start; resolved by :func:`sfsmc.cases.plan.with_switch_time`)
            or a number >= 0; refused without a tracking gain.
        observer_rate: ``observer``: the standard deviation of the change per second of the
            acceleration its model misses [rad/s^3]: None (default) or ``"auto"``, one per
            joint from the disturbance (:meth:`resolve_rate`, done by the plan; unresolved,
            :data:`sfsmc.control.measurement.DEFAULT_OBSERVER_RATE` on every joint), a
            number > 0, or one per joint; refused otherwise.
        delay: Samples between a measurement and the torque it produces, an integer >= 0.
        seed: Seed of the noise, an integer >= 0.
        stream: Which of the seed's noise streams a single run draws (:func:`noise_generator`;
            a campaign's run r draws stream r, and its worst_case.toml sets stream = r).
    """

    position_resolution: float = 0.0
    position_noise: float = 0.0
    velocity: str = "exact"
    filter_cutoff: float | None = None
    differentiator_order: int | None = None
    differentiator_gain: float | str | tuple[float, ...] | None = None
    differentiator_tracking_gain: float | str | tuple[float, ...] | None = None
    differentiator_switch_time: float | str | None = None
    observer_rate: float | str | tuple[float, ...] | None = None
    observer_resonance: float | str | None = None
    observer_resonance_rate: float | str | tuple[float, ...] | None = None
    delay: int = 0
    seed: int = 0
    stream: int = 0

    def __post_init__(self) -> None:
        for key in ("position_resolution", "position_noise"):
            self._put(key, _number(key, getattr(self, key), "[rad or m]"))
        if self.velocity not in VELOCITY_ESTIMATORS:
            accepted = ", ".join(VELOCITY_ESTIMATORS)
            rest = f" = {fmt(self.velocity)} is not known; accepted: {accepted}"
            raise FieldError(_OWNER, "velocity", rest)
        for key, user in _ESTIMATOR_KEYS.items():
            if self.velocity != user and getattr(self, key) is not None:
                rest = (
                    f" = {fmt(getattr(self, key))} is only used by velocity = '{user}' "
                    f"(velocity = {self.velocity!r})"
                )
                raise FieldError(_OWNER, key, rest)
        if self.velocity == "filtered":
            if self.filter_cutoff is None:
                raise FieldError(_OWNER, "filter_cutoff", " is required by velocity = 'filtered'")
            cutoff = _number("filter_cutoff", self.filter_cutoff, "[Hz]", positive=True)
            self._put("filter_cutoff", cutoff)
        if self.velocity == "differentiator":
            order = self.differentiator_order
            if order is None:
                order = DEFAULT_DIFFERENTIATOR_ORDER
            top = len(LEVANT_2003_LAMBDAS) - 1
            rule = f"an integer from 1 to {top}"
            self._put("differentiator_order", _integer("differentiator_order", order, rule, 1, top))
            self._put("differentiator_gain", _gain(self.differentiator_gain))
            tracking, switch = self.differentiator_tracking_gain, self.differentiator_switch_time
            if tracking is None and self.differentiator_gain == "auto" and self.position_std > 0:
                # an automatic gain follows the run's two phases where it pays: under noise.
                # Without it the differentiator is on its sliding set, the backward difference
                # whatever L, so a smaller L could only lose that set (clean certify of UR5
                # from anywhere: 4 to 35 of 50 runs diverged when it did)
                tracking = "auto"
            if tracking is not None:
                key = "differentiator_tracking_gain"
                self._put(key, _gain(tracking, key))
                self._put("differentiator_switch_time", _switch_time(switch))
            elif switch is not None:
                raise FieldError(
                    _OWNER,
                    "differentiator_switch_time",
                    f" = {fmt(switch)} needs a differentiator_tracking_gain (the L it switches to)",
                )
        if self.observer_rate is not None:
            self._put("observer_rate", _rate(self.observer_rate))
        if self.velocity == "observer":
            tone = _resonance(self.observer_resonance)
            self._put("observer_resonance", tone)
            drift = self.observer_resonance_rate
            if tone == "none":
                if drift is not None:
                    raise FieldError(
                        _OWNER,
                        "observer_resonance_rate",
                        f" = {fmt(drift)} needs an observer_resonance (it is 'none')",
                    )
            else:
                key = "observer_resonance_rate"  # 0 on a joint: no mode there
                self._put(key, "auto" if drift is None else _rate(drift, key, positive=False))
        self._put("delay", _integer("delay", self.delay, "an integer number of samples >= 0", 0))
        self._put("seed", _integer("seed", self.seed, "an integer >= 0", 0))
        self._put("stream", _integer("stream", self.stream, "an integer >= 0", 0))

    def _put(self, key: str, value: Any) -> None:
        object.__setattr__(self, key, value)  # the dataclass is frozen

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], where: str = "sensing") -> SensingSettings:
        """Build from a TOML table; an unknown key is refused with the accepted ones listed."""
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{where} = {fmt(table)} must be a table")
        accepted = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(table) - set(accepted))
        if unknown:
            raise ScenarioError(
                f"{where}: unknown key '{unknown[0]}' (accepted: {', '.join(accepted)})"
            )
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
        with under(where):
            return cls(**values)

    @property
    def position_std(self) -> float:
        """The measured position's error as one standard deviation [rad or m]: the noise's and
        the quantization's (a uniform error over one step r: r / sqrt(12))."""
        return math.hypot(self.position_noise, self.position_resolution / math.sqrt(12.0))

    def setup(self) -> MeasurementSetup:
        """These settings as the design sees them (:mod:`sfsmc.control.measurement`)."""
        return MeasurementSetup(
            velocity=self.velocity,
            delay=self.delay,
            filter_cutoff=self.filter_cutoff,
            differentiator_order=self.differentiator_order,
            position_std=self.position_std,
            observer_rate=self.observer_rate,
            differentiator_gain=self._smallest_gain(),
            observer_resonance=self.observer_resonance
            if isinstance(self.observer_resonance, float)
            else None,
            observer_resonance_rate=None
            if self.observer_resonance_rate in (None, "auto")
            else self.observer_resonance_rate,
        )

    def _smallest_gain(self) -> float | tuple[float, ...] | None:
        """The differentiator's smallest L per joint over the run (None: not resolved): the
        design keeps the estimate's acceleration noise within it on every joint, and the
        tracking gain, where there is one, is the smaller."""
        gains = [self.differentiator_gain, self.differentiator_tracking_gain]
        if any(g == "auto" for g in gains) or gains[0] is None:
            return None
        if gains[1] is None:
            return gains[0]
        smallest = np.minimum(*(np.atleast_1d(np.asarray(g, dtype=float)) for g in gains))
        return float(smallest[0]) if smallest.size == 1 else tuple(float(x) for x in smallest)

    @property
    def is_identity(self) -> bool:
        """The controller sees the true state: exact velocity, no noise, quantization or delay."""
        return (
            self.velocity == "exact"
            and self.position_noise == 0
            and self.position_resolution == 0
            and self.delay == 0
        )

    def resolve_rate(self, rate: np.ndarray) -> SensingSettings:
        """These settings with an observer's ``"auto"`` rate replaced by one per joint:
        max(:data:`~sfsmc.control.measurement.DEFAULT_OBSERVER_RATE`, rate_i) [rad/s^3], with
        ``rate`` how fast the acceleration the nominal model misses changes on each joint
        (:func:`sfsmc.cases.plan.disturbance_rate`). Settings with a rate given, or another
        estimator, are returned unchanged.

        A light wrist is where it matters: xArm7's last joint (1e-4 kg m^2) under eq 72's
        100 Hz term, 0.1 N m at its peak there, sees its acceleration change at up to 6e5
        rad/s^3; at 1e4 the observer's velocity lagged it by 1.1 rad/s RMS, at its own rate
        (4.6e5) by 0.19, while the heavy joints are best at 1e4. It is the default since the
        design takes, under position noise, the reaching step with the smallest noise gain
        (:func:`sfsmc.control.sampled_loop.choose_loop`): with the full step behind one sample
        the faster wrist observer handed the 100 Hz term to a law acting on it a sample late,
        and xArm7's default case swung to 1.1e-2 rad (readings item 35).
        """
        if self.velocity != "observer" or self.observer_rate != "auto":
            return self
        rates = np.maximum(DEFAULT_OBSERVER_RATE, np.asarray(rate, dtype=float).reshape(-1))
        return dataclasses.replace(self, observer_rate=tuple(float(r) for r in rates))

    def resolve_gain(
        self,
        acceleration: np.ndarray | float,
        dt: float,
        tracking: np.ndarray | float | None = None,
    ) -> SensingSettings:
        """These settings with ``differentiator_gain = "auto"`` replaced by one L per joint,
        and an ``"auto"`` tracking gain by the one of ``tracking``.

        L_i = :func:`sfsmc.simulation.differentiator.lipschitz_constant` of the acceleration
        the run needs of joint i [rad/s^2] (:func:`sfsmc.cases.plan.needed_acceleration`) for
        the order and the sampling period ``dt`` [s]: ``acceleration`` while the surface is
        reached, ``tracking`` once it is (None: the same). Settings without an automatic
        gain are returned unchanged.
        """
        if self.velocity != "differentiator":
            return self
        tracking = acceleration if tracking is None else tracking
        changes = {}
        for key, needed in (
            ("differentiator_gain", acceleration),
            ("differentiator_tracking_gain", tracking),
        ):
            if getattr(self, key) == "auto":
                gain = lipschitz_constant(needed, self.differentiator_order, dt)
                changes[key] = tuple(float(x) for x in np.atleast_1d(gain))
        return dataclasses.replace(self, **changes) if changes else self

    def resolve_switch_time(self, reaching_bound: float | None) -> SensingSettings:
        """These settings with ``differentiator_switch_time = "auto"`` set to
        ``reaching_bound`` [s], the design's bound on the reaching phase (T_r of the implicit
        law, from any start); None (a law without that bound, the explicit one): no switch,
        L stays ``differentiator_gain``. Other settings are returned unchanged."""
        if self.differentiator_switch_time != "auto":
            return self
        if reaching_bound is None or not math.isfinite(reaching_bound):
            return dataclasses.replace(
                self, differentiator_tracking_gain=None, differentiator_switch_time=None
            )
        return dataclasses.replace(self, differentiator_switch_time=float(reaching_bound))


def _rate(
    value: Any, key: str = "observer_rate", positive: bool = True
) -> float | str | tuple[float, ...]:
    """``observer_rate`` (or ``key``): "auto", a number > 0 (>= 0 where not ``positive``)
    or one per joint [rad/s^3]."""
    if value == "auto":
        return "auto"
    rule = f"must be 'auto', a number {'>' if positive else '>='} 0 or one per joint [rad/s^3]"
    try:
        if isinstance(value, Sequence) and not isinstance(value, str) and len(value) > 0:
            return tuple(_number(key, v, "", positive=positive) for v in value)
        if not isinstance(value, str):
            return _number(key, value, "", positive=positive)
    except FieldError:
        pass
    raise FieldError(_OWNER, key, f" = {fmt(value)} {rule}")


def _resonance(value: Any) -> float | str:
    """``observer_resonance``: "auto" (None too), "none" or a frequency > 0 [Hz]."""
    if value is None or value == "auto":
        return "auto"
    if value == "none":
        return "none"
    rule = "must be 'auto', 'none' or a frequency > 0 [Hz]"
    if isinstance(value, str):
        raise FieldError(_OWNER, "observer_resonance", f" = {fmt(value)} {rule}")
    try:
        return _number("observer_resonance", value, "[Hz]", positive=True)
    except FieldError:
        raise FieldError(_OWNER, "observer_resonance", f" = {fmt(value)} {rule}") from None


def _gain(value: Any, key: str = "differentiator_gain") -> str | float | tuple[float, ...]:
    if value is None or value == "auto":
        return "auto"
    rule = "must be 'auto', a number > 0 or one per joint (L [rad/s^(k+1)])"
    if isinstance(value, Sequence) and not isinstance(value, str):
        try:
            gains = tuple(_number(key, v, "", positive=True) for v in value)
        except FieldError:
            gains = ()
        if not gains:
            raise FieldError(_OWNER, key, f" = {fmt(list(value))} {rule}")
        return gains
    if isinstance(value, str):
        raise FieldError(_OWNER, key, f" = {fmt(value)} {rule}")
    try:
        return _number(key, value, "", positive=True)
    except FieldError:
        raise FieldError(_OWNER, key, f" = {fmt(value)} {rule}") from None


def _switch_time(value: Any) -> str | float:
    """``differentiator_switch_time``: "auto" (None too) or a number >= 0 [s]."""
    if value is None or value == "auto":
        return "auto"
    rule = "must be 'auto' or a number >= 0 [s]"
    if isinstance(value, str):
        raise FieldError(_OWNER, "differentiator_switch_time", f" = {fmt(value)} {rule}")
    try:
        return _number("differentiator_switch_time", value, "[s]")
    except FieldError:
        raise FieldError(_OWNER, "differentiator_switch_time", f" = {fmt(value)} {rule}") from None


def _count(name: str, value: Any, low: int, note: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ScenarioError(f"sensing: {name} = {value!r} must be an integer >= {low} {note}")


def _per_joint(key: str, value: float | tuple[float, ...], n: int) -> np.ndarray:
    """One value, or one per joint, as an array (n,); other lengths refused in one line."""
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.size not in (1, n):
        raise ScenarioError(f"sensing.{key} has {values.size} values, expected 1 or n = {n}")
    return np.broadcast_to(values, (n,)).copy()


def noise_generator(seed: int, run: int) -> np.random.Generator:
    """The noise stream of run ``run``: the run-th child of ``SeedSequence(seed)``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(run,))))


class Sensor:
    """The measurement chain of :class:`SensingSettings` at run time, for one run or a batch.

    Args:
        settings: What is measured; a differentiator gain must be resolved (a number).
        dt: Control sampling period [s]; :meth:`measure` is called once per sample.
        n: Joints.
        runs: None for one run (arrays of shape (n,)), or B for a batch (arrays (B, n)).
        first_run: Index of the first run's noise stream, after ``settings.stream`` (run b
            of the batch uses stream ``stream + first_run + b``; a single run uses
            ``stream + first_run``), so a batch split in chunks and runs simulated one by one
            all draw the same noise.
        acceleration: ``observer``: the nominal model's forward dynamics a(q, v, tau)
            (:mod:`sfsmc.simulation.observer`); required by it.
        observer_plant: ``observer``, one run: the nominal model's compiled plant step, which
            runs the observer's sample in one C call (None: Python and numba, same numbers).

    Call :meth:`reset` with the initial state, then :meth:`measure` at every sample, the first
    one included. ``exact`` with no noise, quantization or delay returns the true arrays
    themselves (bit for bit what the loops pass today).
    """

    def __init__(
        self,
        settings: SensingSettings,
        dt: float,
        n: int,
        runs: int | None = None,
        first_run: int = 0,
        acceleration: Acceleration | None = None,
        observer_plant=None,
    ) -> None:
        if not isinstance(settings, SensingSettings):
            raise ScenarioError(f"settings = {settings!r} must be a SensingSettings")
        if isinstance(dt, bool) or not isinstance(dt, int | float) or not 0 < dt < math.inf:
            raise ScenarioError(f"sensing: dt = {dt!r} must be a finite number > 0 [s]")
        _count("n", n, 1, "(joints)")
        if runs is not None:
            _count("runs", runs, 1, "or None (one run)")
        _count("first_run", first_run, 0, "(a noise stream index)")
        self.settings, self.dt, self.n = settings, float(dt), n
        self.shape = (n,) if runs is None else (runs, n)
        first_run += settings.stream
        self.runs = tuple(range(first_run, first_run + (1 if runs is None else runs)))
        self.lipschitz: np.ndarray | None = None
        self.tracking_lipschitz: np.ndarray | None = None  # the differentiator's, after:
        self.switch_sample = -1
        self._alpha = 0.0
        if settings.velocity == "filtered":
            nyquist = 0.5 / self.dt
            if settings.filter_cutoff >= nyquist:
                raise ScenarioError(
                    f"sensing.filter_cutoff = {settings.filter_cutoff:g} Hz must be below the "
                    f"Nyquist frequency {nyquist:g} Hz of dt = {self.dt:g} s"
                )
            self._alpha = 1.0 - math.exp(-2.0 * math.pi * settings.filter_cutoff * self.dt)
        if settings.velocity == "differentiator":
            gain = settings.differentiator_gain
            if gain == "auto":
                raise ScenarioError(
                    "sensing.differentiator_gain = 'auto' must be resolved from the robot first "
                    "(SensingSettings.resolve_gain)"
                )
            self.lipschitz = _per_joint("differentiator_gain", gain, n)
            self.tracking_lipschitz, self.switch_sample = self._tracking(settings, n)
        self._observer = None
        # One run's noise rows, refilled in place
        self._block = np.empty((NOISE_BLOCK, n)) if runs is None else None
        if settings.velocity == "observer":
            if acceleration is None:
                raise ScenarioError(
                    "sensing: velocity = 'observer' needs the nominal model's forward dynamics "
                    "(a URDF robot)"
                )
            estimators = settings.setup().estimators(self.dt, n)  # per joint (their rates)
            # (5, n): l_q, l_v, l_d, then a mode's l_1, l_2 (0 on a joint without one)
            gains = np.array([[*e.gains, 0.0, 0.0][:5] for e in estimators]).T
            gains = gains if runs is None else np.tile(gains, (1, runs))
            modes = np.array([resonance_coefficients(e.resonance, self.dt) for e in estimators]).T
            modes = modes if runs is None else np.tile(modes, (1, runs))
            self._observer = JointObserver(
                gains, self.dt, acceleration, self.shape, compiled=observer_plant, resonance=modes
            )
        self._identity, self._delay = settings.is_identity, settings.delay
        self._std, self._resolution = settings.position_noise, settings.position_resolution
        self._mode = {
            "exact": _EXACT,
            "difference": DIFFERENCE,
            "filtered": FILTERED,
            "differentiator": _DIFFERENTIATOR,
            "observer": _OBSERVER,
        }[settings.velocity]
        self._estimating = self._mode in (DIFFERENCE, FILTERED)
        self._batch = runs is not None
        dt, alpha = self.dt, self._alpha
        self._kernel_settings = np.array([self._std, self._resolution, alpha, dt])
        self._started = False

    def _tracking(self, settings: SensingSettings, n: int) -> tuple[np.ndarray | None, int]:
        """The differentiator's tracking L per joint and the sample it takes over at (the
        first at or after ``differentiator_switch_time``); (None, -1) without one."""
        gain, switch = settings.differentiator_tracking_gain, settings.differentiator_switch_time
        if gain is None:
            return None, -1
        if gain == "auto" or switch == "auto":
            raise ScenarioError(
                "sensing.differentiator_tracking_gain and differentiator_switch_time = 'auto' "
                "must be resolved first (SensingSettings.resolve_gain, resolve_switch_time)"
            )
        gain = _per_joint("differentiator_tracking_gain", gain, n)
        return gain, math.ceil(switch / self.dt - 1e-9)

    # -- state --------------------------------------------------------------------------------
    def reset(self, q0: np.ndarray, v0: np.ndarray) -> None:
        """Start over from the initial state (q0, v0) [rad, rad/s], shape (n,) or (B, n).

        The noise streams restart from the seed, the delay line and the estimators are emptied;
        the estimators will output ``v0`` at the first sample.
        """
        q0, v0 = np.asarray(q0, dtype=float), np.asarray(v0, dtype=float)
        for name, value in (("q0", q0), ("v0", v0)):
            if value.shape != self.shape:
                raise ScenarioError(
                    f"sensing: {name} has shape {value.shape}, expected {self.shape}"
                )
        settings = self.settings
        self._v0 = v0.copy()
        self._generators = [noise_generator(settings.seed, b) for b in self.runs]
        self._row = NOISE_BLOCK  # draw at the first sample
        self._first = True
        self._state = np.zeros((2, int(np.prod(self.shape))))  # last q_meas, filter output
        self._delay_line: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=settings.delay + 1)
        self._differentiator = None
        if settings.velocity == "differentiator":
            tracking_now = self.tracking_lipschitz is not None and self.switch_sample <= 0
            start = self.tracking_lipschitz if tracking_now else self.lipschitz
            self._differentiator = Differentiator(
                settings.differentiator_order, np.broadcast_to(start, self.shape), self.shape
            )
        self._sample = 0  # the index of the next measure()
        self._started = True

    # -- measuring ----------------------------------------------------------------------------
    def measure(
        self, q_true: np.ndarray, v_true: np.ndarray, tau: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q_meas, v_meas) for the true state at this sample, shape (n,) or (B, n).

        Call once per control sample, in order, before computing the torque of that sample;
        ``tau`` is the torque applied over the last sample (the observer's input; ignored by
        the other estimators).
        The arrays returned are new (or, on the identity path, the inputs): the sensor keeps
        no reference to the caller's arrays, which the loop may then update in place.
        """
        if not self._started:
            raise SimulationError("Sensor.measure called before Sensor.reset")
        if self._identity:
            return q_true, v_true
        if type(q_true) is not np.ndarray or q_true.dtype != np.float64:
            q_true = np.asarray(q_true, dtype=float)
        if q_true.shape != self.shape:
            raise ScenarioError(f"sensing: q has shape {q_true.shape}, expected {self.shape}")
        q = np.empty(self.shape)
        if self._std > 0:  # the next row of every run's noise stream
            if self._row == NOISE_BLOCK:
                self._draw_noise()
            noise = self._block[self._row]
            self._row += 1
        else:
            noise = q  # not read
        first, self._first = self._first, False
        estimating = self._estimating and not first
        v = np.empty(self.shape) if estimating else q  # v is written only when estimating
        if self._batch:
            measure_sample(
                q_true.reshape(-1),
                noise.reshape(-1),
                self._kernel_settings,
                self._mode if estimating else POSITION_ONLY,
                self._state,
                q.reshape(-1),
                v.reshape(-1),
            )
        else:
            measure_sample(
                q_true,
                noise,
                self._kernel_settings,
                self._mode if estimating else POSITION_ONLY,
                self._state,
                q,
                v,
            )
        if first:  # no past yet: the estimators start from here, with the initial velocity
            self._state[0] = q.reshape(-1)
            self._state[1] = self._v0.reshape(-1)
            if self._differentiator is not None:
                self._differentiator.reset(q, [self._v0])
            if self._observer is not None:
                self._observer.reset(q, self._v0)
            v = np.array(v_true, dtype=float) if self._mode == _EXACT else self._v0.copy()
        elif self._mode == _DIFFERENTIATOR:
            if self._sample == self.switch_sample:  # the reaching phase is over
                self._differentiator.set_lipschitz(
                    np.broadcast_to(self.tracking_lipschitz, self.shape)
                )
            v = self._differentiator.update(q, self.dt)[1]
        elif self._mode == _OBSERVER:
            if tau is None:
                raise SimulationError("Sensor.measure: the observer needs the last torque")
            v = self._observer.update(q, tau)
        elif self._mode == _EXACT:  # a copy when delayed, so that a held value cannot change
            v = np.array(v_true, dtype=float) if self._delay else v_true
        self._sample += 1
        return self._delayed(q, v)

    def bind_run(
        self, q_true: np.ndarray, v_true: np.ndarray, torques: np.ndarray, seen: np.ndarray
    ) -> Callable[[int], None] | None:
        """One run's measurement bound to its loop's arrays, so that each later sample is one
        compiled call (the sensing share of a step, issue 19): the observer's in C
        (:meth:`JointObserver.bind_run`), the other estimators' in numba (:func:`sample_run`).

        Call it after the first sample's :meth:`measure`, whose values the caller wrote to
        row 0 of ``seen`` (2, rows, n: q_seen and v_seen, what the law reads). ``q_true`` and
        ``v_true`` are the true state the plant advances in place, ``torques`` the applied
        torques (rows, n; row k - 1 read at sample k).

        Returns ``sample(k)`` for k >= 1, which writes row k of ``seen`` (and, ahead, row k +
        delay): the same numbers as :meth:`measure` (the run's noise is drawn here in one
        piece from a fresh generator of the same stream, which yields the same rows as the
        blocks; tested). None for a batch, before the first sample, for an observer with no
        compiled plant step, or for arrays that are not C-contiguous float64 (then use
        :meth:`measure`). Once bound, the run's later samples are ``sample``'s:
        :meth:`measure` would not see them.
        """
        if self._batch or self._first:
            return None
        rows, n = len(torques), self.n
        arrays = (q_true, v_true, torques, seen)
        shapes = ((n,), (n,), (rows, n), (2, rows, n))
        if any(
            a.dtype != np.float64 or not a.flags.c_contiguous or a.shape != shape
            for a, shape in zip(arrays, shapes, strict=True)
        ):
            return None
        noise = None
        if self._std > 0:
            noise = noise_generator(self.settings.seed, self.runs[0]).standard_normal((rows, n))
        if self._mode == _OBSERVER:
            return self._observer.bind_run(
                q_true, noise, self._std, self._resolution, torques, tuple(seen), self._delay
            )
        return self._bind_kernel(q_true, v_true, np.zeros((1, n)) if noise is None else noise, seen)

    def _bind_kernel(self, q_true, v_true, noise, seen) -> Callable[[int], None]:
        """:func:`sample_run` on this sensor's state, copied into its work array."""
        order, switch = 0, -1
        parts = [self._kernel_settings, [self._mode, self._delay, 0, -1], self._state.ravel()]
        parts.append(np.zeros(2 * self.n))  # the sample's q and v
        if self._mode == _DIFFERENTIATOR:
            implicit, constants = self._differentiator.step_arrays(self.dt)
            order = implicit.shape[0] - 3
            tracking = np.zeros(2 * self.n)
            if self.tracking_lipschitz is not None and self.switch_sample >= self._sample:
                tracking = self._differentiator.lipschitz_constants(
                    self.tracking_lipschitz, self.dt
                )
                switch = self.switch_sample
            parts += [tracking, implicit.ravel(), np.zeros((order + 1) * self.n), constants]
        work = np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])
        work[6], work[7] = order, switch

        def sample(k: int) -> None:  # one Python frame around the numba call: the hot path
            sample_run(k, q_true, v_true, noise, seen, work)

        return sample

    def _delayed(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """This sample's measurement through the delay line: the one ``delay`` samples old
        (before the start, the first sample's)."""
        if self._delay == 0:
            return q, v
        line = self._delay_line
        if not line:
            line.extend([(q, v)] * line.maxlen)
        else:
            line.append((q, v))
        return line[0]

    def _draw_noise(self) -> None:
        """The next NOISE_BLOCK standard-normal samples of every run's stream (one run: into
        the same buffer)."""
        if len(self.shape) == 1:
            self._generators[0].standard_normal(out=self._block)
        else:
            draws = [g.standard_normal((NOISE_BLOCK, self.n)) for g in self._generators]
            self._block = np.stack(draws, axis=1)
        self._row = 0


def _unused_model(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    raise SimulationError("the first measurement reads no model")


def first_measurement(
    settings: SensingSettings, dt: float, q0: np.ndarray, v0: np.ndarray, stream: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """What the controller measures at the first sample of a run from (q0, v0) [rad, rad/s]:
    the state an online reference starts from (the run's own first draw of its noise stream,
    ``settings.stream + stream``, so the reference and the run agree)."""
    q0, v0 = np.asarray(q0, dtype=float), np.asarray(v0, dtype=float)
    if settings.is_identity:
        return q0.copy(), v0.copy()
    runs = None if q0.ndim == 1 else len(q0)
    # the first sample reads no model: every estimator starts from (q_meas, v0) there
    sensor = Sensor(settings, dt, q0.shape[-1], runs, stream, acceleration=_unused_model)
    sensor.reset(q0, v0)
    q, v = sensor.measure(q0, v0)
    return np.array(q), np.array(v)


def describe_sensing(table: Mapping[str, Any]) -> str:
    """``[sensing]`` (as a table) in one short phrase: estimator, encoder, noise, delay."""
    parts = [f"velocity {table['velocity']}"]
    if table.get("position_resolution"):
        parts.append(f"resolution {table['position_resolution']:.3g}")
    if table.get("position_noise"):
        parts.append(f"noise {table['position_noise']:.3g}")
    parts.append(f"delay {table.get('delay', 0)}")
    return ", ".join(parts)
