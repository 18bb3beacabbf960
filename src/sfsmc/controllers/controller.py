"""The controller interface every controller in sfsmc implements, and the registry of them.

A controller holds only its own state (an observer's integrals, say). The simulator calls
``reset()`` once, then ``controller(t, q, v, reference)`` once per sample, where ``reference``
is ``(q_d, v_d, a_d)``, and reads :meth:`Controller.diagnostics` for what to record.
Adding a controller is adding one module that subclasses :class:`Controller` and decorates
the class with :func:`register`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

ReferenceSample = tuple[np.ndarray, np.ndarray, np.ndarray]

#: name -> controller class, filled by :func:`register`.
CONTROLLERS: dict[str, type[Controller]] = {}


class Controller(ABC):
    """A sampled feedback law tau = u(t, q, v, reference) [N m]."""

    #: Registry name, set by :func:`register`.
    name: str = ""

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


def register(name: str) -> Callable[[type[Controller]], type[Controller]]:
    """Class decorator adding a controller to :data:`CONTROLLERS` under ``name``."""

    def decorate(cls: type[Controller]) -> type[Controller]:
        cls.name = name
        CONTROLLERS[name] = cls
        return cls

    return decorate
