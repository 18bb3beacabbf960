"""The controller interface every controller in sfsmc implements, and the registry of them.

A controller holds only its own state (an observer's integrals, say). The simulator calls
``reset()`` once, then ``controller(t, q, v, reference)`` once per sample, where ``reference``
is ``(q_d, v_d, a_d)``, and reads :meth:`Controller.diagnostics` for what to record.
Adding a controller is adding one module that subclasses :class:`Controller` and decorates
the class with :func:`register`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ...exceptions import GainError, ScenarioError

ReferenceSample = tuple[np.ndarray, np.ndarray, np.ndarray]

#: name -> controller class, filled by :func:`register`.
CONTROLLERS: dict[str, type[Controller]] = {}


@dataclass(frozen=True)
class DesignContext:
    """What a controller may use to build itself: the plant and the case's settings.

    Bounds the paper's designs need (the inertia bounds of eq 26 for M0, gamma1, gamma2,
    sigma) are sampled once per plant, samples and seed (:mod:`sfsmc.model.bounds` keeps them), and
    shared by every controller of a comparison.
    """

    plant: Any
    dt: float = 1e-3
    disturbance_bound: float = 0.0
    samples: int | None = None
    seed: int = 0
    refine: bool = True
    tolerance: float = 1e-4
    budget: float = 10.0
    measurement: Any = None  # a MeasurementSetup: what the controllers measure (``[sensing]``)

    def inertia_bounds(self):
        """Inertia bounds of the true model (eqs 25-28)."""
        from ...model.bounds import estimate_inertia_bounds

        return estimate_inertia_bounds(
            self.plant,
            samples=self.samples,
            seed=self.seed,
            refine=self.refine,
            tolerance=self.tolerance,
            budget=self.budget,
        )


class Controller(ABC):
    """A sampled feedback law tau = u(t, q, v, reference) [N m].

    A registered controller also declares ``GAINS`` (name -> default value, the paper's where
    it gives one) and builds itself from a scenario table with :meth:`from_spec`.
    """

    #: Registry name, set by :func:`register`.
    name: str = ""
    #: Accepted gains and their defaults.
    GAINS: ClassVar[Mapping[str, Any]] = {}

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any], context: DesignContext) -> Controller:
        """Build from a scenario's gains table (unknown keys refused, defaults filled in)."""
        return cls(context.plant, **check_gains(cls, spec))

    def reset(self) -> None:  # noqa: B027 - stateless controllers need not override it
        """Forget any internal state (called by the simulator before a run)."""

    @abstractmethod
    def __call__(
        self, t: float, q: np.ndarray, v: np.ndarray, reference: ReferenceSample
    ) -> np.ndarray:
        """Torque command at time ``t`` [s] for joint positions ``q`` and velocities ``v``."""

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Internal signals of the last call to record (``S``: the sliding variable)."""
        return {}

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


def check_gains(cls: type[Controller], spec: Mapping[str, Any]) -> dict[str, Any]:
    """``spec`` merged over ``cls.GAINS``; an unknown key or a non-finite number is refused."""
    unknown = sorted(set(spec) - set(cls.GAINS))
    if unknown:
        raise ScenarioError(
            f"{cls.name}: unknown gain '{unknown[0]}' (accepted: {', '.join(cls.GAINS)})"
        )
    gains = {**cls.GAINS, **spec}
    for key, value in gains.items():
        values = value if isinstance(value, list | tuple) else [value]
        for item in values:
            if isinstance(item, bool) or not isinstance(item, int | float):
                continue
            if not math.isfinite(item):
                raise GainError(f"{cls.name}: {key} = {item} must be finite")
    return gains


def positive(owner: str, **values: float) -> None:
    """Refuse any value that is not > 0, naming it."""
    for key, value in values.items():
        array = np.atleast_1d(np.asarray(value, dtype=float))
        if not np.all(array > 0):
            raise GainError(f"{owner}: {key} = {value} breaks {key} > 0")


def register(name: str) -> Callable[[type[Controller]], type[Controller]]:
    """Class decorator adding a controller to :data:`CONTROLLERS` under ``name``."""

    def decorate(cls: type[Controller]) -> type[Controller]:
        cls.name = name
        CONTROLLERS[name] = cls
        return cls

    return decorate
