"""Plants that are not URDF robots: the paper's single inverted pendulum (Section IV.B).

The simulator and the metrics need only what :class:`Plant` lists; a
:class:`sfsmc.model.robot.Robot` provides it through Pinocchio, :class:`InvertedPendulum` from the
paper's closed-form f and b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Plant(Protocol):
    """What :func:`sfsmc.simulation.loop.simulate` and :func:`sfsmc.cases.metrics.compute_metrics`
    use."""

    name: str
    nv: int
    joint_names: tuple[str, ...]
    effort_limit: np.ndarray

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Acceleration under the input ``tau`` (and the plant's own disturbance, if any)."""

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The input that produces acceleration ``a`` at (q, v)."""


@dataclass(frozen=True)
class InvertedPendulum:
    """Single inverted pendulum on a cart, pole angle as output, cart force as input (eq 89).

    ``x1_ddot = f(x) + b(x) u + d(x)`` with f and b of eq 90 (a uniform pole of mass m and half
    length l on a cart of mass m_c; the cart position is left free) and the state-dependent
    disturbance ``d = sin(10 x1) + cos(x2)`` of eq 91, part of the plant here. x1 is the pole's
    tilt from upright; with b > 0, u is the force on the cart *against* the direction of positive
    tilt (``tests/model/test_plant.py`` checks f and b against a Pinocchio cart-pole).

    Attributes:
        cart_mass: m_c [kg]; pole_mass: m [kg]; half_length: l [m]; gravity: g1 [m/s^2].
        disturbance: Apply eq 91's d(x) (on by default).
    """

    cart_mass: float = 1.0
    pole_mass: float = 0.1
    half_length: float = 0.5
    gravity: float = 9.8
    disturbance: bool = True
    name: str = "sip"

    nv = 1
    joint_names = ("pole",)

    @property
    def effort_limit(self) -> np.ndarray:
        return np.full(1, math.inf)

    def f_b(self, x1: float, x2: float) -> tuple[float, float]:
        """f(x) and b(x) of eq 90 [rad/s^2], [rad/(s^2 N)]."""
        total = self.cart_mass + self.pole_mass
        c, s = math.cos(x1), math.sin(x1)
        denominator = self.half_length * (4.0 / 3.0 - self.pole_mass * c * c / total)
        f = self.gravity * s - self.pole_mass * self.half_length * x2 * x2 * c * s / total
        return f / denominator, (c / total) / denominator

    def d(self, x1: float, x2: float) -> float:
        """Disturbance of eq 91 [rad/s^2]."""
        return math.sin(10.0 * x1) + math.cos(x2) if self.disturbance else 0.0

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        x1, x2 = float(q[0]), float(v[0])
        f, b = self.f_b(x1, x2)
        return np.array([f + b * float(tau[0]) + self.d(x1, x2)])

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        x1, x2 = float(q[0]), float(v[0])
        f, b = self.f_b(x1, x2)
        return np.array([(float(a[0]) - f - self.d(x1, x2)) / b])

    def __repr__(self) -> str:
        return f"InvertedPendulum(m_c={self.cart_mass}, m={self.pole_mass}, l={self.half_length})"


PLANTS = {"sip": InvertedPendulum}
