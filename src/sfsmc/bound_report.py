"""``sfsmc bound``: every constant of the SFSMC design for one robot, in one report.

:func:`bound` loads the robot (or takes a loaded one), samples its inertia and uncertainty
bounds and evaluates the fixed-time bounds for the given gains; :class:`BoundReport` holds the
result, prints as the CLI's table and serialises to the CLI's ``--json`` object.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import (
    DEFAULT_SAMPLES,
    InertiaBounds,
    UncertaintyBounds,
    estimate_inertia_bounds,
    estimate_uncertainty_bounds,
)
from .disturbances import Disturbance, default_disturbance, disturbance_from_spec
from .fixed_time import T_MAX_MEANING, SettlingBounds, settling_bounds
from .gains import SFSMCGains
from .robot import Robot, load_robot
from .scenario import Scenario

#: Above this 1/(1 - sigma) the paper's constant-M0 law is impractical (NOTES item 14).
LARGE_AMPLIFICATION = 10.0

#: Sampling period [s] that ``k1 = k2 = "auto"`` gains are capped for in ``bound`` (track's).
AUTO_GAINS_DT = 1e-3


@dataclass(frozen=True)
class BoundReport:
    """Inertia, uncertainty and fixed-time bounds of one robot for one set of gains."""

    robot: Robot
    gains: SFSMCGains
    gains_source: str
    disturbance: str
    inertia: InertiaBounds
    uncertainty: UncertaintyBounds
    settling: SettlingBounds

    @property
    def warnings(self) -> list[str]:
        """What the user must be told about these numbers."""
        out = []
        amp = self.inertia.amplification
        if amp > LARGE_AMPLIFICATION:
            out.append(
                f"sigma = {self.inertia.sigma:.4f}: the switching gain of eq 44 is amplified "
                f"{amp:.0f}x by 1/(1 - sigma); with the paper's constant M0 this arm needs "
                "torques far above its effort limits (NOTES item 14): use the inertia-shaped "
                'form (controller.form = "inertia_shaped")'
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` object (keys documented in the README)."""
        ib, ub, sb = self.inertia, self.uncertainty, self.settling
        return {
            "robot": self.robot.name,
            "urdf": str(self.robot.source.urdf),
            "nv": self.robot.nv,
            "joints": list(self.robot.joint_names),
            "locked_joints": list(self.robot.locked_joints),
            "gravity": self.robot.gravity.tolist(),
            "uncertainty": self.robot.uncertainty.to_dict(),
            "disturbance": self.disturbance,
            "lambda_min": ib.lambda_min,
            "lambda_max": ib.lambda_max,
            "gamma1": ib.gamma1,
            "gamma2": ib.gamma2,
            "m0": ib.m0,
            "sigma": ib.sigma,
            "amplification": ib.amplification,
            "refinement": {"lambda_min": ib.refinement[0], "lambda_max": ib.refinement[1]},
            "G_M": ub.G_M,
            "G_m": ub.G_m,
            "C_M": ub.C_M,
            "C_m": ub.C_m,
            "d_M": ub.d_M,
            "a0": ub.a0,
            "a1": ub.a1,
            "gains": self.gains.to_dict(),
            "gains_source": self.gains_source,
            "T_r": sb.T_r,
            "T_s": sb.T_s,
            "T_max": sb.T_max,
            "T_r_rigorous": sb.T_r_rigorous,
            "T_max_rigorous": sb.T_max_rigorous,
            "T_s_lemma1": sb.T_s_lemma1,
            "T_r_tight": sb.T_r_tight,
            "T_s_tight": sb.T_s_tight,
            "T_max_tight": sb.T_max_tight,
            "l": sb.l,
            "T_max_meaning": T_MAX_MEANING,
            "samples": ib.samples,
            "seed": ib.seed,
            "warnings": self.warnings,
        }

    def __str__(self) -> str:
        r, ib, ub, sb, g = self.robot, self.inertia, self.uncertainty, self.settling, self.gains
        locked = ", ".join(r.locked_joints) or "none"
        gains_a0 = "estimated" if g.a0 is None else f"{g.a0:g}"
        gains_a1 = "estimated" if g.a1 is None else f"{g.a1:g}"
        lines = [
            f"robot        {r.name}  ({r.source.description or r.source.urdf})",
            f"joints       nv = {r.nv}: {', '.join(r.joint_names)}  (locked: {locked})",
            f"gravity      {r.gravity.tolist()} m/s^2",
            f"uncertainty  {r.uncertainty.describe()}",
            f"disturbance  {self.disturbance}, d_M = {ub.d_M:.4g} N m",
            f"sampling     {ib.samples} Sobol points, seed {ib.seed}; local refinement moved "
            f"lambda_min by {ib.refinement[0]:.2%}, lambda_max by {ib.refinement[1]:.2%}",
            "",
            "Inertia bounds (eqs 25-28)",
            f"  eig M(q) in             [{ib.lambda_min:.6g}, {ib.lambda_max:.6g}] kg m^2",
            f"  gamma1 = 1/max eig M    {ib.gamma1:.6g}   (eq 26)",
            f"  gamma2 = 1/min eig M    {ib.gamma2:.6g}   (eq 26)",
            f"  M0 = m0 I, m0           {ib.m0:.6g} kg m^2   (eq 25)",
            f"  sigma                   {ib.sigma:.6g}   (eq 28)",
            f"  1/(1 - sigma)           {ib.amplification:.4g}   (switching-gain factor, eq 44)",
            "Uncertainty bounds (eq 29, NOTES item 9; sampled, true vs nominal model)",
            f"  G_M, G_m                {ub.G_M:.4g}, {ub.G_m:.4g} N m   (eqs 2, 4)",
            f"  C_M, C_m                {ub.C_M:.4g}, {ub.C_m:.4g}   (eqs 2, 4)",
            f"  a0 estimated            {ub.a0:.4g} N m   (gains use {gains_a0})",
            f"  a1 estimated            {ub.a1:.4g}   (gains use {gains_a1})",
            f"Fixed-time bound (eqs 46-48), gains: {self.gains_source}",
            "                          paper (eqs 47-48)  rigorous (NOTES 4)  tight (NOTES 15)",
            f"  T_r  reaching           {sb.T_r:10.4f} s       {sb.T_r_rigorous:10.4f} s"
            f"        {sb.T_r_tight:10.4f} s",
            f"  T_s  sliding            {sb.T_s:10.4f} s       {sb.T_s:10.4f} s"
            f"        {sb.T_s_tight:10.4f} s",
            f"  T_max                   {sb.T_max:10.4f} s       {sb.T_max_rigorous:10.4f} s"
            f"        {sb.T_max_tight:10.4f} s",
            f"  (rigorous and tight use ||S||^2 = l V with l = gamma1 + gamma2 = {sb.l:.4g})",
            "",
            T_MAX_MEANING,
        ]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def resolve_disturbance(scenario: Scenario | None, n: int) -> Disturbance:
    """The scenario's disturbance, or the default (eq 72 generalised to n joints)."""
    spec = scenario.disturbance if scenario is not None else {}
    if not spec:
        return default_disturbance(n)
    return disturbance_from_spec(spec, n, scenario.seed)


def bound(
    robot: str | Path | Robot | None = None,
    *,
    scenario: Scenario | None = None,
    gains: SFSMCGains | None = None,
    gains_source: str | None = None,
    samples: int | None = None,
    seed: int | None = None,
) -> BoundReport:
    """Compute every bound of the SFSMC design for a robot (the ``sfsmc bound`` command).

    Args:
        robot: A robot name or path, or a loaded :class:`Robot`; default the scenario's.
        scenario: Sets the robot, gravity, uncertainty, disturbance bound d_M and gains.
        gains: Gains to evaluate (overrides the scenario's); default Table 1.
        samples, seed: Joint-space sampling (default: the scenario's ``[bounds]``, else
            4096 points, seed 0).

    Example:
        >>> report = bound("paper_2dof")                       # doctest: +SKIP
        >>> round(report.settling.T_max, 2)                     # doctest: +SKIP
        4.21
    """
    if robot is None and scenario is None:
        raise TypeError("bound() needs a robot or a scenario")
    if isinstance(robot, Robot):
        loaded = robot
    elif robot is not None:
        loaded = load_robot(robot)
    else:
        loaded = scenario.load_robot()
    settings = scenario.bounds if scenario is not None else {}
    samples = samples if samples is not None else int(settings.get("samples", DEFAULT_SAMPLES))
    seed = seed if seed is not None else int(settings.get("seed", scenario.seed if scenario else 0))
    if gains is None:
        gains = scenario.gains if scenario is not None else SFSMCGains()
        gains_source = gains_source or (
            f"scenario {scenario.name}" if scenario is not None else "paper Table 1 (SFSMC)"
        )
    if gains.k1 is None or gains.k2 is None:  # "auto": capped for a 1 ms loop, as track does
        from .bounds import estimate_model_error_bounds
        from .controllers.sfsmc import with_auto_reaching_gains

        model_error = estimate_model_error_bounds(loaded, samples=samples, seed=seed)
        joint_inertia = np.array(model_error.joint_inertia_min_nominal)
        gains = with_auto_reaching_gains(gains, joint_inertia, AUTO_GAINS_DT)
        gains_source = f"{gains_source or 'given'}; k1, k2 auto for dt = 1 ms"
    gains.check_joints(loaded.nv)
    disturbance = resolve_disturbance(scenario, loaded.nv)
    inertia = estimate_inertia_bounds(loaded, samples=samples, seed=seed)
    uncertainty = estimate_uncertainty_bounds(
        loaded, inertia.sigma, disturbance.bound, samples=samples, seed=seed
    )
    settling = settling_bounds(gains, loaded.nv, inertia.gamma1 + inertia.gamma2)
    return BoundReport(
        robot=loaded,
        gains=gains,
        gains_source=gains_source or "given",
        disturbance=(
            f"eq 72 generalised to {loaded.nv} joints (default)"
            if scenario is None or not scenario.disturbance
            else repr(disturbance)
        ),
        inertia=inertia,
        uncertainty=uncertainty,
        settling=settling,
    )
