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
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from .exceptions import ArgumentError, ScenarioError

#: certify: runs per chunk (one batch, one file, the unit of retry and of resume).
DEFAULT_CHUNK_SIZE = 100
#: certify: plant draws 1..K-1 scale the true link masses and inertias by a factor in this range.
DEFAULT_MASS_RANGE = (0.9, 1.1)

#: RK4 steps of the plant per control sample. Measured (benchmarks/track.py, 10 s of each bare
#: name's default case against 16 substeps, readings item 30): 1 substep 5.5e-9 (paper_2dof),
#: 1.4e-7 (UR5), 5.3e-7 rad (Panda); 2 substeps 3.4e-10, 8.7e-9, 3.3e-8 rad: far below the
#: tracking error, at half the cost of 4. The paper's scenarios keep 4, as their figures do.
DEFAULT_SUBSTEPS = 2

#: How the law is sampled (:mod:`sfsmc.control.discretization`).
DISCRETIZATIONS = ("implicit", "explicit")

#: The forms of SFSMC (:mod:`sfsmc.control.controllers.sfsmc`); ``auto`` lets the design choose.
FORMS = ("auto", "paper", "inertia_shaped")


@dataclass(frozen=True)
class SimulationSettings:
    """``[simulation]``: the sampled closed loop.

    Attributes:
        dt: Sampling period of the controller (zero-order hold) [s].
        substeps: RK4 steps of the plant per sample.
        duration: Length of a run [s], a whole number of samples.
        effort_limits: Clip the command at the URDF's effort limits (and, for the implicit law,
            saturate its correction there); None: the robot's choice (its folder's
            ``robot.toml`` says, as the paper's robots do: off), else on when the URDF declares
            efforts.
    """

    dt: float = 1e-3
    substeps: int = DEFAULT_SUBSTEPS
    duration: float = 10.0
    effort_limits: bool | None = None

    def __post_init__(self) -> None:
        for key in ("dt", "duration"):
            check_number(f"simulation.{key}", getattr(self, key), "[s]")
        if self.effort_limits is not None and not _is_flag(self.effort_limits):
            raise ArgumentError(
                f"simulation.effort_limits = {self.effort_limits!r} must be true or false "
                "(whether the URDF's effort limits clip the command)"
            )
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
    """``[metrics]``: the window and thresholds of the indices (:mod:`sfsmc.cases.metrics`).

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
    """``[bounds]``: how the joint space is sampled for the bounds (:mod:`sfsmc.model.bounds`).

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

    def design_options(self) -> dict[str, Any]:
        """These settings as the keyword arguments of :func:`sfsmc.control.design.design` (and of
        the
        comparison's design context), which take the same names."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class ControllerSettings:
    """``[controller]``: which controller ``track`` designs and how.

    Attributes:
        kind: ``sfsmc`` (``track`` runs SFSMC; other controllers are for ``compare``).
        form: ``auto``, ``paper`` or ``inertia_shaped`` (:func:`sfsmc.control.design.design`).
        paper_literal: Drop the factor beta of eqs 37 and 39, as printed (readings item 3).
        discretization: ``implicit`` (the consistent discretization of the reaching law,
            :mod:`sfsmc.control.discretization`) or ``explicit`` (the paper's law held over a
            sample).
        velocity_cap: Implicit law: cap the e-part of the surface at the joint's URDF velocity
            limit (readings item 26); default on; or the caps P_i themselves [rad/s], one per
            joint (``certify``'s worst_case.toml pins them).
        tde: Implicit law: order of the time-delay estimate of the lumped uncertainty
            (0 none, 1 the last sample's, 2 extrapolated; readings item 27); default 1.
        tde_filter: Implicit law: time constant [s] of a low-pass on the time-delay estimate,
            one or one per joint; default chosen per joint by the design from ``[sensing]``'s
            noise and quantization and the joint's inertia and effort limit (0 without noise;
            readings item 35).
        step: Implicit law: the largest share of S one reaching step removes, in (0, 1]; default
            chosen by the sampled-loop analysis (1, the implicit root, where the loop allows).
        sigma, m0: Pin the law's sigma (eq 28) and, in the paper's form, m0 (eq 25) instead of
            estimating them on the plant; ``certify``'s worst_case.toml pins them so that a drawn
            plant replays the very law that ran on it.
    """

    kind: str = "sfsmc"
    form: str = "auto"
    paper_literal: bool = False
    discretization: str = "implicit"
    velocity_cap: bool | tuple[float, ...] | None = None
    tde: int | None = None
    sigma: float | None = None
    m0: float | None = None
    tde_filter: float | tuple[float, ...] | None = None
    step: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.velocity_cap, tuple) and not all(p > 0 for p in self.velocity_cap):
            raise ScenarioError(
                f"controller.velocity_cap = {list(self.velocity_cap)} must be > 0 [rad/s]"
            )
        if self.sigma is not None and not 0 <= self.sigma < 1:
            raise ScenarioError(f"controller.sigma = {self.sigma!r} must lie in [0, 1) (eq 28)")
        if self.m0 is not None and not self.m0 > 0:
            raise ScenarioError(f"controller.m0 = {self.m0!r} must be > 0 [kg m^2] (eq 25)")
        if self.discretization not in DISCRETIZATIONS:
            raise ScenarioError(
                f"controller.discretization = {self.discretization!r} is not one of "
                f"{', '.join(DISCRETIZATIONS)}"
            )
        if self.discretization == "explicit":
            for key in ("velocity_cap", "tde", "tde_filter", "step"):
                if getattr(self, key) is not None:
                    raise ScenarioError(
                        f"controller.{key} is a setting of the implicit law; the explicit law "
                        'is the paper\'s (controller.discretization = "explicit")'
                    )
        filters = self.tde_filter if isinstance(self.tde_filter, tuple) else (self.tde_filter,)
        if self.tde_filter is not None and not all(0 <= f < math.inf for f in filters):
            raise ScenarioError(
                f"controller.tde_filter = {self.tde_filter!r} must be a time constant >= 0 [s] "
                "(one, or one per joint)"
            )
        if self.step is not None and not (
            isinstance(self.step, int | float)
            and not isinstance(self.step, bool)
            and 0 < self.step <= 1
        ):
            raise ScenarioError(f"controller.step = {self.step!r} must lie in (0, 1]")
        if self.tde is not None and self.tde not in (0, 1, 2):
            raise ScenarioError(f"controller.tde = {self.tde!r} must be 0, 1 or 2")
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
        if isinstance(value, list) and "tuple[float" in str(fields[key].type):
            if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value):
                raise ScenarioError(f"{where}.{key} = {value!r} must be a list of numbers")
            values[key] = tuple(float(x) for x in value)
            continue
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


def _is_flag(value: Any) -> bool:
    """True or False, as Python's or numpy's bool (numpy is not imported here)."""
    return isinstance(value, bool) or type(value).__name__ in ("bool", "bool_")


def check_flag(name: str, value: Any, meaning: str) -> bool:
    """``value`` as a bool, or an :class:`ArgumentError` naming it (an array, a string)."""
    if not _is_flag(value):
        raise ArgumentError(f"{name} = {value!r} must be True or False ({meaning})")
    return bool(value)


def check_number(name: str, value: Any, unit: str = "") -> None:
    """Refuse a value that is not a real number (a string, a list, a flag), naming it."""
    if _is_flag(value) or not isinstance(value, numbers.Real):
        raise ArgumentError(f"{name} = {value!r} must be a number {unit}".rstrip())


def _check_seed(name: str, seed: Any) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"{name} = {seed!r} must be an integer >= 0")


def check_seed(seed: Any, name: str = "seed") -> int:
    """A seed for numpy's generators: an integer >= 0 (``--seed -1`` is refused)."""
    _check_seed(name, seed)
    return int(seed)
