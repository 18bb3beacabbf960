"""ITSMC: the integral terminal SMC with an observer that the paper compares with (eqs 79-84).

Observer (eq 79) with x1 = e, x2 = e_dot::

    xh1_dot = xh2 + (eta - w) sign(x1 - xh1)
    xh2_dot = M0^-1 (tau - C0 q_dot - g0 - M0 q_dd_d) + (x2 - xh2)
    w = -(gamma1 + gamma2)/2 sqrt(n) (a0 + a1 ||q_dot||^2 + sigma ||tau||)          (eq 80)

Surface and law (eqs 81-84)::

    S_hat = xh2 + int (Kp Sig^a1(x1) + Kd Sig^a2(x2)) dt,   a2 = 2 a1 / (a1 + 1)
    tau = C0 q_dot + g0 + M0 q_dd_d - M0 (Kp Sig^a1(x1) + Kd Sig^a2(x2))
          - M0 (lambda1 Sig^(1/2)(S_hat) + int lambda2 sign(S_hat) dt)

Readings (readings item 11): eq 80 puts tau inside its own observer gain, an algebraic loop, so
the previous sample's tau is used; "sign(e1)" and "+ e2" of eq 79 are read as the observer
errors x1 - xh1 and x2 - xh2. M0 is the constant 2/(gamma1 + gamma2) I of eq 25 (the paper
gives ITSMC the same M0 as SFSMC) and C0, g0 the nominal model's. The integrals and the
observer advance by forward Euler over each sampling interval.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ...exceptions import GainError
from ..switching import sig
from .controller import Controller, DesignContext, ReferenceSample, check_gains, positive, register


@register("itsmc")
class ITSMC(Controller):
    """Integral terminal SMC with observer, eqs 79-84, Table 1's gains by default."""

    GAINS: Mapping[str, Any] = {
        "a0": 12.0,
        "a1": 2.8,
        "eta": 2.0,
        "kp": 7.0,
        "kd": 5.0,
        "alpha1": 0.5,
        "lambda1": 2.0,
        "lambda2": 2.0,
    }

    def __init__(
        self,
        robot,
        *,
        gamma1: float,
        gamma2: float,
        sigma: float,
        a0,
        a1,
        eta,
        kp,
        kd,
        alpha1,
        lambda1,
        lambda2,
    ) -> None:
        positive(
            "itsmc",
            a0=a0,
            a1=a1,
            eta=eta,
            kp=kp,
            kd=kd,
            lambda1=lambda1,
            lambda2=lambda2,
            gamma1=gamma1,
            gamma2=gamma2,
        )
        if not 0 < alpha1 < 1:
            raise GainError(f"itsmc: alpha1 = {alpha1} breaks 0 < alpha1 < 1 (eq 84)")
        self.robot = robot
        self.m0 = 2.0 / (gamma1 + gamma2)  # eq 25
        self.w_scale = (gamma1 + gamma2) / 2.0 * np.sqrt(robot.nv)
        self.sigma, self.a0, self.a1, self.eta = sigma, a0, a1, eta
        self.kp, self.kd, self.lambda1, self.lambda2 = kp, kd, lambda1, lambda2
        self.alpha1, self.alpha2 = alpha1, 2.0 * alpha1 / (alpha1 + 1.0)
        self.reset()

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any], context: DesignContext) -> ITSMC:
        bounds = context.inertia_bounds()
        return cls(
            context.plant,
            gamma1=bounds.gamma1,
            gamma2=bounds.gamma2,
            sigma=bounds.sigma,
            **check_gains(cls, spec),
        )

    def reset(self) -> None:
        n = self.robot.nv
        self._state = None  # the previous sample's signals, integrated over the next interval
        self._xh1, self._xh2 = np.zeros(n), np.zeros(n)
        self._integral, self._sign_integral = np.zeros(n), np.zeros(n)
        self._S = np.zeros(n)

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {"S": self._S}

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, reference: ReferenceSample):
        q_d, v_d, a_d = reference
        x1, x2 = q - q_d, v - v_d
        robot = self.robot
        nominal = pin.rnea(
            robot.nominal_model, robot.nominal_data, robot.configuration(q), v, np.zeros(robot.nv)
        )  # C0 q_dot + g0
        if self._state is None:  # first sample: the observer starts on the measured state
            self._xh1, self._xh2 = x1.copy(), x2.copy()
        else:
            t0, x1_0, x2_0, v0, nominal0, a_d0, integrand0, sign0, tau0 = self._state
            dt = t - t0
            w = -self.w_scale * (
                self.a0 + self.a1 * float(v0 @ v0) + self.sigma * np.linalg.norm(tau0)
            )  # eq 80, previous tau
            xh1_dot = self._xh2 + (self.eta - w) * np.sign(x1_0 - self._xh1)
            xh2_dot = (tau0 - nominal0) / self.m0 - a_d0 + (x2_0 - self._xh2)
            self._xh1 = self._xh1 + dt * xh1_dot
            self._xh2 = self._xh2 + dt * xh2_dot
            self._integral = self._integral + dt * integrand0
            self._sign_integral = self._sign_integral + dt * sign0
        integrand = self.kp * sig(x1, self.alpha1) + self.kd * sig(x2, self.alpha2)
        S = self._xh2 + self._integral  # eq 81
        tau = (
            nominal
            + self.m0 * a_d
            - self.m0 * integrand
            - self.m0 * (self.lambda1 * sig(S, 0.5) + self._sign_integral)
        )  # eqs 82-84
        self._state = (t, x1, x2, v.copy(), nominal, a_d, integrand, self.lambda2 * np.sign(S), tau)
        self._S = S
        return tau

    def __repr__(self) -> str:
        return f"ITSMC(m0={self.m0:.4g}, sigma={self.sigma:.4g})"
