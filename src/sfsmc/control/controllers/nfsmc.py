"""NFSMC: the non-singular fixed-time SMC of Zuo [29] for the SIP, eqs 99-102.

Surface ``S = e1 + sig^(q1/p1)(kappa e2)`` with ``kappa(e1) = 1/(a1 |e1|^(m1/n1 - p1/q1) + c1)``
(eqs 63-64, 99, 101; eq 99's ``kappa e1`` is read as eq 63's ``kappa e2``: readings item 12).

The law of eq 100 is garbled (a factor 1/(b kappa) inside a bracket already multiplied by
-1/b, and a sign); it is re-derived here from the surface so that
``S_dot = -mu (a2 sig^(m2/n2)(S) + c2 sig^(p2/q2)(S)) - (q1/p1) kappa^(q1/p1) |e2|^(q1/p1-1)
(gamma sign(S) - d)``, which is what eq 100 is built to give::

    u = b^-1 [x1d_ddot - f + kappa a1 rho' sig^(rho'-1)(e1) e2^2 - (p1/q1) kappa^(-q1/p1)
        sig^(2 - q1/p1)(e2) - (p1/q1) kappa^(-q1/p1) mu |e2|^(1 - q1/p1)
        (a2 sig^(m2/n2)(S) + c2 sig^(p2/q2)(S)) - gamma sign(S)],   rho' = m1/n1 - p1/q1

with ``mu`` of eq 102 removing the singularity of |e2|^(1-q1/p1) at e2 = 0 (Table 3's
``tau_1 = 0.1`` is its ``vartheta_1``: readings item 12). Table 3 gives no gamma; 2 (FFSMC's k,
and the bound of eq 91's disturbance) is the default.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ...exceptions import GainError
from ..switching import sig
from .controller import ReferenceSample, positive, register
from .sfsmc_siso import SisoController, drift_and_gain


@register("nfsmc")
class NFSMC(SisoController):
    """Non-singular fixed-time SMC of eqs 99-102 (re-derived law, see the module docstring)."""

    GAINS: Mapping[str, Any] = {
        "a1": 2.0,
        "c1": 2.0,
        "a2": 1.0,
        "c2": 1.0,
        "m1": 9,
        "n1": 5,
        "p1": 7,
        "q1": 9,
        "m2": 5,
        "n2": 3,
        "p2": 5,
        "q2": 9,
        "theta1": 0.1,
        "gamma": 2.0,
    }

    def __init__(
        self, plant, *, a1, c1, a2, c2, m1, n1, p1, q1, m2, n2, p2, q2, theta1, gamma
    ) -> None:
        positive("nfsmc", a1=a1, c1=c1, a2=a2, c2=c2, theta1=theta1, gamma=gamma)
        if not (m1 > n1 and p1 < q1 < 2 * p1 and m1 / n1 - p1 / q1 > 1):
            raise GainError(
                f"nfsmc: m1/n1 = {m1}/{n1}, q1/p1 = {q1}/{p1} break m1 > n1, p1 < q1 < 2 p1 "
                "and m1/n1 - p1/q1 > 1 (eq 64)"
            )
        self.plant = plant
        self.a1, self.c1, self.a2, self.c2, self.theta1, self.gamma = a1, c1, a2, c2, theta1, gamma
        self.power = q1 / p1  # q1/p1 in (1, 2)
        self.excess = m1 / n1 - p1 / q1  # rho' > 1
        self.fast, self.slow = m2 / n2, p2 / q2
        self.reset()

    def _mu_term(self, e2: np.ndarray) -> np.ndarray:
        """mu(e2) |e2|^(1 - q1/p1) of eq 102, finite at e2 = 0."""
        g = np.abs(e2) ** (self.power - 1.0)  # |e2|^(q1/p1 - 1) -> 0 at e2 = 0
        small = g <= self.theta1
        safe = np.where(g > 0, g, 1.0)
        mu_over_g = np.where(
            small,
            np.where(
                g > 0, np.sin(0.5 * np.pi * g / self.theta1) / safe, 0.5 * np.pi / self.theta1
            ),
            1.0 / safe,
        )
        return mu_over_g

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, reference: ReferenceSample):
        q_d, v_d, a_d = reference
        e1, e2 = q - q_d, v - v_d
        kappa = 1.0 / (self.a1 * np.abs(e1) ** self.excess + self.c1)  # eq 101
        S = e1 + sig(kappa * e2, self.power)  # eq 99 with kappa e2 (eq 63)
        ratio = 1.0 / self.power  # p1/q1
        drift, gain = drift_and_gain(self.plant, q, v)
        reaching = self.a2 * sig(S, self.fast) + self.c2 * sig(S, self.slow)
        command = (
            a_d
            - drift
            + kappa * self.a1 * self.excess * sig(e1, self.excess - 1.0) * e2**2
            - ratio * kappa ** (-self.power) * sig(e2, 2.0 - self.power)
            - ratio * kappa ** (-self.power) * self._mu_term(e2) * reaching
            - self.gamma * np.sign(S)
        )
        self._S = S
        return command / gain

    def __repr__(self) -> str:
        return f"NFSMC(q1/p1={self.power:.4g}, gamma={self.gamma})"
