"""``sfsmc track``: the cases of a plan designed, simulated, measured and written.

:func:`track` takes a target (scenario, robot) or a built :class:`~sfsmc.cases.plan.Plan`, designs
SFSMC for each case (:func:`sfsmc.cases.case.design_case`), runs the closed loop
(:func:`sfsmc.simulation.loop.simulate`) and measures it
(:func:`sfsmc.cases.metrics.compute_metrics`). The returned :class:`TrackRun` prints as the CLI's
table, gives summary.json's payload and writes the run directory (:mod:`sfsmc.cases.rundir`: built
in a temporary folder, renamed into place only when complete).

A scenario's ``[[variants]]`` (each a ``label`` with ``gains`` and/or ``initial_state``
overrides) runs several cases on the same plant and reference: the paper's Figure 7 (three
initial states) and Figure 8 (three gain sets).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..control.controllers.controller import Controller
from ..exceptions import SimulationError
from ..model.robot import Robot
from ..simulation.sensing import describe_sensing
from ..version import versions
from .case import CaseResult, design_case, measure, simulate_case, with_plant_warnings
from .plan import Plan, build_plan, robot_source, with_switch_time
from .serialize import NULL_MEANING
from .verdict import assess

#: ``progress(label, total_samples)`` may return a callback fed the samples done.
Progress = Callable[[str, int], Callable[[int], None] | None]


@dataclass(frozen=True)
class TrackRun:
    """Every case of a plan, simulated: what ``sfsmc track`` prints and writes."""

    plan: Plan
    cases: tuple[CaseResult, ...]

    def summary(self) -> dict[str, Any]:
        """The summary.json payload."""
        plan = self.plan
        cases = {}
        for o in self.cases:
            d = o.design
            cases[o.case.label] = {
                "gains": d.gains.to_dict(),
                "initial_state": {"q": o.case.q0.tolist(), "v": o.case.v0.tolist()},
                "design": d.to_dict(),
                **d.t_max_fields(),
                "T_max_run": o.run_bound.T_max if o.run_bound else None,
                "run_bound": o.run_bound.to_dict() if o.run_bound else None,
                "assumptions": dict(o.verdict.assumptions),
                "metrics": o.metrics.to_dict(),
                "controller": o.result.controller,
                "problems": o.verdict.to_dict(),
                "diverged": o.diverged,
            }
        first = self.cases[0]
        robot = plan.robot
        return {
            "name": plan.name,
            "description": plan.description,
            "robot": robot.name,
            "robot_source": robot_source(robot),
            "nv": robot.nv,
            "joints": list(robot.joint_names),
            "seed": plan.seed,
            "scenario": dict(plan.resolved),
            "uncertainty": robot.uncertainty.to_dict(),
            "gravity": robot.gravity.tolist(),
            "simulation": _fields(plan.simulation),
            "metrics_settings": _fields(plan.metrics),
            "sampling": _fields(plan.sampling),
            "controller": _fields(plan.controller),
            "sensing": dataclasses.asdict(plan.sensing),
            "plant": plan.plant_settings.to_dict(),
            "form": first.design.form,
            "form_reason": first.design.reason,
            "discretization": first.design.discretization,
            **first.design.t_max_fields(),
            "T_max_run": first.run_bound.T_max if first.run_bound else None,
            "metrics": first.metrics.to_dict(),
            "tracked": self.tracked,
            "problems": [f"[{label}] {text}" for label, text in self.problems()],
            "cases": cases,
            "published": dict(plan.paper),
            "versions": versions(),
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "null": NULL_MEANING,
        }

    @property
    def tracked(self) -> bool:
        """No case failed (:func:`assess`)."""
        return not any(o.verdict.failures for o in self.cases)

    def problems(self) -> list[tuple[str, str]]:
        """(case label, text) of every failure, then every warning."""
        failures = [(o.case.label, f) for o in self.cases for f in o.verdict.failures]
        return failures + [(o.case.label, w) for o in self.cases for w in o.verdict.warnings]

    def write(self, out: Path) -> Path:
        """Write the run directory ``out`` atomically; an existing ``out`` is never touched."""
        from .rundir import write_track_run

        return write_track_run(self, Path(out))

    def __str__(self) -> str:
        plan, sim = self.plan, self.plan.simulation
        first = self.cases[0].design
        lines = [
            f"{plan.name}: {plan.robot.name}, nv = {plan.robot.nv}, {sim.duration:g} s at "
            f"dt = {sim.dt * 1e3:g} ms, {sim.substeps} RK4 substeps",
            f"form: {first.form} ({first.reason})",
        ]
        if not plan.plant_settings.is_default:
            lines.append(
                f"plant: {plan.plant_settings.describe()} (the plant only: the law's model and "
                "the design's bounds do not have it)"
            )
        if not plan.sensing.is_identity:
            lines.append(
                f"sensing: {describe_sensing(dataclasses.asdict(plan.sensing))} (the controller "
                "sees the measurements, the plant integrates the true state)"
            )
        for o in self.cases:
            d, s = o.design, o.design.settling
            lines += [
                "",
                f"[{o.case.label}]  {d.discretization} law, sigma = {d.sigma:.4g} (1/(1 - sigma) "
                f"= {d.amplification:.3g}), a0 = {d.a0:.4g}, a1 = {d.a1:.4g} ({d.a0_source})",
            ]
            if d.implicit is not None:
                b, run = d.implicit, o.run_bound
                lines.append(
                    f"  T_max = {b.T_max:.3f} s from any start the limits allow, "
                    f"{run.T_max:.3f} s from this one (the implicit law as shipped; reaching "
                    f"in at most {b.reaching_samples} samples)"
                )
                lines.append(
                    f"  the paper's law: T_max = {s.T_max:.3f} s (eqs 46-48), "
                    f"{s.T_max_rigorous:.3f} s (rigorous), {s.T_max_tight:.3f} s (tight)"
                )
            else:
                lines.append(
                    f"  T_max = {s.T_max:.3f} s (the paper's law, eqs 46-48), "
                    f"{s.T_max_rigorous:.3f} s (rigorous), {s.T_max_tight:.3f} s (tight); "
                    f"T_s = {s.T_s:.3f} s"
                )
            if o.diverged:
                lines.append(f"  DIVERGED: {o.diverged}; the rows below measure the run until then")
            paper = plan.paper.get(o.case.label, plan.paper) if plan.paper else {}
            for label, value in o.metrics.rows():
                key = (
                    "iae"
                    if label.startswith("IAE")
                    else "eci"
                    if label.startswith("ECI (")
                    else None
                )
                published = paper.get(key) if key and isinstance(paper, dict) else None
                extra = f"   (paper: {published:g})" if isinstance(published, int | float) else ""
                lines.append(f"  {label:52s} {value}{extra}")
        lines.append(
            "T_max bounds the time to reach |e_i| <= delta under ideal sliding "
            "(readings item 6); inside the ball convergence is asymptotic."
        )
        return "\n".join(lines)


def track(
    target: str | Path | Plan | Robot,
    *,
    progress: Progress | None = None,
    wrap: Callable[[Controller], Controller] | None = None,
    **overrides: Any,
) -> TrackRun:
    """Design SFSMC and simulate every case (the ``sfsmc track`` command, without files).

    Args:
        target: A scenario, a robot (see :func:`sfsmc.cases.plan.build_plan`) or a built plan.
        progress: ``progress(label, total_samples)`` may return a callback fed the samples
            done.
        wrap: Wraps each controller (the live viewer taps the joint positions this way).
        overrides: ``duration``, ``form``, ``seed``, ``samples``, ``rho_w``, ``robot_options``
            (of :func:`sfsmc.cases.plan.build_plan`); not with a built plan.

    Example:
        >>> run = track("paper_table2", duration=3.0)          # doctest: +SKIP
        >>> run.cases[0].metrics.settling_time_delta < run.cases[0].design.settling.T_max
        True
    """
    if isinstance(target, Plan):
        if overrides:
            raise TypeError(f"track(): a built plan takes no overrides ({', '.join(overrides)})")
        plan = target
    else:
        plan = build_plan(target, purpose="track", **overrides)
    outcomes, resolved = [], None
    for case in plan.cases:
        case_design = design_case(plan, case)
        # a differentiator's automatic gain switches at this design's reaching bound
        case_plan = with_switch_time(plan, case_design)
        resolved = resolved or case_plan
        controller = case_design.controller()
        if wrap is not None:
            controller = wrap(controller)
        callback = progress(case.label, plan.simulation.steps) if progress is not None else None
        delta = plan.metrics.delta if plan.metrics.delta is not None else case.gains.delta
        diverged = None
        try:
            result, metrics = simulate_case(
                case_plan, controller, case.q0, case.v0, delta=delta, progress=callback
            )
        except SimulationError as error:  # did not track: measured and written, exit status 1
            if error.result is None or len(error.result.t) < 2:
                raise
            result, diverged = error.result, str(error)
            metrics = measure(plan, result, delta)
        start = np.array([result.q_d[0], result.v_d[0], result.a_d[0]])
        run_bound = case_design.run_bounds(case.q0, case.v0, start)
        verdict = assess(
            plan.plant,
            metrics,
            duration=plan.simulation.duration,
            effort_limits=plan.simulation.effort_limits,
            t_max=case_design.t_max,
            t_max_run=None if run_bound is None else run_bound.T_max,
            reaching=None if run_bound is None else run_bound.T_r_sampled,
            diverged=diverged,
        )
        verdict = with_plant_warnings(verdict, plan, case_design)
        outcomes.append(
            CaseResult(case, result, metrics, case_design, verdict, run_bound, diverged)
        )
    # summary.json shows the first case's switch time (cases of other gains may differ)
    return TrackRun(resolved or plan, tuple(outcomes))


def _published_key(label: str) -> str | None:
    """The ``[paper]`` key published beside a metrics row: eq 87's and eq 88's."""
    if label.startswith("IAE"):
        return "iae"
    return "eci" if label.startswith("ECI (") else None


def _fields(settings: Any) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(settings)
