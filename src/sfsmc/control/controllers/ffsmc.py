"""FFSMC: the fast fixed-time SMC of Li and Cai [30] for the SIP, eqs 96-98, as printed.

``S = sig^a1(e1) + k2 a2/(2 a2 - 1) sig^(2 - 1/a2)(e2 + k1 sig^a1(e1))`` (eq 96),
``u = -b^-1 [f - x1d_ddot + k1 a1 |e1|^(a1-1) (phi/k1 + e2) + a sig^gamma1(S) + c sig^gamma2(S)
+ k psi(rho, S)]`` (eq 97) with
``phi = sig^(1/a2)(e2 + k1 sig^a1(e1)) / k2 + k1 a2/(2 a2 - 1) (e2 + k1 sig^a1(e1))`` (eq 98).
Table 3's gains by default (k1 = 5, k2 = 0.1, a1 = 1.1, a2 = 3, a = c = 1, gamma1 = 5/3,
gamma2 = 5/9, k = 2, rho = 100). psi is tanh(rho S / 2) (readings item 7).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ...exceptions import GainError
from ..switching import sig
from .controller import ReferenceSample, positive, register
from .sfsmc_siso import SisoController, drift_and_gain


@register("ffsmc")
class FFSMC(SisoController):
    """Fast fixed-time SMC of eqs 96-98."""

    GAINS: Mapping[str, Any] = {
        "k1": 5.0,
        "k2": 0.1,
        "a1": 1.1,
        "a2": 3.0,
        "a": 1.0,
        "c": 1.0,
        "gamma1": 5.0 / 3.0,
        "gamma2": 5.0 / 9.0,
        "k": 2.0,
        "rho": 100.0,
    }

    def __init__(self, plant, *, k1, k2, a1, a2, a, c, gamma1, gamma2, k, rho) -> None:
        positive("ffsmc", k1=k1, k2=k2, a=a, c=c, k=k, rho=rho, gamma2=gamma2)
        if not (a2 > 1 and 1 < a1 < 2 - 1 / a2):
            raise GainError(f"ffsmc: a1 = {a1}, a2 = {a2} break a2 > 1, 1 < a1 < 2 - 1/a2")
        self.plant = plant
        self.k1, self.k2, self.a1, self.a2, self.a, self.c = k1, k2, a1, a2, a, c
        self.gamma1, self.gamma2, self.k, self.rho = gamma1, gamma2, k, rho
        self.reset()

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, reference: ReferenceSample):
        q_d, v_d, a_d = reference
        e1, e2 = q - q_d, v - v_d
        k1, k2, a1, a2 = self.k1, self.k2, self.a1, self.a2
        inner = e2 + k1 * sig(e1, a1)
        coefficient = k2 * a2 / (2 * a2 - 1)
        S = sig(e1, a1) + coefficient * sig(inner, 2 - 1 / a2)  # eq 96
        phi = sig(inner, 1 / a2) / k2 + k1 * a2 / (2 * a2 - 1) * inner  # eq 98
        drift, gain = drift_and_gain(self.plant, q, v)
        bracket = (
            drift
            - a_d
            + k1 * a1 * np.abs(e1) ** (a1 - 1) * (phi / k1 + e2)
            + self.a * sig(S, self.gamma1)
            + self.c * sig(S, self.gamma2)
            + self.k * np.tanh(0.5 * self.rho * S)
        )
        self._S = S
        return -bracket / gain  # eq 97

    def __repr__(self) -> str:
        return f"FFSMC(k1={self.k1}, k2={self.k2}, a1={self.a1}, a2={self.a2})"
