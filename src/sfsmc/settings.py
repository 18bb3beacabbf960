"""The settings sections of a scenario as frozen, validated dataclasses.

Each class is one TOML table of a scenario (``[simulation]``, ``[metrics]``, ``[bounds]``,
``[controller]``); :func:`from_table` builds one from its table, refusing an unknown key with the
accepted ones listed and a value of the wrong type, and each class checks its own rules on
construction, so a bad value is one line naming the key, the value and the rule
(``simulation.dt = -1.0 must be > 0 [s]``). Every field is read somewhere: a setting that
nothing uses does not exist.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from .exceptions import ScenarioError

#: certify: runs per chunk (one batch, one file, the unit of retry and of resume).
DEFAULT_CHUNK_SIZE = 100
#: certify: initial joint velocities are drawn in [-this, this] [rad/s or m/s].
DEFAULT_VELOCITY_RANGE = 1.0
#: certify: plant draws 1..K-1 scale the true link masses and inertias by a factor in this range.
DEFAULT_MASS_RANGE = (0.9, 1.1)

#: RK4 steps of the plant per control sample. Measured (benchmarks/track.py, 10 s of each bare
#: name's default case against 16 substeps): 1 substep 3.5e-10 (paper_2dof), 2.5e-8 (UR5),
#: 4.9e-8 rad (Panda); 2 substeps 2.1e-11, 1.5e-9, 3.0e-9 rad: a thousandth of the smallest
#: tracking error, at half the cost of 4. The paper's scenarios keep 4, as their figures do.
DEFAULT_SUBSTEPS = 2

#: The forms of SFSMC (:mod:`sfsmc.controllers.sfsmc`); ``auto`` lets the design choose.
FORMS = ("auto", "paper", "inertia_shaped")


@dataclass(frozen=True)
class SimulationSettings:
    """``[simulation]``: the sampled closed loop.

    Attributes:
        dt: Sampling period of the controller (zero-order hold) [s].
        substeps: RK4 steps of the plant per sample.
        duration: Length of a run [s], a whole number of samples.
        effort_limits: Clip the command at the URDF's effort limits.
    """

    dt: float = 1e-3
    substeps: int = DEFAULT_SUBSTEPS
    duration: float = 10.0
    effort_limits: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ScenarioError(f"simulation.dt = {self.dt} must be > 0 [s]")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int):
            raise ScenarioError(f"simulation.substeps = {self.substeps!r} must be an integer >= 1")
        if self.substeps < 1:
            raise ScenarioError(f"simulation.substeps = {self.substeps!r} must be an integer >= 1")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ScenarioError(f"simulation.duration = {self.duration} must be > 0 [s]")
        if not math.isclose(self.steps * self.dt, self.duration, rel_tol=1e-9, abs_tol=1e-12):
            raise ScenarioError(
                f"simulation.duration = {self.duration} s is not a whole number of samples of "
                f"dt = {self.dt} s"
            )

    @property
    def steps(self) -> int:
        """Control samples after the initial one."""
        return round(self.duration / self.dt)


@dataclass(frozen=True)
class MetricsSettings:
    """``[metrics]``: the window and thresholds of the indices (:mod:`sfsmc.metrics`).

    Attributes:
        start: Eqs 87-88 are taken over t >= start [s] (the paper: 2 s).
        tolerance: Second settling threshold on every |e_i| [rad].
        s_tolerance: Threshold on ||S|| for the reaching time [rad/s].
        delta: Radius of the settling ball [rad]; None takes the gains' delta (eq 30).
    """

    start: float = 2.0
    tolerance: float = 1e-3
    s_tolerance: float = 1e-2
    delta: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ScenarioError(f"metrics.start = {self.start} must be >= 0 [s]")
        for key in ("tolerance", "s_tolerance", "delta"):
            value = getattr(self, key)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ScenarioError(f"metrics.{key} = {value} must be > 0")


@dataclass(frozen=True)
class SamplingSettings:
    """``[bounds]``: how the joint space is sampled for the bounds (:mod:`sfsmc.bounds`).

    Attributes:
        samples: Quasi-random joint positions of one round; None (the default) samples and
            refines in rounds of doubling size until the inertia extremes stop moving.
        seed: Seed of the scrambled Sobol sequence.
        refine: Polish the extreme samples with a local search (L-BFGS-B within the limits).
        tolerance: Convergence: relative change of the extremes over a round.
        budget: Convergence: time after which no new round starts [s].
    """

    samples: int | None = None
    seed: int = 0
    refine: bool = True
    tolerance: float = 1e-4
    budget: float = 10.0

    def __post_init__(self) -> None:
        if self.samples is not None:
            if isinstance(self.samples, bool) or not isinstance(self.samples, int):
                raise ScenarioError(f"bounds.samples = {self.samples!r} must be an integer >= 1")
            if self.samples < 1:
                raise ScenarioError(f"bounds.samples = {self.samples} must be an integer >= 1")
        _check_seed("bounds.seed", self.seed)
        for key in ("tolerance", "budget"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise ScenarioError(f"bounds.{key} = {value} must be > 0")


@dataclass(frozen=True)
class ControllerSettings:
    """``[controller]``: which controller ``track`` designs and how.

    Attributes:
        kind: ``sfsmc`` (``track`` runs SFSMC; other controllers are for ``compare``).
        form: ``auto``, ``paper`` or ``inertia_shaped`` (:func:`sfsmc.design.design`).
        paper_literal: Drop the factor beta of eqs 37 and 39, as printed (readings item 3).
    """

    kind: str = "sfsmc"
    form: str = "auto"
    paper_literal: bool = False

    def __post_init__(self) -> None:
        if self.kind != "sfsmc":
            raise ScenarioError(
                f"controller.kind = {self.kind!r}: track runs sfsmc; use `sfsmc compare` for "
                "other controllers"
            )
        if self.form not in FORMS:
            raise ScenarioError(f"controller.form = {self.form!r} is not one of {', '.join(FORMS)}")


Settings = TypeVar("Settings")


def from_table(cls: type[Settings], table: Mapping[str, Any], where: str) -> Settings:
    """``cls`` built from a TOML table; unknown keys and values of the wrong type refused."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ScenarioError(f"{where}: unknown key '{unknown[0]}' (accepted: {', '.join(fields)})")
    values = {}
    for key, value in table.items():
        kind = _kind(fields[key])
        if kind is bool and not isinstance(value, bool):
            raise ScenarioError(f"{where}.{key} = {value!r} must be true or false")
        if kind in (int, float) and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise ScenarioError(f"{where}.{key} = {value!r} must be a number")
        if kind is int and not isinstance(value, int):
            raise ScenarioError(f"{where}.{key} = {value!r} must be an integer")
        if kind is str and not isinstance(value, str):
            raise ScenarioError(f"{where}.{key} = {value!r} must be a string")
        values[key] = float(value) if kind is float else value
    return cls(**values)


def _kind(field: dataclasses.Field) -> type:
    """The scalar type of a settings field, from its annotation (``int | None`` is int)."""
    annotation = str(field.type)
    for kind in (bool, int, float, str):
        if annotation.split(" |")[0] == kind.__name__:
            return kind
    raise TypeError(f"settings field {field.name}: {annotation} is not a scalar type")


def _check_seed(name: str, seed: Any) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"{name} = {seed!r} must be an integer >= 0")


def check_seed(seed: Any, name: str = "seed") -> int:
    """A seed for numpy's generators: an integer >= 0 (``--seed -1`` is refused)."""
    _check_seed(name, seed)
    return int(seed)
