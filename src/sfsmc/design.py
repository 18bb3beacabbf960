"""The design of SFSMC for one robot: bounds, form, gains, sigma and T_max, decided once.

``sfsmc bound`` prints a :class:`Design` and ``sfsmc track`` runs the controller it builds, so
for the same input the two report the same form, gains, sigma and T_max. :func:`design`
estimates the bounds the law needs (:mod:`sfsmc.bounds`, cached per robot, samples and seed),
chooses the form, resolves the gains left as ``"auto"`` or ``"estimate"`` and evaluates the
fixed-time bounds (:mod:`sfsmc.fixed_time`).

* ``form = "auto"`` takes the paper's constant-M0 form while its amplification
  1/(1 - sigma) of eq 44 stays at most :data:`AUTO_AMPLIFICATION_LIMIT`, and the inertia-shaped
  form (readings item 14) otherwise.
* a0, a1 left as None are estimated by eq 29 with the chosen form's sigma (readings item 9).
* K1, K2 and rho_w left as None ("auto") are Table 1's values capped per joint for the sampling
  period: :func:`auto_reaching_gains`, :func:`auto_switching_slope`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .bounds import (
    DEFAULT_BUDGET,
    DEFAULT_SAMPLES,
    DEFAULT_TOLERANCE,
    InertiaBounds,
    ModelErrorBounds,
    UncertaintyBounds,
    estimate_inertia_bounds,
    estimate_model_error_bounds,
    estimate_uncertainty_bounds,
)
from .controllers.sfsmc import FORMS, SFSMC
from .exceptions import GainError
from .fixed_time import SettlingBounds, settling_bounds
from .gains import SFSMCGains
from .robot import Robot

#: ``auto`` picks the paper's form while 1/(1 - sigma) stays below this (readings item 14).
AUTO_AMPLIFICATION_LIMIT = 10.0

#: Largest slope ``rho_w = "auto"`` picks: FFSMC's rho (Table 3, readings item 12).
RHO_W_MAX = 100.0

#: ``k1 = k2 = "auto"``: Table 1's value where the joint allows it [N m].
K_TABLE1 = 5.0
#: The K2 term may make S chatter by at most this much in a sampled loop [rad/s].
S_CHATTER = 1e-2
#: The K1 term must stay stable in a sampled loop up to this |S| [rad/s].
S_FAST = 2.0


def auto_switching_slope(
    joint_inertia: np.ndarray, w_typical: float, dt: float, rho_max: float = RHO_W_MAX
) -> np.ndarray:
    """Per-joint slope of psi (eq 67) that a loop sampled every ``dt`` seconds can follow.

    Near S = 0 the robust term -w psi(rho, S) acts as a damper of gain k_i = w rho_i / 2 on
    joint i, whose own torque sees an inertia of at least m_i = min_q 1/(M^-1(q))_ii.
    Sampled with a zero-order hold, that loop stays well damped while k_i dt / m_i <= 1/2,
    i.e. rho_i <= m_i / (w dt). The paper gives no rho_w for the manipulator; its arm at 1 kHz
    allows more than FFSMC's rho = 100, but a real arm's light wrist (M_ii ~ 0.01 kg m^2)
    allows far less, and rho_w = 100 there diverges.
    """
    slope = np.asarray(joint_inertia, dtype=float) / (max(w_typical, 1e-12) * dt)
    return np.minimum(slope, rho_max)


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
class Design:
    """Everything :func:`design` decided and measured; :meth:`controller` builds the law.

    Attributes:
        form: ``paper`` or ``inertia_shaped``; reason: why (one line).
        sigma: The bound ||E|| <= sigma of eq 27 for the form (readings items 9, 14).
        m0: M0 = m0 I of eq 25 [kg m^2] (paper form), else None.
        a0, a1: Eq 29's bounds used by eq 44 [N m], [N m s^2]; a0_source: given or estimated.
        gains: Every gain resolved (no None left).
        inertia, model_error, uncertainty: The sampled bounds.
        settling: T_max by each reading (eqs 46-48, readings items 4, 15).
        dt: The sampling period the auto gains were chosen for [s].
        paper_literal: Eqs 37, 39 as printed (readings item 3).
    """

    form: str
    reason: str
    sigma: float
    m0: float | None
    a0: float
    a1: float
    a0_source: str
    gains: SFSMCGains
    inertia: InertiaBounds
    model_error: ModelErrorBounds
    uncertainty: UncertaintyBounds
    settling: SettlingBounds
    dt: float
    paper_literal: bool
    robot: Robot = field(repr=False, compare=False)

    @property
    def amplification(self) -> float:
        """The factor 1/(1 - sigma) on the switching gain of eq 44."""
        return 1.0 / (1.0 - self.sigma)

    def controller(self) -> SFSMC:
        """The SFSMC law of this design, on the robot it was designed for."""
        return SFSMC(
            self.robot,
            self.gains,
            sigma=self.sigma,
            form=self.form,
            m0=self.m0,
            paper_literal=self.paper_literal,
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "form": self.form,
            "form_reason": self.reason,
            "sigma": self.sigma,
            "amplification": self.amplification,
            "m0": self.m0,
            "a0": self.a0,
            "a1": self.a1,
            "a0_a1_source": self.a0_source,
            "gains": self.gains.to_dict(),
            "inertia": self.inertia.to_dict(),
            "model_error": self.model_error.to_dict(),
            "uncertainty": self.uncertainty.to_dict(),
            "settling": self.settling.to_dict(),
            "dt": self.dt,
            "paper_literal": self.paper_literal,
        }


def design(
    robot: Robot,
    gains: SFSMCGains,
    *,
    form: str = "auto",
    disturbance_bound: float = 0.0,
    samples: int | None = None,
    seed: int = 0,
    refine: bool = True,
    tolerance: float = DEFAULT_TOLERANCE,
    budget: float = DEFAULT_BUDGET,
    paper_literal: bool = False,
    dt: float = 1e-3,
) -> Design:
    """Estimate the bounds SFSMC needs, pick its form, resolve the gains (module docstring).

    Args:
        robot: The robot (true plant for the bounds, nominal model for the law).
        gains: Table 1 gains; None entries are resolved (``"auto"``, ``"estimate"``).
        form: ``auto``, ``paper`` or ``inertia_shaped``.
        disturbance_bound: d_M of eq 1 [N m], for a0 (eq 29).
        samples, seed, refine, tolerance, budget: Joint-space sampling of the bounds
            (``[bounds]``; samples None converges, :func:`sfsmc.bounds.estimate_inertia_bounds`).
        paper_literal: Eqs 37 and 39 as printed.
        dt: Sampling period the auto gains are chosen for [s].
    """
    if form not in ("auto", *FORMS):
        raise GainError(f"controller.form = {form!r} is not one of auto, {', '.join(FORMS)}")
    gains.check_joints(robot.nv)
    inertia = estimate_inertia_bounds(
        robot, samples=samples, seed=seed, refine=refine, tolerance=tolerance, budget=budget
    )
    model_error = estimate_model_error_bounds(robot, samples=inertia.samples, seed=seed)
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
                f"auto: the inertia-shaped form (readings item 14), as the paper's sigma = "
                f"{inertia.sigma:.4f} would amplify the robust gain {inertia.amplification:.0f}x"
            )
    else:
        reason = f"form = {form} chosen by the scenario"
    if form == "paper":
        sigma, l_factor = inertia.sigma, inertia.gamma1 + inertia.gamma2
    else:
        sigma, l_factor = model_error.sigma, model_error.l
    uncertainty = estimate_uncertainty_bounds(
        robot, sigma, disturbance_bound, samples=samples or DEFAULT_SAMPLES, seed=seed
    )
    a0 = uncertainty.a0 if gains.a0 is None else gains.a0
    a1 = uncertainty.a1 if gains.a1 is None else gains.a1
    source = "gains" if gains.a0 is not None and gains.a1 is not None else "estimated (eq 29)"
    rho_w = gains.rho_w
    if rho_w is None:
        w_typical = (a0 + sigma * uncertainty.G_M) / (1.0 - sigma)
        rho_w = tuple(auto_switching_slope(joint_inertia, w_typical, dt))
    gains = replace(gains, a0=a0, a1=a1, rho_w=rho_w)
    result = Design(
        form=form,
        reason=reason,
        sigma=sigma,
        m0=inertia.m0 if form == "paper" else None,
        a0=a0,
        a1=a1,
        a0_source=source,
        gains=gains,
        inertia=inertia,
        model_error=model_error,
        uncertainty=uncertainty,
        settling=settling_bounds(gains, robot.nv, l_factor),
        dt=dt,
        paper_literal=paper_literal,
        robot=robot,
    )
    result.controller()  # refuse a bad design now (sigma >= 1, say), not when it first runs
    return result


def design_case(plan, case) -> Design:
    """The design of one case of a :class:`sfsmc.plan.Plan` (its settings and disturbance)."""
    return design(
        plan.robot,
        case.gains,
        form=plan.controller.form,
        disturbance_bound=plan.disturbance.bound,
        samples=plan.sampling.samples,
        seed=plan.sampling.seed,
        refine=plan.sampling.refine,
        tolerance=plan.sampling.tolerance,
        budget=plan.sampling.budget,
        paper_literal=plan.controller.paper_literal,
        dt=plan.simulation.dt,
    )
