"""The design of SFSMC for one robot: bounds, form, gains, sigma and T_max, decided once.

``sfsmc bound`` prints a :class:`Design` and ``sfsmc track`` runs the controller it builds, so
for the same input the two report the same form, gains, sigma and T_max. :func:`design`
estimates the bounds the law needs (:mod:`sfsmc.model.bounds`, cached per robot, samples and seed),
chooses the form, resolves the gains left as ``"auto"`` or ``"estimate"`` and evaluates the
fixed-time bounds (:mod:`sfsmc.control.fixed_time`).

* ``form = "auto"`` takes the paper's constant-M0 form while its amplification
  1/(1 - sigma) of eq 44 stays at most :data:`AUTO_AMPLIFICATION_LIMIT`, and the inertia-shaped
  form (readings item 14) otherwise.
* a0, a1 left as None are estimated by eq 29 with the chosen form's sigma (readings item 9).
* K1, K2 and rho_w left as None ("auto"): for the explicit law, Table 1's values capped per
  joint for the sampling period (:func:`auto_reaching_gains`, :func:`auto_switching_slope`);
  the implicit law is stable for any gain and takes Table 1's K1 = K2 = 5 and rho_w = 100
  uncapped (readings item 25).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..exceptions import BoundsError, GainError, SensingError
from ..model.bounds import (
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
from ..model.robot import Robot
from .controllers.controller import DesignContext, check_gains
from .controllers.sfsmc import DISCRETIZATIONS, FORMS, SFSMC
from .fixed_time import (
    IMPLICIT_ASSUMPTIONS,
    PAPER_MEANING,
    T_MAX_MEANING,
    ImplicitBounds,
    SettlingBounds,
    implicit_bounds,
    settling_bounds,
)
from .gains import SFSMCGains
from .measurement import MeasurementChain, MeasurementSetup
from .sampled_loop import (
    LoopChoice,
    analyse,
    choose_loop,
    law_model,
    noise_filters,
    reaching_ratio_range,
    slope_filter_for,
)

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
        loop: The implicit law's sampled loop under its measurements, analysed, and the
            estimate filter and reaching step chosen for it (:mod:`sfsmc.control.sampled_loop`).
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
    discretization: str = "explicit"
    velocity_cap: tuple[float, ...] | None = None
    tde: int = 0
    effort: tuple[float, ...] | None = None
    measurement: MeasurementChain = field(default_factory=MeasurementChain)
    step: float = 1.0
    tde_filter: tuple[float, ...] | float = 0.0
    slope_filter: float = 0.0
    spectrum: tuple[float, float] = (math.nan, math.nan)
    implicit: ImplicitBounds | None = None
    loop: LoopChoice | None = None

    @property
    def t_max(self) -> float:
        """T_max of the law that runs: eqs 46-48 for the explicit law (the paper's), the bound
        as shipped for the implicit one (readings item 28) [s]."""
        return self.settling.T_max if self.implicit is None else self.implicit.T_max

    def run_bounds(
        self, q0: np.ndarray, v0: np.ndarray, reference: np.ndarray, law: SFSMC | None = None
    ) -> ImplicitBounds | None:
        """T_max(e0, v0): the implicit law's bound from one run's own start (readings item 37):
        the traversal from its |e_i(0)| (wrapped for a continuous joint), the reaching from its
        |S_i(0)| (eq 36 at the start); None for the explicit law (eqs 46-48 have no such
        form). ``reference``: (q_d, v_d, a_d) at t = 0, shape (3, n); ``law``: this design's
        controller, if already built (many starts)."""
        if self.implicit is None:
            return None
        law = self.controller() if law is None else law
        surface = law.surface(
            np.asarray(q0, float), np.asarray(v0, float), np.asarray(reference, float)
        )
        e0 = np.asarray(q0, float) - np.asarray(reference, float)[0]
        e0 = np.where(self.robot.continuous, (e0 + math.pi) % (2 * math.pi) - math.pi, e0)
        return implicit_bounds(
            self.gains,
            self.robot.nv,
            inertia_scale=1.0 if self.m0 is None else self.m0,
            cap=self.velocity_cap,
            ranges=np.abs(e0),
            dt=self.dt,
            s_initial=np.abs(surface[0]),
            deltas=law.joint_delta,
        )

    def t_max_fields(self) -> dict[str, Any]:
        """T_max under the same keys in ``bound --json``, summary.json and certify's summary:
        ``T_max`` is the law that runs (its reaching and sliding parts beside it), ``paper``
        holds eqs 46-48 and their readings, bounds of the paper's law."""
        law = self.implicit
        return {
            "T_max": self.t_max,
            "T_r": law.T_r_sampled if law else self.settling.T_r,
            "T_s": law.T_s if law else self.settling.T_s,
            "T_max_of": "the implicit law as shipped (readings items 28, 37)"
            if law
            else "the paper's law, explicit (eqs 46-48)",
            "T_max_assumes": list(IMPLICIT_ASSUMPTIONS) if law else ["ideal sliding"],
            "T_max_meaning": T_MAX_MEANING,
            "paper": {**self.settling.to_dict(), "meaning": PAPER_MEANING},
        }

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
            discretization=self.discretization,
            dt=self.dt,
            velocity_cap=self.velocity_cap,
            tde=self.tde,
            effort=self.effort,
            measurement=self.measurement,
            step=self.step,
            tde_filter=self.tde_filter,
            slope_filter=self.slope_filter,
        )

    def law_values(self) -> dict[str, Any]:
        """The controller's constructor values as plain JSON (certify ships them to workers)."""
        return {
            "gains": self.gains.to_dict(),
            "sigma": self.sigma,
            "form": self.form,
            "m0": self.m0,
            "paper_literal": self.paper_literal,
            "discretization": self.discretization,
            "dt": self.dt,
            "velocity_cap": list(self.velocity_cap) if self.velocity_cap else None,
            "tde": self.tde,
            "effort": list(self.effort) if self.effort else None,
            "measurement": self.measurement.to_dict(),
            "step": self.step,
            "tde_filter": _plain_filter(self.tde_filter),
            "slope_filter": self.slope_filter,
        }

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
            "discretization": self.discretization,
            "velocity_cap": list(self.velocity_cap) if self.velocity_cap else None,
            "tde": self.tde,
            "effort": list(self.effort) if self.effort else None,
            "delay": self.measurement.delay,
            "measurement": self.measurement.to_dict(),
            "step": self.step,
            "tde_filter": _plain_filter(self.tde_filter),
            "slope_filter": self.slope_filter,
            "spectrum_Minv_Mn": list(self.spectrum),
            **self.t_max_fields(),
            "implicit": self.implicit.to_dict() if self.implicit else None,
            "sampled_loop": self.loop.to_dict() if self.loop else None,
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
    discretization: str = "implicit",
    velocity_cap: bool | Sequence[float] = True,
    tde: int = 1,
    effort: Sequence[float] | None = None,
    reference_speed: Sequence[float] | None = None,
    sigma: float | None = None,
    m0: float | None = None,
    measurement: MeasurementSetup | None = None,
    tde_filter: float | Sequence[float] | None = None,
    preferred_tde_filter: float = 0.0,
    step: float | None = None,
    actuator_lag: float = 0.0,
) -> Design:
    """Estimate the bounds SFSMC needs, pick its form, resolve the gains (module docstring).

    Args:
        robot: The robot (true plant for the bounds, nominal model for the law).
        gains: Table 1 gains; None entries are resolved (``"auto"``, ``"estimate"``).
        form: ``auto``, ``paper`` or ``inertia_shaped``.
        disturbance_bound: d_M of eq 1 [N m], for a0 (eq 29).
        samples, seed, refine, tolerance, budget: Joint-space sampling of the bounds
            (``[bounds]``; samples None converges,
            :func:`sfsmc.model.bounds.estimate_inertia_bounds`).
        paper_literal: Eqs 37 and 39 as printed. dt: Sampling period the auto gains are chosen for
        [s]. discretization: ``implicit`` (default) or ``explicit`` (the paper's sampled law).
        velocity_cap, tde, effort: The implicit law's (:mod:`sfsmc.control.controllers.sfsmc`): cap
        the
            surface's e-part at the URDF velocity limits (or at the given P_i [rad/s]), the
            time-delay estimate's order, the torque box [N m] its correction saturates into
            (None: none).
        reference_speed: max_t |qd_d,i(t)| [rad/s], which the cap leaves room for.
        sigma, m0: Pinned values of eq 28's sigma and eq 25's m0 (paper form) instead of the
            sampled ones (a replay of a law designed on another plant).
        measurement: What the law measures (``[sensing]``'s delay and velocity estimator,
            :class:`sfsmc.control.measurement.MeasurementSetup`; default the true state): the
            implicit law's predictions follow its chain (readings item 35), its sampled loop is
            analysed (:mod:`sfsmc.control.sampled_loop`), and an estimated velocity makes
            ``switching = "auto"`` tanh (:func:`_switching`).
        tde_filter, step: The estimate's low-pass time constant [s] (one or per joint) and the
            reaching step's largest share of S, pinned; None (default): the first settings
            whose sampled loop is accepted, from each joint's filter under the position noise
            (:func:`sfsmc.control.sampled_loop.noise_filters`, no shorter than
            ``preferred_tde_filter``) and the full step
            (:func:`sfsmc.control.sampled_loop.choose_loop`).
        preferred_tde_filter: The shortest filter the search starts from [s]
            (:func:`tde_filter_for`).
        actuator_lag: The time constant of a first-order actuator the plant has and the model
            does not (``[plant] actuator_lag``) [s]: part of the sampled-loop analysis.

    Raises:
        BoundsError: The implicit law's estimate would not contract (the eigenvalues of
            M^-1 M_n outside (0, 2), or (0, 4/3) for ``tde = 2``), or sigma >= 1.
        SensingError: No settings make the implicit law's sampled loop contract under
            ``measurement`` (the message names the nearest setup that would be accepted).
    """
    if form not in ("auto", *FORMS):
        raise GainError(f"controller.form = {form!r} is not one of auto, {', '.join(FORMS)}")
    if discretization not in DISCRETIZATIONS:
        raise GainError(
            f"controller.discretization = {discretization!r} is not one of "
            f"{', '.join(DISCRETIZATIONS)}"
        )
    implicit = discretization == "implicit"
    measurement = MeasurementSetup() if measurement is None else measurement
    if tde_filter is not None and np.ndim(tde_filter) and len(tde_filter) != robot.nv:
        raise GainError(
            f"controller.tde_filter has {len(tde_filter)} entries; {robot.name} has {robot.nv} "
            "joints"
        )
    delay, exact_velocity = measurement.delay, measurement.velocity == "exact"
    pinned_sigma, pinned_m0 = sigma, m0
    gains.check_joints(robot.nv)
    inertia = estimate_inertia_bounds(
        robot, samples=samples, seed=seed, refine=refine, tolerance=tolerance, budget=budget
    )
    model_error = estimate_model_error_bounds(robot, samples=inertia.samples, seed=seed)
    joint_inertia = np.array(model_error.joint_inertia_min_nominal)
    if implicit:  # stable for any gain size: Table 1's, uncapped (readings item 25)
        gains = replace(
            gains,
            k1=K_TABLE1 if gains.k1 is None else gains.k1,
            k2=K_TABLE1 if gains.k2 is None else gains.k2,
            rho_w=RHO_W_MAX if gains.rho_w is None else gains.rho_w,
        )
    else:
        gains = with_auto_reaching_gains(gains, joint_inertia, dt)
    if form == "auto":
        if implicit:
            form = "inertia_shaped"
            reason = (
                "auto: the inertia-shaped form for the implicit law (readings item 27): its "
                "time-delay estimate works on Lambda = M^-1 M_hat, close to I, where M0 = m0 I "
                f"spreads it over [{1 - inertia.sigma:.3g}, {1 + inertia.sigma:.3g}]"
            )
        elif inertia.amplification <= AUTO_AMPLIFICATION_LIMIT:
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
        reason = f"form = {form}, as asked"
    if form == "paper":
        sigma, l_factor = inertia.sigma, inertia.gamma1 + inertia.gamma2
        m0 = inertia.m0 if pinned_m0 is None else pinned_m0
        spectrum = (m0 / inertia.lambda_max, m0 / inertia.lambda_min)  # eqs 25-28
    else:
        sigma, l_factor = model_error.sigma, model_error.l
        if pinned_m0 is not None:
            raise GainError("m0 is the paper form's M0 = m0 I (eq 25); this law is inertia-shaped")
        m0 = None
        spectrum = (model_error.mu_min, model_error.mu_max)
    if pinned_sigma is not None:
        sigma = pinned_sigma
    if implicit and tde:
        _check_contraction(robot, form, spectrum, tde)
    if implicit and tde == 2 and delay > 0:
        raise GainError(
            f"tde = 2 with a measurement delay of {delay} samples: the extrapolated estimate "
            "does not contract behind a delay (readings item 27); use tde = 1"
        )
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
    switching = _switching(gains, form, implicit, exact_velocity)
    gains = replace(gains, a0=a0, a1=a1, rho_w=rho_w, switching=switching)
    if not implicit or velocity_cap is False:
        cap = None
    elif velocity_cap is True:
        cap = default_velocity_cap(robot, reference_speed)
    else:
        cap = tuple(float(x) for x in velocity_cap)
        if len(cap) != robot.nv:
            raise GainError(
                f"velocity_cap has {len(cap)} entries; {robot.name} has {robot.nv} joints"
            )
    bounds = loop = None
    if implicit:
        scale = 1.0 if m0 is None else m0
        eq44 = form == "paper" or tde == 0  # the kernel's W_MODE: eq 44's w, else the residual
        loop = _choose_loop(
            robot,
            gains,
            measurement,
            dt,
            spectrum,
            tde=tde,
            scale=scale,
            w=(a0 / (1.0 - sigma)) / scale if eq44 else None,
            preferred_filter=preferred_tde_filter,
            tde_filter=tde_filter,
            step=step,
            lag=actuator_lag,
            joint_inertia=model_error.joint_inertia_max_nominal,
            effort=np.full(robot.nv, np.inf) if effort is None else np.asarray(effort, float),
            # behind real measurements the estimate is older than a sample, and a disturbance
            # that moves leaves S off the surface by its slope times that age (readings item 38)
            slope=True,
        )
        bounds = implicit_bounds(
            gains,
            robot.nv,
            inertia_scale=scale,
            cap=cap,
            ranges=error_ranges(robot),
            dt=dt,
            s_initial=start_speeds(robot, cap, reference_speed),
            deltas=gains.delta * robot.joint_scale,
        )
    result = Design(
        form=form,
        reason=reason,
        sigma=sigma,
        m0=m0,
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
        discretization=discretization,
        velocity_cap=cap,
        tde=tde if implicit else 0,
        measurement=measurement.chain(dt) if implicit else MeasurementChain(),
        step=loop.step if loop else 1.0,
        tde_filter=loop.tde_filter if loop else (0.0,) * robot.nv,
        slope_filter=loop.slope_filter if loop else 0.0,
        loop=loop,
        effort=None if effort is None else tuple(float(x) for x in effort),
        spectrum=spectrum,
        implicit=bounds,
    )
    result.controller()  # refuse a bad design now (sigma >= 1, say), not when it first runs
    return result


#: The estimators the refusal's "nearest accepted" tries at the same delay, in this order.
ALTERNATIVES = ("observer", "difference", "differentiator", "exact")


def _choose_loop(
    robot: Robot,
    gains: SFSMCGains,
    setup: MeasurementSetup,
    dt: float,
    spectrum: tuple[float, float],
    *,
    tde: int,
    scale: float,
    w: float | None,
    preferred_filter: float,
    tde_filter: float | Sequence[float] | None,
    step: float | None,
    lag: float = 0.0,
    joint_inertia: Sequence[float] = (),
    effort: Sequence[float] = (),
    slope: bool = False,
) -> LoopChoice:
    """The sampled loop's settings (:func:`choose_loop`), or a one-line refusal naming the
    nearest measurement setup whose loop would be accepted."""
    n = robot.nv
    limit = np.asarray(robot.velocity_limit, dtype=float)
    s_high = np.where(np.isfinite(limit), 2.0 * limit, 10.0)  # S = e_dot + capped e-part
    rho_range = reaching_ratio_range(
        gains.vector("k1", n),
        gains.vector("k2", n),
        gains.nu1,
        gains.nu2,
        gains.vector("rho_w", n),
        gains.switching == "tanh",
        dt,
        s_high,
        w=w,
        scale=scale,
    )
    spectrum = (max(spectrum[0], 1e-9), spectrum[1])

    def slope_filter(candidate: MeasurementSetup) -> float:
        if not slope:
            return 0.0
        return slope_filter_for(candidate, dt, spectrum, rho_range, tde=tde, lag=lag)

    def preferred(candidate: MeasurementSetup) -> tuple[float, ...]:
        return noise_filters(
            candidate,
            dt,
            spectrum,
            rho_range,
            joint_inertia,
            effort,
            tde=tde,
            floor=preferred_filter,
            lag=lag,
        )

    def choice(candidate: MeasurementSetup) -> LoopChoice | None:
        return choose_loop(
            candidate,
            dt,
            spectrum,
            rho_range,
            tde=tde,
            preferred_filter=preferred(candidate),
            tde_filter=tde_filter,
            step=step,
            lag=lag,
            joints=n,
            slope_filter=slope_filter(candidate),
        )

    chosen = choice(setup)
    if chosen is not None:
        return chosen
    # the nearest setup that would be accepted: the pins released, a shorter delay, another
    # estimator at the same delay
    nearest = None
    if tde_filter is not None or step is not None:
        free = choose_loop(
            setup, dt, spectrum, rho_range, tde=tde, preferred_filter=preferred(setup), joints=n
        )
        if free is not None:
            nearest = (
                f"controller.step = {free.step:g}, tde_filter = {_toml_filter(free.tde_filter)} s"
            )
    alternatives = [replace(setup, delay=d) for d in range(setup.delay - 1, -1, -1)] + [
        replace(setup, velocity=v, filter_cutoff=None, differentiator_order=None)
        for v in ALTERNATIVES
        if v != setup.velocity
    ]
    if nearest is None:
        found = next((c for c in alternatives if choice(c) is not None), None)
        nearest = found.describe() if found is not None else "none within the settings tried"
    first = analyse(
        setup.chain(dt),
        setup.estimator(dt),
        law_model(
            tde, _largest(preferred(setup) if tde_filter is None else tde_filter), step or 1.0, dt
        ),
        spectrum,
        rho_range,
        dt,
        lag,
    )
    tried = (
        "with the controller's pinned step and tde_filter"
        if tde_filter is not None or step is not None
        else "with every estimate filter and reaching step tried"
    )
    raise SensingError(
        f"{robot.name}: sensing {setup.describe()}: the implicit law's sampled loop is unstable "
        f"for Lambda in [{spectrum[0]:.3g}, {spectrum[1]:.3g}] {tried} (spectral radius "
        f"{first.radius:.4f} as designed); nearest accepted: {nearest}"
    )


def _switching(gains: SFSMCGains, form: str, implicit: bool, exact_velocity: bool = True) -> str:
    """``switching = "auto"``: the set-valued sign for the implicit inertia-shaped law fed the
    true velocity, tanh (Remark 3) otherwise.

    The sign makes the implicit step deadbeat inside its band (S+ = 0 exactly), which needs the
    law's nominal inertia close to the true one (Lambda = M^-1 M_hat = 0.8 I for the default
    nominal model); with M0 = m0 I, Lambda = m0 M^-1 is far from I and the deadbeat corrections
    alternate (168 N m of chattering on the paper's arm, against 0.29 with tanh). A deadbeat
    step also needs the S it zeroes to be today's: an estimated velocity lags (a backward
    difference by half a sample), and the corrections alternate the same way (Panda's default
    case with ``velocity = "difference"``: IAE 3.1 rad, 98 % of the samples saturated, against
    5.5e-5 rad with tanh; readings item 32).
    """
    if gains.switching != "auto":
        return gains.switching
    deadbeat = implicit and form == "inertia_shaped" and exact_velocity
    return "unit" if deadbeat else "tanh"


def error_ranges(robot: Robot) -> np.ndarray:
    """The largest |e_i(0)| a start and a reference within the URDF limits allow [rad or m]: the
    whole range of a bounded joint (up to 4 pi for the UR arms' +-2 pi), pi for a continuous
    one, whose error the law wraps (readings item 37)."""
    return np.where(robot.continuous, math.pi, np.asarray(robot.upper) - np.asarray(robot.lower))


def start_speeds(
    robot: Robot, cap: Sequence[float] | None, reference_speed: Sequence[float] | None
) -> np.ndarray:
    """The largest |S_i(0)| a start within the URDF velocity limits allows [rad/s or m/s]:
    |e_dot| <= v_lim + max |qd_d|, plus the capped e-part P_i; inf where a joint has no limit
    or no cap (the reaching bound is then stated from |S(0)| = 100 rad/s)."""
    limit = np.asarray(robot.velocity_limit, dtype=float)
    speed = np.zeros(robot.nv) if reference_speed is None else np.abs(reference_speed)
    part = np.full(robot.nv, np.inf) if cap is None else np.asarray(cap, dtype=float)
    return limit + speed + part


#: The cap leaves this share of the velocity limit to the reference and the reaching transient.
CAP_SHARE = 0.8


def default_velocity_cap(
    robot: Robot, reference_speed: Sequence[float] | None
) -> tuple[float, ...]:
    """P_i = max(0.8 v_lim,i - max |qd_d,i|, 0.1 v_lim,i) [rad/s]; inf where no limit is given.

    On S = 0 the joint is then asked for at most |qd_d,i| + P_i <= 0.8 of its URDF velocity
    limit: a feasible speed with headroom for the reaching transient (readings item 26).
    """
    limit = np.asarray(robot.velocity_limit, dtype=float)
    speed = np.zeros(robot.nv) if reference_speed is None else np.abs(reference_speed)
    cap = np.maximum(CAP_SHARE * limit - speed, 0.1 * limit)
    return tuple(float(x) for x in np.where(np.isfinite(limit), cap, np.inf))


def _check_contraction(robot: Robot, form: str, spectrum: tuple[float, float], tde: int) -> None:
    """Refuse an implicit law whose time-delay estimate would not contract (readings item 27).

    The estimate's error follows z+ = (I - Lambda)(z - delta), Lambda = M^-1 M_n: it
    contracts while Lambda's eigenvalues lie in (0, 2) (first order) or (0, 4/3) (second).
    """
    top = 2.0 if tde == 1 else 4.0 / 3.0
    low, high = spectrum
    if not (low > 0 and high < top):
        nominal = "M0 = m0 I (eq 25)" if form == "paper" else "M_hat, the nominal model"
        raise BoundsError(
            f"{robot.name}: the eigenvalues of M^-1 M_n lie in [{low:.4g}, {high:.4g}], M_n = "
            f"{nominal}: the implicit law's time-delay estimate (tde = {tde}) contracts only "
            f"within (0, {top:.4g}); use a closer nominal model"
            + (", tde = 1" if tde == 2 else "")
            + " or the explicit law"
        )


#: The velocity cap leaves room for the reference's speed over at least this span [s] (the
#: default run), so that a law does not change with the length of the run it is used for:
#: ``bound``, ``track --duration 0.1`` and ``certify --duration 6`` design the same law.
SPEED_HORIZON = 10.0


def reference_peak_speed(reference, horizon: float, dt: float) -> np.ndarray:
    """max |qd_d,i(t)| over the samples of [0, horizon] [rad/s], evaluated in bounded chunks."""
    samples = round(horizon / dt) + 1
    peak = np.zeros(reference.n)
    for first in range(0, samples, 100_000):
        t = np.arange(first, min(first + 100_000, samples)) * dt
        peak = np.maximum(peak, np.abs(np.asarray(reference.evaluate(t)[1])).max(axis=0))
    return peak


def _largest(filters: float | Sequence[float]) -> float:
    return float(np.max(filters))


def _plain_filter(filters: float | Sequence[float]) -> float | list[float]:
    """A filter for JSON: one number when every joint has it, else the list."""
    values = np.atleast_1d(np.asarray(filters, dtype=float))
    return float(values[0]) if np.all(values == values[0]) else [float(v) for v in values]


def _toml_filter(filters: Sequence[float]) -> str:
    value = _plain_filter(filters)
    if isinstance(value, float):
        return f"{value:g}"
    return "[" + ", ".join(f"{v:g}" for v in value) + "]"


def tde_filter_for(chosen: float | None, sensing) -> float:
    """``[controller] tde_filter``, or by default the shortest filter the design may choose:
    the time constant 1/(2 pi f_c) of a ``filtered`` velocity, else 0 [s]. Under noisy or
    quantized positions the design lengthens it per joint from a torque-noise budget
    (:func:`sfsmc.control.sampled_loop.noise_filters`; readings item 35).

    An estimate faster than the velocity it is built from reads the filter's lag as
    uncertainty and feeds it back: Panda's default case with ``velocity = "filtered"`` at
    50 Hz, clean, saturates 99 % of its samples (IAE 3.4 rad) unfiltered, and tracks to
    IAE 4.4e-4 rad with 3.2 ms (readings item 32).
    """
    if chosen is not None:
        return chosen
    return 1.0 / (2.0 * math.pi * sensing.filter_cutoff) if sensing.velocity == "filtered" else 0.0


def sfsmc_from_spec(spec: Mapping[str, Any], context: DesignContext) -> SFSMC:
    """SFSMC designed by :func:`design` for the context's plant, from a comparison's gains table:
    ``form``, ``paper_literal`` and ``discretization`` sit beside the Table 1 gains."""
    gains = check_gains(SFSMC, spec)
    form, literal = gains.pop("form"), gains.pop("paper_literal")
    discretization = gains.pop("discretization")
    options = ("form", "paper_literal", "discretization")
    table = {k: v for k, v in spec.items() if k not in options}
    return design(
        context.plant,
        SFSMCGains.from_mapping(table, where="sfsmc gains"),
        form=form,
        discretization=discretization,
        disturbance_bound=context.disturbance_bound,
        samples=context.samples,
        seed=context.seed,
        refine=context.refine,
        tolerance=context.tolerance,
        budget=context.budget,
        paper_literal=literal,
        dt=context.dt,
        measurement=context.measurement,
    ).controller()
