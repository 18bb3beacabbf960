"""The singularity-free fixed-time sliding mode controller (SFSMC), eqs 36-44, on n joints.

Two forms share the surface (eq 36), the reaching law (eq 41) and the robust term (eqs 42-44):

* ``paper``: the paper's law with the constant M0 = m0 I of eq 25 and the nominal C0 q_dot + g0
  (one RNEA call a step). Its sigma (eq 28) is the spread of M's eigenvalues, close to 1 on real
  arms (NOTES item 14), where the robust gain 1/(1 - sigma) explodes.
* ``inertia_shaped``: the Slotine-Li form of NOTES item 14 with the nominal model's own M_hat(q),
  C_hat(q, q_dot), g_hat(q): ``tau = M_hat qdd_r + C_hat qd_r + g_hat + tau0 + tau1`` with
  ``qd_r = qd_d - C1 F(e) - C2 Sig^beta(e)`` (so S = q_dot - qd_r) and
  ``qdd_r = qdd_d - (C1 B(e) + beta C2 D^(beta-1)(e)) e_dot``. Then
  ``M_hat S_dot + C_hat S = tau0 + tau1 + rho`` and, M_hat_dot - 2 C_hat being skew, eqs 52-58
  hold with E = I - M_hat M^-1: its sigma measures the model error only.

Departures from the printed text, each a documented default:
* eq 37 drops the factor beta of d/dt Sig^beta(e); eq 39 needs it (NOTES item 3), so it is
  kept unless ``paper_literal=True``.
* psi of eq 67 is computed as tanh(rho_w S / 2), element-wise (NOTES item 7).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
import pinocchio as pin

from ..bounds import (
    DEFAULT_SAMPLES,
    InertiaBounds,
    ModelErrorBounds,
    UncertaintyBounds,
    estimate_inertia_bounds,
    estimate_model_error_bounds,
    estimate_uncertainty_bounds,
)
from ..exceptions import BoundsError, GainError
from ..fixed_time import SettlingBounds, settling_bounds
from ..gains import SFSMCGains
from ..robot import Robot
from ..switching import D_diag, f_and_h, sig, switching_constants, unit_direction
from .controller import Controller, DesignContext, ReferenceSample, check_gains, register

FORMS = ("paper", "inertia_shaped")

#: ``auto`` picks the paper's form while 1/(1 - sigma) stays below this (NOTES item 14).
AUTO_AMPLIFICATION_LIMIT = 10.0

#: Largest slope ``rho_w = "auto"`` picks: FFSMC's rho (Table 3, NOTES item 12).
RHO_W_MAX = 100.0


def auto_switching_slope(
    joint_inertia: np.ndarray, w_typical: float, dt: float, rho_max: float = RHO_W_MAX
) -> np.ndarray:
    """Per-joint slope of psi (eq 67) that a loop sampled every ``dt`` seconds can follow.

    Near S = 0 the robust term -w psi(rho, S) acts as a damper of gain k_i = w rho_i / 2 on
    joint i, whose own torque sees an inertia of at least m_i = min_q 1/(M^-1(q))_ii.
    Sampled with a zero-order hold, that loop stays well damped while k_i dt / m_i <= 1/2,
    i.e. rho_i <= m_i / (w dt). The paper gives no
    rho_w for the manipulator; its arm at 1 kHz allows more than FFSMC's rho = 100, but a real
    arm's light wrist (M_ii ~ 0.01 kg m^2) allows far less, and rho_w = 100 there diverges.
    """
    slope = np.asarray(joint_inertia, dtype=float) / (max(w_typical, 1e-12) * dt)
    return np.minimum(slope, rho_max)


#: ``k1 = k2 = "auto"``: Table 1's value where the joint allows it.
K_TABLE1 = 5.0
#: The K2 term may make S chatter by at most this much in a sampled loop [rad/s].
S_CHATTER = 1e-2
#: The K1 term must stay stable in a sampled loop up to this |S| [rad/s].
S_FAST = 2.0


def auto_reaching_gains(
    joint_inertia: np.ndarray, dt: float, nu1: float, nu2: float, k_max: float = K_TABLE1
) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint K1, K2 of eq 41 that a loop sampled every ``dt`` seconds can follow.

    On a joint of inertia m_i the discrete reaching law S+ = S - dt/m_i (K1 sig^nu1(S) +
    K2 sig^nu2(S)) has two limits. The K2 term (nu2 < 1) has infinite slope at 0 and settles
    into a chatter of amplitude about (K2 dt / (2 m_i))^(1/(1-nu2)); keeping it under
    ``S_CHATTER`` gives K2 <= 2 m_i S_CHATTER^(1-nu2) / dt. The K1 term (nu1 > 1) has a slope
    growing with |S| and turns unstable once K1 nu1 |S|^(nu1-1) dt / m_i > 1; keeping it stable
    up to ``S_FAST`` gives K1 <= m_i / (nu1 S_FAST^(nu1-1) dt). On the paper's arm (m_i ~ 5
    kg m^2) neither cap binds and Table 1's 5.0 stays; on a real arm's wrist they do, and
    T_max (eq 47, smallest K) grows accordingly.
    """
    m = np.asarray(joint_inertia, dtype=float)
    k2 = np.minimum(k_max, 2.0 * m * S_CHATTER ** (1.0 - nu2) / dt)
    k1 = np.minimum(k_max, m / (nu1 * S_FAST ** (nu1 - 1.0) * dt))
    return k1, k2


@register("sfsmc")
class SFSMC(Controller):
    """SFSMC (eqs 36-44) for an n-joint robot.

    Args:
        robot: Supplies the nominal model (C0, g0, or M_hat, C_hat, g_hat).
        gains: Table 1 gains; ``gains.a0`` and ``gains.a1`` must be set (see :func:`design`).
        sigma: The bound ||E|| <= sigma of eq 27 for the chosen form; must be < 1.
        form: ``paper`` or ``inertia_shaped`` (module docstring).
        m0: The scalar of M0 = m0 I (eq 25) [kg m^2]; needed by the paper's form.
        paper_literal: Drop the factor beta in eqs 37 and 39, as printed.
    """

    def __init__(
        self,
        robot: Robot,
        gains: SFSMCGains,
        *,
        sigma: float,
        form: str = "paper",
        m0: float | None = None,
        paper_literal: bool = False,
    ) -> None:
        if form not in FORMS:
            raise GainError(f"controller.form = {form!r} is not one of {', '.join(FORMS)}")
        if not 0 <= sigma < 1:
            raise BoundsError(
                f"sigma = {sigma:.4g} breaks sigma < 1 (eq 28): the nominal model is too far "
                "from the plant for the robust term of eq 44"
            )
        if form == "paper" and not (m0 is not None and m0 > 0):
            raise GainError(f"m0 = {m0} must be > 0 for the paper's form (eq 25)")
        if gains.a0 is None or gains.a1 is None:
            raise GainError("gains.a0 and gains.a1 must be set (or use sfsmc.controllers.design)")
        n = robot.nv
        gains.check_joints(n)
        self.robot, self.gains, self.form = robot, gains, form
        self.sigma, self.m0, self.paper_literal = float(sigma), m0, paper_literal
        self._constants = switching_constants(gains.delta, gains.alpha, gains.r)
        self._c1, self._c2 = gains.vector("c1", n), gains.vector("c2", n)
        self._k1, self._k2 = gains.vector("k1", n), gains.vector("k2", n)
        if gains.rho_w is None:
            raise GainError("gains.rho_w must be set (or use sfsmc.controllers.design for auto)")
        self._rho_w = gains.vector("rho_w", n)
        self._beta_factor = 1.0 if paper_literal else gains.beta
        self._model, self._data = robot.nominal_model, robot.nominal_data
        self._zero = np.zeros(n)
        self.reset()

    GAINS: Mapping[str, Any] = {
        **{f.name: f.default for f in fields(SFSMCGains)},
        "form": "auto",
        "paper_literal": False,
    }

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any], context: DesignContext) -> SFSMC:
        """SFSMC designed by :func:`design` for the context's plant; ``form`` and
        ``paper_literal`` sit beside the Table 1 gains in the table."""
        gains = check_gains(cls, spec)
        form, literal = gains.pop("form"), gains.pop("paper_literal")
        table = {k: v for k, v in spec.items() if k not in ("form", "paper_literal")}
        controller, _ = design(
            context.plant,
            SFSMCGains.from_mapping(table, where="sfsmc gains"),
            form=form,
            disturbance_bound=context.disturbance_bound,
            samples=context.samples,
            seed=context.seed,
            paper_literal=literal,
            dt=context.dt,
        )
        return controller

    def reset(self) -> None:
        self._S = np.zeros(self.robot.nv)

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {"S": self._S}

    def surface(self, e: np.ndarray, e_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """S of eq 36 and the e-part of S_dot, (C1 B(e) + beta C2 D^(beta-1)(e)) e_dot (eq 37,
        NOTES item 3). Element-wise, so it serves a batch of states (B, n) as well."""
        beta = self.gains.beta
        f_e, h_e = f_and_h(e, self._constants)
        S = e_dot + self._c1 * f_e + self._c2 * sig(e, beta)
        rate = (self._c1 * h_e + self._beta_factor * self._c2 * D_diag(e, beta - 1)) * e_dot
        return S, rate

    def reaching_law(self, S: np.ndarray) -> np.ndarray:
        """tau0 = -K1 Sig^nu1(S) - K2 Sig^nu2(S) (eq 41), element-wise (batches too)."""
        return -self._k1 * sig(S, self.gains.nu1) - self._k2 * sig(S, self.gains.nu2)

    def __call__(
        self, t: float, q: np.ndarray, v: np.ndarray, reference: ReferenceSample
    ) -> np.ndarray:
        q_d, v_d, a_d = reference
        e, e_dot = q - q_d, v - v_d
        S, rate = self.surface(e, e_dot)
        config = self.robot.configuration(q)
        if self.form == "paper":
            # eta of eq 39: C0 q_dot + g0 by one RNEA call with zero acceleration
            nominal = pin.rnea(self._model, self._data, config, v, self._zero)
            eta = self.m0 * (rate - a_d) - nominal
        else:
            a_r = a_d - rate
            # M_hat a_r + C_hat v_r + g_hat = rnea(q, v, a_r) + C_hat (v_r - v), v_r - v = -S
            rnea = pin.rnea(self._model, self._data, config, v, a_r)
            coriolis = pin.computeCoriolisMatrix(self._model, self._data, config, v)
            eta = -(rnea - coriolis @ S)
        g = self.gains
        tau0 = self.reaching_law(S)
        w = (g.a0 + g.a1 * float(v @ v) + self.sigma * np.linalg.norm(tau0 - eta)) / (
            1.0 - self.sigma
        )  # eq 44
        # b(S) of eq 43, or psi of eq 67 as tanh (NOTES 7; rho_w checked positive already)
        direction = unit_direction(S) if g.switching == "unit" else np.tanh(0.5 * self._rho_w * S)
        tau1 = -direction * w  # eq 42 (unit) or eq 66 (tanh)
        self._S = S
        return -eta + tau0 + tau1  # eq 40

    def __repr__(self) -> str:
        return (
            f"SFSMC(form={self.form!r}, sigma={self.sigma:.4g}, switching={self.gains.switching!r})"
        )


def with_auto_reaching_gains(gains: SFSMCGains, joint_inertia: np.ndarray, dt: float) -> SFSMCGains:
    """``gains`` with K1, K2 left as ``"auto"`` (None) set by :func:`auto_reaching_gains`."""
    if gains.k1 is not None and gains.k2 is not None:
        return gains
    k1, k2 = auto_reaching_gains(joint_inertia, dt, gains.nu1, gains.nu2)
    return replace(
        gains,
        k1=tuple(k1) if gains.k1 is None else gains.k1,
        k2=tuple(k2) if gains.k2 is None else gains.k2,
    )


@dataclass(frozen=True)
class SFSMCDesign:
    """Everything :func:`design` decided and measured, for summaries and reports."""

    form: str
    reason: str
    sigma: float
    m0: float | None
    a0: float
    a1: float
    a0_source: str
    gains: SFSMCGains
    inertia: InertiaBounds
    model_error: ModelErrorBounds | None
    uncertainty: UncertaintyBounds
    settling: SettlingBounds

    def to_dict(self) -> dict[str, Any]:
        return {
            "form": self.form,
            "form_reason": self.reason,
            "sigma": self.sigma,
            "amplification": 1.0 / (1.0 - self.sigma),
            "m0": self.m0,
            "a0": self.a0,
            "a1": self.a1,
            "a0_a1_source": self.a0_source,
            "gains": self.gains.to_dict(),
            "inertia": self.inertia.to_dict(),
            "model_error": self.model_error.to_dict() if self.model_error else None,
            "uncertainty": self.uncertainty.to_dict(),
            "settling": self.settling.to_dict(),
        }


def design(
    robot: Robot,
    gains: SFSMCGains,
    *,
    form: str = "auto",
    disturbance_bound: float = 0.0,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    paper_literal: bool = False,
    dt: float = 1e-3,
) -> tuple[SFSMC, SFSMCDesign]:
    """Estimate the bounds SFSMC needs, pick its form, and build it.

    ``form="auto"`` takes the paper's form while its amplification 1/(1 - sigma) is at most
    10 and the inertia-shaped form otherwise. ``gains.a0``/``gains.a1`` left as None are
    estimated by eq 29 with the chosen form's sigma (NOTES item 9); ``gains.rho_w`` left as
    None is set per joint by :func:`auto_switching_slope` for the sampling period ``dt`` [s].
    """
    if form not in (*FORMS, "auto"):
        raise GainError(f"controller.form = {form!r} is not one of auto, {', '.join(FORMS)}")
    inertia = estimate_inertia_bounds(robot, samples=samples, seed=seed)
    model_error = estimate_model_error_bounds(robot, samples=samples, seed=seed)
    joint_inertia = np.array(model_error.joint_inertia_min_nominal)
    gains = with_auto_reaching_gains(gains, joint_inertia, dt)
    if form == "auto":
        if inertia.amplification <= AUTO_AMPLIFICATION_LIMIT:
            form = "paper"
            reason = (
                f"auto: the paper's constant-M0 form, as its sigma = {inertia.sigma:.3f} keeps "
                f"the robust gain factor 1/(1 - sigma) = {inertia.amplification:.3g} moderate"
            )
        else:
            form = "inertia_shaped"
            reason = (
                f"auto: the inertia-shaped form (NOTES item 14), as the paper's sigma = "
                f"{inertia.sigma:.4f} would amplify the robust gain {inertia.amplification:.0f}x"
            )
    else:
        reason = f"form = {form} chosen by the scenario"
    if form == "paper":
        sigma, l_factor = inertia.sigma, inertia.gamma1 + inertia.gamma2
    else:
        sigma, l_factor = model_error.sigma, model_error.l
    uncertainty = estimate_uncertainty_bounds(
        robot, sigma, disturbance_bound, samples=samples, seed=seed
    )
    a0 = uncertainty.a0 if gains.a0 is None else gains.a0
    a1 = uncertainty.a1 if gains.a1 is None else gains.a1
    source = "gains" if gains.a0 is not None and gains.a1 is not None else "estimated (eq 29)"
    rho_w = gains.rho_w
    if rho_w is None:
        w_typical = (a0 + sigma * uncertainty.G_M) / (1.0 - sigma)
        rho_w = tuple(auto_switching_slope(joint_inertia, w_typical, dt))
    gains = replace(gains, a0=a0, a1=a1, rho_w=rho_w)
    controller = SFSMC(
        robot,
        gains,
        sigma=sigma,
        form=form,
        m0=inertia.m0 if form == "paper" else None,
        paper_literal=paper_literal,
    )
    settling = settling_bounds(gains, robot.nv, l_factor)
    return controller, SFSMCDesign(
        form=form,
        reason=reason,
        sigma=sigma,
        m0=controller.m0,
        a0=a0,
        a1=a1,
        a0_source=source,
        gains=gains,
        inertia=inertia,
        model_error=model_error,
        uncertainty=uncertainty,
        settling=settling,
    )
