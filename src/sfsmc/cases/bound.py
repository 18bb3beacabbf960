"""``sfsmc bound``: every constant of the SFSMC design for one robot, in one report.

:func:`bound` builds the plan (:func:`sfsmc.cases.plan.build_plan`) and designs SFSMC for each of
its cases with :func:`sfsmc.control.design.design`, the very design ``sfsmc track`` runs, so the two
agree on form, gains, sigma and T_max. :class:`BoundReport` prints as the CLI's table and serialises
to the CLI's ``--json`` object.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..control.design import AUTO_AMPLIFICATION_LIMIT, Design
from ..control.fixed_time import (
    IMPLICIT_ASSUMPTIONS,
    PAPER_MEANING,
    T_MAX_MEANING,
    settling_bounds,
)
from ..control.gains import SFSMCGains
from ..control.measurement import DEFAULT_OBSERVER_RATE
from ..control.sampled_loop import GAIN_MARGIN, SEARCH, format_filters
from ..model.robot import Robot
from .case import design_case
from .plan import Plan, RobotOptions, build_plan, with_switch_time
from .scenario import Scenario

#: Above this 1/(1 - sigma) the paper's constant-M0 law is impractical (readings item 14).
LARGE_AMPLIFICATION = AUTO_AMPLIFICATION_LIMIT


@dataclass(frozen=True)
class BoundReport:
    """Inertia, uncertainty and fixed-time bounds of one robot: the design of each case."""

    plan: Plan
    designs: tuple[Design, ...]
    gains_source: str
    certified: Any = None  # CertifiedInertiaBounds, with --certify-bounds
    certified_model_error: Any = None  # CertifiedModelErrorBounds

    @property
    def robot(self) -> Robot:
        return self.plan.robot

    @property
    def design(self) -> Design:
        """The first case's design (the only one but for scenarios with variants)."""
        return self.designs[0]

    @property
    def inertia(self):
        return self.design.inertia

    @property
    def uncertainty(self):
        return self.design.uncertainty

    @property
    def settling(self):
        return self.design.settling

    @property
    def warnings(self) -> list[str]:
        """What the user must be told about these numbers."""
        out = []
        inertia = self.inertia
        if inertia.rounds > 1 and not inertia.converged:
            out.append(
                f"the inertia extremes did not converge within the {self.plan.sampling.budget:g} "
                f"s budget (last change {max(inertia.last_change):.2g}): gamma1, gamma2, sigma "
                "and T_max may be off by about as much"
            )
        design = self.design
        if design.form == "paper" and inertia.amplification > LARGE_AMPLIFICATION:
            out.append(  # only when the paper's constant-M0 form is the one designed
                f"sigma = {inertia.sigma:.4f}: the switching gain of eq 44 is amplified "
                f"{inertia.amplification:.0f}x by 1/(1 - sigma); with the paper's constant M0 "
                "this arm needs torques far above its effort limits: use the inertia-shaped "
                'form (controller.form = "inertia_shaped", readings item 14)'
            )
        if design.form == "inertia_shaped" and design.amplification > LARGE_AMPLIFICATION:
            out.append(  # the designed form's own sigma
                f"sigma = {design.sigma:.4f} of the inertia-shaped form: eq 44's switching gain "
                f"is amplified {design.amplification:.0f}x by 1/(1 - sigma); the nominal model "
                "is far from the plant (a closer [uncertainty] makes it smaller)"
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` object (keys documented in the README)."""
        d, ib, ub = self.design, self.inertia, self.uncertainty
        robot = self.robot
        out = {
            "robot": robot.name,
            "urdf": str(robot.source.urdf),
            "nv": robot.nv,
            "joints": list(robot.joint_names),
            "locked_joints": list(robot.locked_joints),
            "gravity": robot.gravity.tolist(),
            "uncertainty": robot.uncertainty.to_dict(),
            "disturbance": self.disturbance_text,
            "form": d.form,
            "form_reason": d.reason,
            "sigma": d.sigma,
            "amplification": d.amplification,
            "lambda_min": ib.lambda_min,
            "lambda_max": ib.lambda_max,
            "gamma1": ib.gamma1,
            "gamma2": ib.gamma2,
            "m0": ib.m0,
            "sigma_paper_form": ib.sigma,
            "amplification_paper_form": ib.amplification,
            "sigma_inertia_shaped_form": d.model_error.sigma,
            "refinement": {"lambda_min": ib.refinement[0], "lambda_max": ib.refinement[1]},
            "G_M": ub.G_M,
            "G_m": ub.G_m,
            "C_M": ub.C_M,
            "C_m": ub.C_m,
            "d_M": ub.d_M,
            "a0": ub.a0,
            "a1": ub.a1,
            "gains": d.gains.to_dict(),
            "gains_source": self.gains_source,
            "discretization": d.discretization,
            **d.t_max_fields(),
            "implicit": d.implicit.to_dict() if d.implicit else None,
            "spectrum_Minv_Mn": list(d.spectrum),
            "samples": ib.samples,
            "seed": ib.seed,
            "sampling": {
                "points": ib.samples,
                "starts": ib.starts,
                "rounds": ib.rounds,
                "last_change": list(ib.last_change),
                "converged": ib.converged,
                "tolerance": self.plan.sampling.tolerance,
                "seconds": ib.seconds,
            },
            "warnings": self.warnings,
        }
        if self.certified is not None:
            out.update(self._certified_fields())
        if len(self.designs) > 1:
            out["cases"] = {
                case.label: design.to_dict()
                for case, design in zip(self.plan.cases, self.designs, strict=True)
            }
        return out

    def _t_max_lines(self) -> list[str]:
        """The headline T_max (the law that runs), then the paper's law's readings."""
        d, sb = self.design, self.settling
        l_rule = (
            "l = gamma1 + gamma2"
            if d.form == "paper"
            else "l = 2 / max lambda_max(M_hat), readings item 14"
        )
        lines = []
        if d.implicit is not None:
            b = d.implicit
            cap = "with the velocity cap" if b.capped else "no cap"
            traverse = max(b.e_initial)
            lines += [
                f"T_max of the law that runs: {b.T_max:.4f} s  (the implicit law as shipped, "
                f"readings items 28, 37; {cap})",
                f"  T_r  reaching               {b.T_r_sampled:10.4f} s   ({b.reaching_samples} "
                f"samples from the largest |S(0)| the velocity limits allow; the flow's "
                f"{b.T_r:.4f} s)",
                f"  T_s  sliding                {b.T_s:10.4f} s   (from the farthest start the "
                f"limits allow: |e(0)| up to {traverse:.4g})",
            ]
            lines += [f"  {line}" for line in self._dominant_lines()]
            lines.append(
                "  assumes: " + "; ".join(IMPLICIT_ASSUMPTIONS) + " (each run checks them)"
            )
            lines += [
                "",
                f"The paper's law (eqs 46-48; {PAPER_MEANING}), gains: {self.gains_source}",
            ]
        else:
            lines += [
                f"T_max of the law that runs: {sb.T_max:.4f} s  (the paper's law, explicit: eqs "
                f"46-48), gains: {self.gains_source}",
            ]
        lines += [
            "                          paper (eqs 47-48)  rigorous (readings 4)  "
            "tight (readings 15)",
            f"  T_r  reaching           {sb.T_r:10.4f} s       {sb.T_r_rigorous:10.4f} s"
            f"           {sb.T_r_tight:10.4f} s",
            f"  T_s  sliding            {sb.T_s:10.4f} s       {sb.T_s:10.4f} s"
            f"           {sb.T_s_tight:10.4f} s",
            f"  T_max                   {sb.T_max:10.4f} s       {sb.T_max_rigorous:10.4f} s"
            f"           {sb.T_max_tight:10.4f} s",
            f"  (rigorous and tight use ||S||^2 = l V with {l_rule} = {sb.l:.4g})",
        ]
        return lines

    def _dominant_lines(self) -> list[str]:
        """Where T_max is longer than 10 s, the term that makes it so."""
        b, robot = self.design.implicit, self.robot
        if b.T_max <= 10.0:
            return []
        cap = np.asarray(self.design.velocity_cap or [math.inf] * robot.nv, dtype=float)
        span = np.asarray(b.e_initial)
        crossing = np.where(np.isfinite(cap), span / cap, 0.0)
        j = int(np.argmax(crossing))
        units = robot.units
        return [
            f"(longer than 10 s: joint '{robot.joint_names[j]}' crosses {span[j]:.4g} "
            f"{units.position(j)} at its velocity cap {cap[j]:.3g} {units.velocity(j)}, "
            f"{crossing[j]:.3g} s; its URDF velocity limit is {robot.velocity_limit[j]:.3g})"
        ]

    def _certified_fields(self) -> dict[str, Any]:
        """The certified enclosures (issue 13) and the conservative constants they give."""
        c, m, d = self.certified, self.certified_model_error, self.design
        if d.form == "paper":
            l_certified = c.l_certified
            sigma_certified = c.sigma_certified
        else:
            l_certified = m.l_certified
            sigma_certified = m.sigma_certified
        settling = (
            settling_bounds(d.gains, self.robot.nv, l_certified)
            if math.isfinite(l_certified) and l_certified > 0
            else None
        )
        return {
            "lambda_min_enclosure": list(c.lambda_min_enclosure),
            "lambda_max_enclosure": list(c.lambda_max_enclosure),
            "gamma1_certified": c.gamma1_certified,
            "gamma2_certified": c.gamma2_certified,
            "sigma_certified": sigma_certified,
            "sigma_paper_form_certified": c.sigma_certified,
            "sigma_inertia_shaped_form_enclosure": list(m.sigma_enclosure),
            "eig_Minv_Mhat_enclosure": [m.mu_min_enclosure[0], m.mu_max_enclosure[1]],
            "T_max_certified": settling.T_max_rigorous if settling else None,
            "T_max_tight_certified": settling.T_max_tight if settling else None,
            "certified": {"inertia": c.to_dict(), "model_error": m.to_dict()},
        }

    def _certified_lines(self) -> list[str]:
        """The certified block of the printout (``--certify-bounds``)."""
        c = self.certified
        f = self._certified_fields()

        def value(x):
            return "not certified (lower end <= 0)" if x is None or math.isinf(x) else f"{x:.6g}"

        state = "" if c.converged else f" (budget {c.budget:g} s reached: width {c.width:.3g})"
        return [
            f"Certified enclosures (branch and bound over the whole joint box, {c.seconds:.1f} s, "
            f"{c.boxes} boxes{state})",
            f"  min lambda_min(M) in    {_interval(c.lambda_min_enclosure)} kg m^2",
            f"  max lambda_max(M) in    {_interval(c.lambda_max_enclosure)} kg m^2",
            f"  gamma1, gamma2          {value(c.gamma1_certified)}, {value(c.gamma2_certified)}",
            f"  sigma                   {value(f['sigma_certified'])}   (the design's form)",
            f"  eig(M^-1 M_hat) in      {_interval(f['eig_Minv_Mhat_enclosure'])}",
            f"  T_max certified         {value(f['T_max_certified'])} s (rigorous), "
            f"{value(f['T_max_tight_certified'])} s (tight)",
        ]

    @property
    def disturbance_text(self) -> str:
        spec = self.plan.resolved.get("disturbance", {})
        if spec.get("kind") == "default":
            return f"eq 72 generalised to {self.robot.nv} joints (default)"
        return repr(self.plan.disturbance)

    def __str__(self) -> str:
        r, d, ib, ub = self.robot, self.design, self.inertia, self.uncertainty
        g = d.gains
        locked = ", ".join(r.locked_joints) or "none"
        lines = [
            f"robot        {r.name}  ({r.source.description or r.source.urdf})",
            f"joints       nv = {r.nv}: {', '.join(r.joint_names)}  (locked: {locked})",
            f"gravity      {r.gravity.tolist()} m/s^2",
            f"uncertainty  {r.uncertainty.describe()}",
            f"disturbance  {self.disturbance_text}, d_M = {ub.d_M:.4g} N m",
            f"sampling     {_sampling_text(ib, self.plan.sampling.tolerance)}",
            "",
            "Inertia bounds (eqs 25-28)",
            f"  eig M(q) in             [{ib.lambda_min:.6g}, {ib.lambda_max:.6g}] kg m^2",
            f"  gamma1 = 1/max eig M    {ib.gamma1:.6g}   (eq 26)",
            f"  gamma2 = 1/min eig M    {ib.gamma2:.6g}   (eq 26)",
            f"  M0 = m0 I, m0           {ib.m0:.6g} kg m^2   (eq 25)",
            f"  sigma                   {ib.sigma:.6g}   (eq 28)",
            f"  1/(1 - sigma)           {ib.amplification:.4g}   {_paper_factor_note(d, ib)}",
            "Inertia-shaped form (readings item 14; sampled, nominal vs true model)",
            f"  sigma = max ||I - M_hat M^-1||   {d.model_error.sigma:.6g}",
            "",
            f"Design: form {d.form} ({d.reason}); {d.discretization} law",
            f"  sigma used              {d.sigma:.6g}",
            *(
                [
                    f"  eig(M^-1 M_n) in        [{d.spectrum[0]:.4g}, {d.spectrum[1]:.4g}]   "
                    "(the implicit law's estimate contracts within (0, 2); readings item 27)"
                ]
                if d.discretization == "implicit"
                else []
            ),
            "Uncertainty bounds (eq 29, readings item 9; sampled, true vs nominal model)",
            f"  G_M, G_m                {ub.G_M:.4g}, {ub.G_m:.4g} N m   (eqs 2, 4)",
            f"  C_M, C_m                {ub.C_M:.4g}, {ub.C_m:.4g}   (eqs 2, 4)",
            f"  a0 estimated            {ub.a0:.4g} N m   (gains use {g.a0:.4g}, {d.a0_source})",
            f"  a1 estimated            {ub.a1:.4g}   (gains use {g.a1:.4g})",
            f"  K1, K2                  {_gain_text(g.k1)}, {_gain_text(g.k2)} "
            + (
                "(F as an acceleration, eq 41; readings item 25)"
                if d.discretization == "implicit"
                else "N m   (eq 41)"
            ),
            *(_loop_lines(d) if d.loop is not None else []),
            *_observer_lines(self.plan.sensing),
            *_differentiator_lines(self.plan.sensing),
            "",
            *self._t_max_lines(),
        ]
        if self.certified is not None:
            lines += self._certified_lines()
        for case, other in zip(self.plan.cases[1:], self.designs[1:], strict=True):
            s = other.settling
            lines.append(
                f"  [{case.label}] T_max = {other.t_max:.4f} s (the law that runs); the paper's "
                f"law: {s.T_max:.4f} s (eqs 47-48), {s.T_max_rigorous:.4f} s (rigorous), "
                f"{s.T_max_tight:.4f} s (tight); T_s = {s.T_s:.4f} s"
            )
        lines += ["", T_MAX_MEANING]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def _loop_lines(design: Design) -> list[str]:
    """The sampled-loop analysis of the implicit law (readings item 35)."""
    choice, chain = design.loop, design.measurement
    a = choice.analysis
    low, high = a.lambda_stable
    lo, hi = a.lambda_range
    low_text = f"<= {low:.3g}" if low <= lo / SEARCH * (1 + 1e-9) else f"{low:.3g}"
    high_text = f">= {high:.3g}" if high >= hi * SEARCH * (1 - 1e-9) else f"{high:.3g}"
    margin = "inf" if a.margin == float("inf") else f"{a.margin:.3g}"
    return [
        f"Sampled loop under the measurements (readings item 35): velocity {chain.estimator}, "
        f"delay {chain.delay} (the law's chain lags {chain.lag:.3g} samples)",
        f"  spectral radius         {a.radius:.4f}   (worst over eig Lambda in "
        f"[{a.lambda_range[0]:.4g}, {a.lambda_range[1]:.4g}] and the reaching step's rho in "
        f"[{a.rho_range[0]:.3f}, {a.rho_range[1]:.3f}])",
        f"  stable for Lambda in    [{low_text}, {high_text}]: margin {margin} "
        f"(required {GAIN_MARGIN:g})",
        f"  chosen                  tde_filter {format_filters(choice.tde_filter)}, reaching step "
        f"{choice.step:g} ({choice.reason})",
    ] + (
        [
            f"  extrapolated            the estimate over its age ({chain.age:.3g} samples) by "
            f"its slope, low-passed {choice.slope_filter * 1e3:g} ms; S of now by "
            f"{_slopes(chain, design)} slopes (readings item 38)"
        ]
        if choice.slope_filter
        else []
    )


def _slopes(chain, design: Design) -> str:
    """The predictor's weight of the slope: one number, or one per joint."""
    if not isinstance(chain.ramp_bias, tuple):
        return f"{chain.slope_predictor:.3g}"
    weights = chain.slope_predictors(len(chain.ramp_bias))
    return "[" + ", ".join(f"{w:.3g}" for w in weights) + "]"


def _observer_lines(sensing) -> list[str]:
    """The observer's rates, when it runs (its gains follow from them)."""
    if sensing.velocity != "observer":
        return []
    rate = sensing.observer_rate
    if isinstance(rate, tuple) and len(set(rate)) > 1:
        text = f"[{', '.join(f'{r:.3g}' for r in rate)}] rad/s^3 per joint"
    else:
        value = rate[0] if isinstance(rate, tuple) else rate
        value = DEFAULT_OBSERVER_RATE if value in (None, "auto") else value
        text = f"{value:.3g} rad/s^3 on every joint"
    lines = [
        f"  observer rate           {text}   (how fast the acceleration its model misses may "
        f'change; default "auto": each joint\'s max({DEFAULT_OBSERVER_RATE:g}, the '
        "disturbance's rate through its inertia))"
    ]
    tone, drift = sensing.observer_resonance, sensing.observer_resonance_rate
    if isinstance(tone, float):
        drifts = ", ".join(f"{d:.3g}" for d in np.atleast_1d(np.asarray(drift, dtype=float)))
        lines.append(
            f"  observer resonance      {tone:.4g} Hz, drift [{drifts}] rad/s^3 per joint   (an "
            'internal model of the disturbance\'s tone; default "auto": its dominant one, on '
            "the joints whose default rate would not follow it)"
        )
    return lines


def _differentiator_lines(sensing) -> list[str]:
    """Levant's differentiator's gain L per joint, and its tracking gain after the switch."""
    if sensing.velocity != "differentiator" or sensing.differentiator_gain == "auto":
        return []
    order = sensing.differentiator_order

    def text(gain) -> str:
        values = np.atleast_1d(np.asarray(gain, dtype=float))
        return "[" + ", ".join(f"{g:.3g}" for g in values) + f"] rad/s^{order + 1}"

    line = f"  differentiator gain L   {text(sensing.differentiator_gain)}"
    if sensing.differentiator_tracking_gain is None:
        return [line + "   (one gain throughout)"]
    return [
        line + f"   until t = {sensing.differentiator_switch_time:.3g} s (the reaching bound "
        "T_r: the reaching law's acceleration at the start)",
        f"  then (tracking)         {text(sensing.differentiator_tracking_gain)}   (the "
        "reaching law's at |S| = 1 rad/s; readings item 35)",
    ]


def _paper_factor_note(design: Design, inertia) -> str:
    """What the paper form's 1/(1 - sigma) means for the design that was made."""
    if design.form == "paper":
        return "(switching-gain factor, eq 44)"
    if inertia.amplification > LARGE_AMPLIFICATION:
        return (
            f"(eq 44's gain would be amplified {inertia.amplification:.0f}x in the paper's form; "
            "the design is inertia-shaped, its sigma below)"
        )
    return "(eq 44's factor in the paper's form; the design is inertia-shaped)"


def _interval(pair) -> str:
    return f"[{pair[0]:.6g}, {pair[1]:.6g}]"


def _sampling_text(ib, tolerance: float) -> str:
    """How the inertia extremes were found, and whether they converged."""
    text = (
        f"{ib.samples} Sobol points and their corner projections, seed {ib.seed}, "
        f"{ib.starts} refinements from each end; "
        f"refinement moved lambda_min by {ib.refinement[0]:.2%}, lambda_max by "
        f"{ib.refinement[1]:.2%}"
    )
    if ib.rounds == 1:
        return text + " (one round: not checked for convergence)"
    state = "converged" if ib.converged else f"NOT converged to {tolerance:.2g}"
    return (
        f"{text}; {ib.rounds} rounds, last change {max(ib.last_change):.2g} ({state}), "
        f"{ib.seconds:.2f} s"
    )


def _gain_text(value: float | tuple[float, ...]) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(f"{x:.3g}" for x in value) + "]"
    return f"{value:g}"


def bound(
    robot: str | Path | Robot | None = None,
    *,
    scenario: str | Path | Scenario | None = None,
    gains: SFSMCGains | None = None,
    gains_source: str | None = None,
    samples: int | None = None,
    seed: int | None = None,
    robot_options: RobotOptions | None = None,
    certify_budget: float | None = None,
    discretization: str | None = None,
    sensing: Mapping[str, Any] | None = None,
    status: Callable[[str], None] | None = None,
) -> BoundReport:
    """Compute every bound of the SFSMC design for a robot (the ``sfsmc bound`` command).

    Args:
        robot: A robot name or path, or a loaded :class:`Robot`; default the scenario's. With
            a scenario too, the robot replaces the scenario's.
        scenario: Sets the robot, gravity, uncertainty, disturbance bound d_M, gains, form and
            sampling (a TOML path, a bundled name or a :class:`Scenario`).
        gains: Gains to evaluate (overrides the scenario's); default those of the plan.
        samples, seed: Joint-space sampling (default: the scenario's ``[bounds]``, else
            converged rounds, seed 0).
        certify_budget: Also enclose the inertia eigenvalues and the model-error bounds over
            the whole joint box (:mod:`sfsmc.model.certified_bounds`) within this many seconds each.
        sensing: ``[sensing]`` keys over the scenario's (``--sensing``): the design analyses
            its sampled loop under them (:mod:`sfsmc.control.sampled_loop`).
        status: Called with one line on what is being computed (the CLI's status line).

    Example:
        >>> report = bound("paper_2dof")                       # doctest: +SKIP
        >>> round(report.settling.T_max, 2)                     # doctest: +SKIP
        4.21
    """
    if robot is None and scenario is None:
        raise TypeError("bound() needs a robot or a scenario")
    target: Any = scenario if scenario is not None else robot
    if scenario is not None and robot is not None:
        from dataclasses import replace

        from .scenario import load_scenario

        loaded = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        target = replace(
            loaded, robot=str(robot.source.urdf) if isinstance(robot, Robot) else str(robot)
        )
    plan = build_plan(
        target,
        purpose="bound",
        robot_options=robot_options,
        gains=gains,
        seed=seed,
        samples=samples,
        discretization=discretization,
        sensing=sensing,
    )
    designs = tuple(design_case(plan, case) for case in plan.cases)
    source = gains_source or (
        "given"
        if gains is not None
        else f"scenario {plan.name}"
        if plan.scenario is not None
        else "defaults of a bare robot name (Table 1; a0, a1 estimated by eq 29)"
    )
    first = plan.cases[0].gains
    implicit = designs[0].discretization == "implicit"
    if first.k1 is None or first.k2 is None:
        source += (
            "; k1, k2 Table 1's (the implicit law needs no cap)"
            if implicit
            else f"; k1, k2 auto for dt = {plan.simulation.dt * 1e3:g} ms"
        )
    if first.rho_w is None:
        source += "; rho_w 100 (readings item 7)" if implicit else "; rho_w auto"
    certified = model_error = None
    if certify_budget is not None:
        from ..model.certified_bounds import certify_inertia_bounds, certify_model_error_bounds

        inertia = designs[0].inertia
        hints = [inertia.q_lambda_min, inertia.q_lambda_max]
        if status is not None:
            status(f"sfsmc bound: enclosing eig M(q) over the joint box (<= {certify_budget:g} s)")
        certified = certify_inertia_bounds(plan.robot, budget=certify_budget, hints=hints)
        if status is not None:
            status(f"sfsmc bound: enclosing the model error (<= {certify_budget:g} s)")
        model_error = certify_model_error_bounds(plan.robot, budget=certify_budget)
    return BoundReport(
        plan=with_switch_time(plan, designs[0]),  # a differentiator's switch, printed
        designs=designs,
        gains_source=source,
        certified=certified,
        certified_model_error=model_error,
    )
