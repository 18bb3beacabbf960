"""FTSMC: the fast terminal sliding mode controller the paper compares with (eqs 75-78, [12]).

``S = e + Sig^Gamma1(e) + Sig^Gamma2(e_dot)`` (eq 75) and
``tau = -M0(q) [M2 S + (zeta + M1) S/||S|| + F2 + Gamma2^-1 (I + Gamma1 D^(Gamma1-1)(e))
Sig^(2-Gamma2)(e_dot)]`` (eq 76) with ``zeta = ||M0^-1(q)|| (b0 + b1 ||q|| + b2 ||q_dot||^2)``
(eq 77) and ``F2 = -M0^-1(q) (C0(q, q_dot) q_dot + g0(q)) - q_dd_d`` (eq 78, read with the
``q_dot`` the text drops: readings item 11). M0(q), C0, g0 are the nominal model's (the paper's
FTSMC uses the nominal masses, not the constant M0 of eq 25). Since
``-M0 F2 = C0 q_dot + g0 + M0 q_dd_d``, the whole law is one RNEA call of the nominal model at
the commanded acceleration, plus one CRBA for ||M0^-1(q)||.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ...exceptions import GainError
from ..switching import sig, unit_direction
from .controller import Controller, ReferenceSample, positive, register


@register("ftsmc")
class FTSMC(Controller):
    """Fast terminal SMC of eqs 75-78 with Table 1's gains by default."""

    GAINS: Mapping[str, Any] = {
        "gamma1": 2.0,
        "gamma2": 5.0 / 3.0,
        "m1": 2.0,
        "m2": 2.0,
        "b0": 12.0,
        "b1": 2.2,
        "b2": 2.8,
    }

    def __init__(self, robot, *, gamma1, gamma2, m1, m2, b0, b1, b2) -> None:
        positive("ftsmc", m1=m1, m2=m2, b0=b0, b1=b1, b2=b2)
        if not np.all((np.asarray(gamma2) > 1) & (np.asarray(gamma2) < 2)):
            raise GainError(f"ftsmc: gamma2 = {gamma2} breaks 1 < gamma2 < 2 (eq 75)")
        if not np.all(np.asarray(gamma1) >= 1):
            raise GainError(f"ftsmc: gamma1 = {gamma1} breaks gamma1 >= 1 (D^(gamma1-1) of eq 76)")
        self.robot = robot
        n = robot.nv
        self.gamma1 = np.broadcast_to(np.asarray(gamma1, float), (n,)).copy()
        self.gamma2 = np.broadcast_to(np.asarray(gamma2, float), (n,)).copy()
        self.m1, self.m2, self.b = float(m1), float(m2), (float(b0), float(b1), float(b2))
        self._S = np.zeros(n)

    def reset(self) -> None:
        self._S = np.zeros(self.robot.nv)

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {"S": self._S}

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, reference: ReferenceSample):
        q_d, v_d, a_d = reference
        e, e_dot = q - q_d, v - v_d
        S = e + sig(e, self.gamma1) + sig(e_dot, self.gamma2)  # eq 75
        robot, model, data = self.robot, self.robot.nominal_model, self.robot.nominal_data
        config = robot.configuration(q)
        mass = pin.crba(model, data, config)
        inverse_norm = 1.0 / np.linalg.eigvalsh(mass, UPLO="U")[0]  # ||M0^-1(q)||, 2-norm
        b0, b1, b2 = self.b
        zeta = inverse_norm * (b0 + b1 * np.linalg.norm(q) + b2 * float(v @ v))  # eq 77
        # Gamma2^-1 (I + Gamma1 D^(Gamma1-1)(e)); Gamma1 >= 1 keeps it finite at e = 0
        shaping = (1.0 + self.gamma1 * np.abs(e) ** (self.gamma1 - 1.0)) / self.gamma2
        bracket = (
            self.m2 * S
            + (zeta + self.m1) * unit_direction(S)
            + shaping * sig(e_dot, 2.0 - self.gamma2)
            - a_d
        )
        self._S = S
        # -M0 [bracket + F2] = M0 (-bracket) + C0 q_dot + g0: RNEA at acceleration -bracket
        return pin.rnea(model, data, config, v, -bracket).copy()

    def __repr__(self) -> str:
        return f"FTSMC(gamma1={self.gamma1.tolist()}, gamma2={self.gamma2.tolist()})"
