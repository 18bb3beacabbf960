"""SFSMC for a single-input plant with a known control gain: the SIP law of eqs 94-95.

``S = e2 + C1 f(e1) + C2 sig^beta(e1)`` (eq 94) and
``u = -b^-1 [f - x1d_ddot + C1 h(e1) e2 + C2 beta |e1|^(beta-1) e2 + k psi(rho, S)
+ a3 sig^gamma1(S) + c3 sig^gamma2(S)]`` (eq 95), with f(x), b(x) the plant's exact drift and
control gain (eq 90). Table 3 gives no k and rho; FFSMC's k = 2, rho = 100 are used
(readings item 12). psi is tanh(rho S / 2) (readings item 7).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..switching import f_and_h, sig, switching_constants
from .controller import Controller, ReferenceSample, positive, register


def drift_and_gain(plant, q: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """The plant's exact f(x) and b(x) (the SIP's eq 90); what every SISO law here inverts."""
    if not hasattr(plant, "f_b"):
        from ...exceptions import ScenarioError

        raise ScenarioError(
            f"{plant!r} has no closed-form f(x), b(x): the SISO controllers need a plant like 'sip'"
        )
    return plant.f_b(float(q[0]), float(v[0]))


class SisoController(Controller):
    """Base of the single-input laws: the plant with a closed-form f, b, and the recorded S."""

    plant: Any

    def reset(self) -> None:
        self._S = np.zeros(1)

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {"S": self._S}


@register("sfsmc_siso")
class SFSMCSiso(SisoController):
    """SFSMC for the SIP (eqs 94-95), Table 3's gains by default."""

    GAINS: Mapping[str, Any] = {
        "delta": 0.2,
        "r": 1.8,
        "beta": 1.1,
        "c1": 5.0,
        "c2": 1.5,
        "a3": 3.0,
        "c3": 5.0,
        "gamma1": 1.1,
        "gamma2": 0.8,
        "k": 2.0,
        "rho": 100.0,
    }

    def __init__(self, plant, *, delta, r, beta, c1, c2, a3, c3, gamma1, gamma2, k, rho):
        positive("sfsmc_siso", c1=c1, c2=c2, a3=a3, c3=c3, k=k, rho=rho, gamma2=gamma2)
        self.plant = plant
        self.constants = switching_constants(delta, r=r)
        self.beta, self.c1, self.c2, self.a3, self.c3 = beta, c1, c2, a3, c3
        self.gamma1, self.gamma2, self.k, self.rho = gamma1, gamma2, k, rho
        self.reset()

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, reference: ReferenceSample):
        q_d, v_d, a_d = reference
        e1, e2 = q - q_d, v - v_d
        f_e, h_e = f_and_h(e1, self.constants)
        S = e2 + self.c1 * f_e + self.c2 * sig(e1, self.beta)  # eq 94
        drift, gain = drift_and_gain(self.plant, q, v)
        bracket = (
            drift
            - a_d
            + self.c1 * h_e * e2
            + self.c2 * self.beta * np.abs(e1) ** (self.beta - 1.0) * e2
            + self.k * np.tanh(0.5 * self.rho * S)
            + self.a3 * sig(S, self.gamma1)
            + self.c3 * sig(S, self.gamma2)
        )
        self._S = S
        return -bracket / gain  # eq 95

    def __repr__(self) -> str:
        return f"SFSMCSiso(delta={self.constants.delta}, beta={self.beta})"
