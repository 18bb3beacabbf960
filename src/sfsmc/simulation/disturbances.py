"""External disturbances d(t) of eq 1, each with a guaranteed bound d_M >= ||d(t)||.

A disturbance is a deterministic function of continuous time t in [s] (it is evaluated inside
the integrator's substeps, so it cannot be a sampled random sequence), returning joint
torques in [N m] (forces in [N] for prismatic joints). ``d(t)`` for a float gives shape (n,);
for a 1-D array of times it gives shape (len(t), n). ``bound`` is d_M of eq 1 for the
Euclidean norm: ||d(t)|| <= bound for every t, by construction, so it can feed the a0
estimate of eq 29 (``a0 = sigma (G_M + d_M) + G_m + d_M``).

Disturbances
------------
- :class:`NoDisturbance` -- d = 0.
- :class:`PaperEq72` -- eq 72 for the 2-DOF arm.
- :class:`GeneralisedEq72` -- eq 72 extended to n joints (what :func:`default_disturbance`
  returns).
- :class:`SinusoidDisturbance` -- offset + amplitude sin(2 pi f t + phase) per joint.
- :class:`BandLimitedNoise` -- seeded, smooth noise below a cutoff frequency.

The paper's other disturbance, d = sin(10 x1) + cos(x2) of eq 91, depends on the state of
the inverted pendulum, not on time, and is not modelled here.

Spec format
-----------
:func:`disturbance_from_spec` builds a disturbance from a TOML table such as::

    [disturbance]
    kind = "noise"
    bound = 2.0         # [N m], d_M >= ||d(t)||
    cutoff = 5.0        # [Hz]
    components = 8      # optional: sinusoids per joint

Keys per kind (``kind`` is always required; numbers must be finite, a scalar is broadcast to
the n joints, a vector must have exactly n entries):

- ``none``, ``default`` (eq 72 generalised to n joints, scaled to the robot's effort limits:
  :func:`default_disturbance`): no other key.
- ``paper``: no other key; the robot must have n = 2 joints (eq 72).
- ``sinusoid``: ``amplitude`` [N m], ``frequency`` [Hz] (>= 0), optional ``offset`` [N m] (0)
  and ``phase`` [rad] (0).
- ``noise``: ``bound`` [N m] (>= 0), ``cutoff`` [Hz] (> 0), optional ``components``
  (integer >= 1, default 8); the seed comes from the scenario.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import ScenarioError

# the spec-validation helpers are shared with the references, so messages read the same
from ..specs import (
    FieldError,
    as_scalar,
    check_keys,
    check_kind,
    finite_float,
    float_array,
    fmt,
    spec_vector,
    under,
)

__all__ = [
    "BandLimitedNoise",
    "Disturbance",
    "GeneralisedEq72",
    "NoDisturbance",
    "PaperEq72",
    "SinusoidDisturbance",
    "default_disturbance",
    "disturbance_from_spec",
]


class Disturbance(ABC):
    """External disturbance d(t) [N m] on ``n`` joints with a bound ``bound`` >= ||d(t)||.

    Subclasses provide ``n`` and ``bound`` (fields or properties) and implement :meth:`_at`.
    """

    n: int
    bound: float

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """d at time ``t`` [s]: shape (n,) for a scalar, (len(t), n) for a 1-D array."""
        times = np.asarray(t, dtype=float)
        if times.ndim > 1:
            raise ValueError(f"t must be a scalar or a 1-D array, got shape {times.shape}")
        d = self._at(np.atleast_1d(times))
        return d[0] if times.ndim == 0 else d

    @abstractmethod
    def _at(self, t: np.ndarray) -> np.ndarray:
        """d, shape (len(t), n), for a 1-D array of times [s]."""


def _check_joints(owner: str, n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise FieldError(owner, "n", f" = {fmt(n)} must be an integer >= 1")
    return int(n)


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """d(t) = 0 on ``n`` joints; bound 0."""

    n: int

    def __post_init__(self) -> None:
        _check_joints("NoDisturbance", self.n)

    @property
    def bound(self) -> float:
        return 0.0

    def _at(self, t: np.ndarray) -> np.ndarray:
        return np.zeros((len(t), self.n))


@dataclass(frozen=True)
class PaperEq72(Disturbance):
    """Eq 72: d = [2 sin t + 0.5 sin(200 pi t), cos 2t + 0.5 sin(200 pi t)] [N m], n = 2.

    Bound sqrt(2.5^2 + 1.5^2) = 2.915, each joint's amplitudes added; it is tight: near
    t = 3 pi / 2 all three terms are close to -1 together.
    """

    @property
    def n(self) -> int:
        return 2

    @property
    def bound(self) -> float:
        return math.sqrt(2.5**2 + 1.5**2)

    def _at(self, t: np.ndarray) -> np.ndarray:
        fast = 0.5 * np.sin(200 * np.pi * t)
        return np.column_stack([2 * np.sin(t) + fast, np.cos(2 * t) + fast])


@dataclass(frozen=True)
class GeneralisedEq72(Disturbance):
    """Eq 72 extended to ``n`` joints, each joint's share scaled by ``scale`` [N m].

    Joint i (0-based) gets 2 sin t if i is even and cos 2t if i is odd, plus 0.5 sin(200 pi t)
    on every joint, all times ``scale[i]`` (default 1), so n = 2 unscaled is eq 72 exactly.
    Bound sqrt(sum_i (scale_i a_i)^2) with a_i = 2.5 (even) or 1.5 (odd).
    """

    n: int
    scale: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        _check_joints("GeneralisedEq72", self.n)
        if self.scale is not None:
            scale = tuple(float(x) for x in self.scale)
            if len(scale) != self.n or not all(math.isfinite(x) and x >= 0 for x in scale):
                raise ScenarioError(
                    f"GeneralisedEq72.scale = {list(scale)} must be {self.n} numbers >= 0"
                )
            object.__setattr__(self, "scale", scale)

    @property
    def _gains(self) -> np.ndarray:
        return np.ones(self.n) if self.scale is None else np.array(self.scale)

    @property
    def bound(self) -> float:
        amplitude = np.where(np.arange(self.n) % 2 == 0, 2.5, 1.5) * self._gains
        return float(math.sqrt(np.sum(amplitude**2)))

    def _at(self, t: np.ndarray) -> np.ndarray:
        fast = 0.5 * np.sin(200 * np.pi * t)
        even, odd = 2 * np.sin(t) + fast, np.cos(2 * t) + fast
        d = np.column_stack([odd if i % 2 else even for i in range(self.n)])
        return d if self.scale is None else d * self._gains


@dataclass(frozen=True, eq=False)
class SinusoidDisturbance(Disturbance):
    """d_i(t) = offset_i + amplitude_i sin(2 pi frequency_i t + phase_i).

    offset and amplitude in [N m], frequency in [Hz] (>= 0), phase in [rad]; scalars are
    broadcast to the common length n. Bound sqrt(sum_i (|offset_i| + |amplitude_i|)^2).
    """

    offset: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray

    def __post_init__(self) -> None:
        keys = ("offset", "amplitude", "frequency", "phase")
        arrays = [float_array("SinusoidDisturbance", k, getattr(self, k), 1) for k in keys]
        try:
            arrays = np.broadcast_arrays(*arrays)
        except ValueError:
            lengths = ", ".join(f"{k}: {len(a)}" for k, a in zip(keys, arrays, strict=True))
            rest = f" and the other arguments have lengths {lengths}"
            raise FieldError("SinusoidDisturbance", "amplitude", rest) from None
        for key, arr in zip(keys, arrays, strict=True):
            arr = np.array(arr)  # own, contiguous copy of the broadcast view
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        if np.any(self.frequency < 0):
            raise FieldError(
                "SinusoidDisturbance", "frequency", f" = {fmt(self.frequency)} must be >= 0"
            )

    @property
    def n(self) -> int:
        return len(self.offset)

    @property
    def bound(self) -> float:
        return float(np.linalg.norm(np.abs(self.offset) + np.abs(self.amplitude)))

    def _at(self, t: np.ndarray) -> np.ndarray:
        arg = 2 * np.pi * self.frequency * t[:, None] + self.phase
        return self.offset + self.amplitude * np.sin(arg)


@dataclass(frozen=True)
class BandLimitedNoise(Disturbance):
    """Seeded smooth noise: per joint a sum of ``components`` sinusoids below ``cutoff_hz``.

    Frequencies are uniform in [0, cutoff_hz) [Hz], phases uniform in [0, 2 pi), amplitudes
    random and scaled so that each joint's amplitudes add up to bound / sqrt(n). Hence
    |d_i(t)| <= bound / sqrt(n) and ||d(t)|| <= ``bound`` [N m] for every t, by construction.
    The same (n, bound, cutoff_hz, seed, components) always gives the same function.

    The bound is the supremum (the frequencies are almost surely incommensurate), but the
    peaks of all components line up only over astronomically long times. Measured over 200 s
    at cutoff 5 Hz with the default 8 components, the largest ||d|| is about 0.85-0.9 of the
    bound for n = 1, 0.65-0.75 for n = 2 and 0.5-0.55 for n = 6; fewer components come closer
    to the bound, more look more like noise.
    """

    n: int
    bound: float
    cutoff_hz: float
    seed: int
    components: int = 8
    _amplitude: np.ndarray = field(init=False, repr=False, compare=False)
    _omega: np.ndarray = field(init=False, repr=False, compare=False)
    _phase: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        owner = "BandLimitedNoise"
        n = _check_joints(owner, self.n)
        bound = finite_float(owner, "bound", self.bound)
        if bound < 0:
            raise FieldError(owner, "bound", f" = {fmt(bound)} must be >= 0")
        cutoff = finite_float(owner, "cutoff_hz", self.cutoff_hz)
        if cutoff <= 0:
            raise FieldError(owner, "cutoff_hz", f" = {fmt(cutoff)} must be > 0")
        for key in ("seed", "components"):
            value = getattr(self, key)
            least = 0 if key == "seed" else 1
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
                raise FieldError(owner, key, f" = {fmt(value)} must be an integer >= {least}")
        object.__setattr__(self, "bound", bound)
        object.__setattr__(self, "cutoff_hz", cutoff)

        rng = np.random.default_rng(int(self.seed))
        shape = (n, int(self.components))
        frequency = rng.uniform(0.0, cutoff, shape)
        phase = rng.uniform(0.0, 2 * np.pi, shape)
        # weights away from 0 so that no component is negligible
        weight = rng.uniform(0.2, 1.0, shape)
        amplitude = bound / math.sqrt(n) * weight / weight.sum(axis=1, keepdims=True)
        object.__setattr__(self, "_amplitude", amplitude)
        object.__setattr__(self, "_omega", 2 * np.pi * frequency)
        object.__setattr__(self, "_phase", phase)

    def _at(self, t: np.ndarray) -> np.ndarray:
        waves = np.sin(self._omega * t[:, None, None] + self._phase)  # (len(t), n, components)
        return np.einsum("jk,tjk->tj", self._amplitude, waves)


#: The default disturbance keeps eq 72's amplitudes on a joint at least this strong [N m]...
FULL_DISTURBANCE_EFFORT = 100.0


def default_disturbance(n: int, effort: np.ndarray | None = None) -> Disturbance:
    """Eq 72 generalised to ``n`` joints (:class:`GeneralisedEq72`), scaled to the actuators.

    Eq 72's 2.5 N m peak is 1.25 % of the paper's arm's 200 N m; on a real arm's wrist (12 N m
    on Panda) it would be a fifth of the joint's authority. With ``effort`` (the URDF's limits
    [N m]) each joint's share is scaled by min(1, effort_i / 100 N m): unchanged on joints of
    100 N m and more (the paper's arm: eq 72 exactly), 2.5 % of the effort limit below.
    """
    if effort is None:
        return GeneralisedEq72(n)
    effort = np.asarray(effort, dtype=float)
    scale = np.where(np.isfinite(effort), np.minimum(1.0, effort / FULL_DISTURBANCE_EFFORT), 1.0)
    return GeneralisedEq72(n) if np.all(scale == 1.0) else GeneralisedEq72(n, tuple(scale))


_KINDS = ("none", "paper", "sinusoid", "noise", "default")


def disturbance_from_spec(
    spec: Mapping[str, Any],
    n: int,
    seed: int,
    *,
    where: str = "disturbance",
    effort: np.ndarray | None = None,
) -> Disturbance:
    """Build a disturbance for ``n`` joints from a TOML table (format in the module docstring).

    ``seed`` seeds kind ``noise``; ``where`` is the table's name used in error messages;
    ``effort`` (the URDF's limits [N m]) scales kind ``default`` (:func:`default_disturbance`).
    Raises :class:`ScenarioError` with a one-line message naming the key, value and rule.
    """
    kind = check_kind(spec, where, _KINDS)
    with under(where, rename={"cutoff_hz": "cutoff"}):
        if kind in ("none", "default", "paper"):
            check_keys(spec, where, [])
            if kind == "none":
                return NoDisturbance(n)
            if kind == "default":
                return default_disturbance(n, effort)
            if n != 2:
                raise ScenarioError(
                    f"{where}.kind = 'paper' (eq 72) needs n = 2 joints, the robot has n = {n}; "
                    "kind = 'default' generalises eq 72 to n joints"
                )
            return PaperEq72()
        if kind == "sinusoid":
            check_keys(spec, where, ["amplitude", "frequency"], ["offset", "phase"])
            return SinusoidDisturbance(
                offset=spec_vector(spec, "offset", where, n, 0.0),
                amplitude=spec_vector(spec, "amplitude", where, n),
                frequency=spec_vector(spec, "frequency", where, n),
                phase=spec_vector(spec, "phase", where, n, 0.0),
            )
        # kind == "noise"
        check_keys(spec, where, ["bound", "cutoff"], ["components"])
        components = spec.get("components", 8)
        if isinstance(components, bool) or not isinstance(components, int):
            raise ScenarioError(f"{where}.components = {fmt(components)} must be an integer >= 1")
        return BandLimitedNoise(
            n=n,
            bound=as_scalar(spec["bound"], f"{where}.bound"),
            cutoff_hz=as_scalar(spec["cutoff"], f"{where}.cutoff"),
            seed=seed,
            components=components,
        )
