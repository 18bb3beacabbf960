"""``sfsmc track``: the cases of a plan designed, simulated, measured and written.

:func:`track` takes a target (scenario, robot) or a built :class:`~sfsmc.plan.Plan`, designs
SFSMC for each case (:func:`sfsmc.design.design_case`), runs the closed loop
(:func:`sfsmc.loop.simulate`) and measures it (:func:`sfsmc.metrics.compute_metrics`). The
returned :class:`TrackRun` prints as the CLI's table, gives summary.json's payload and writes
the run directory (:mod:`sfsmc.rundir`: built in a temporary folder, renamed into place only
when complete).

A scenario's ``[[variants]]`` (each a ``label`` with ``gains`` and/or ``initial_state``
overrides) runs several cases on the same plant and reference: the paper's Figure 7 (three
initial states) and Figure 8 (three gain sets).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import platform
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .controllers.controller import Controller
from .design import Design, design_case
from .fixed_time import T_MAX_MEANING
from .metrics import Metrics, compute_metrics
from .plan import Case, Plan, build_plan, robot_source
from .results import SimulationResult
from .robot import Robot
from .sensing import describe_sensing
from .serialize import NULL_MEANING

#: ``progress(label, total_samples)`` may return a callback fed the samples done.
Progress = Callable[[str, int], Callable[[int], None] | None]


@dataclass(frozen=True)
class Verdict:
    """What a run did that was not asked: ``failures`` (the exit status says so) and
    ``warnings`` (printed, recorded), each a list of one-line texts."""

    failures: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, list[str]]:
        return {"failures": list(self.failures), "warnings": list(self.warnings)}


def assess(
    plant: Robot | Any,
    metrics: Metrics,
    *,
    duration: float,
    effort_limits: bool,
    t_max: float | None = None,
) -> Verdict:
    """Did the run do what was asked? A run that did not says so (readings item 6).

    A failure: the run covered T_max (eqs 46-48) but the error was not inside the ball
    |e_i| <= delta by T_max. Warnings: a run shorter than T_max (the claim is not checked),
    joints beyond their limits, commands above the URDF's effort limits (clipped when they are
    on: saturation), metrics taken over the whole run because it ends before ``start``.
    """
    failures, warnings = [], []
    names = plant.joint_names
    if t_max is not None:
        settle = metrics.settling_time_delta
        if duration + 1e-9 < t_max:
            warnings.append(
                f"the run ({duration:g} s) is shorter than T_max = {t_max:.3f} s: the "
                "fixed-time claim is not checked"
            )
        elif not settle <= t_max:
            when = "never" if settle == float("inf") else f"only at {settle:.3f} s"
            failures.append(
                f"the error did not settle into |e_i| <= {metrics.delta:g} by T_max = "
                f"{t_max:.3f} s ({when}; final |e| = {max(metrics.final_abs_error):.3g})"
            )
    beyond = np.asarray(metrics.limit_excursion)
    if beyond.size and beyond.max() > 0:
        j = int(np.argmax(beyond))
        warnings.append(f"left the joint limits: joint '{names[j]}' by {beyond[j]:.3g}")
    ratio = np.asarray(metrics.peak_effort_ratio)
    if metrics.over_effort_fraction > 0 and ratio.size:
        j = int(np.argmax(ratio))
        what = "clipped there (saturated)" if effort_limits else "applied: effort limits are off"
        warnings.append(
            f"the command exceeded the URDF effort limits in "
            f"{_share(metrics.over_effort_fraction)} of the samples (peak {ratio[j]:.3g}x on "
            f"joint '{names[j]}'), {what}"
        )
    if metrics.window_note:
        warnings.append(metrics.window_note)
    return Verdict(tuple(failures), tuple(warnings))


def _share(fraction: float) -> str:
    """A fraction as a percentage that never rounds a non-zero share to 0.0 %."""
    return f"{fraction:.1%}" if fraction == 0 or fraction >= 1e-3 else f"{fraction:.2g} (< 0.1 %)"


@dataclass(frozen=True)
class CaseResult:
    """A simulated case: the arrays, their metrics, the controller's design and the verdict."""

    case: Case
    result: SimulationResult
    metrics: Metrics
    design: Design
    verdict: Verdict = field(default_factory=Verdict)


def simulate_case(
    plan: Plan,
    controller: Controller,
    q0: np.ndarray,
    v0: np.ndarray,
    *,
    delta: float,
    progress: Callable[[int], None] | None = None,
) -> tuple[SimulationResult, Metrics]:
    """One closed-loop run with the plan's ``[simulation]`` and ``[sensing]`` settings (an
    online reference planned from its measured start), and its ``[metrics]``."""
    from .loop import simulate

    sim, met = plan.simulation, plan.metrics
    result = simulate(
        plan.plant,
        controller,
        plan.reference_from(q0, v0),
        plan.disturbance,
        q0,
        v0,
        dt=sim.dt,
        substeps=sim.substeps,
        duration=sim.duration,
        effort_limits=sim.effort_limits,
        progress=progress,
        sensing=plan.sensing,
    )
    measured = compute_metrics(
        result,
        plan.plant,
        start=met.start,
        delta=delta,
        tolerance=met.tolerance,
        s_tolerance=met.s_tolerance,
    )
    return result, measured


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
                "T_max": d.t_max,
                "T_max_paper": d.settling.T_max,
                "T_max_rigorous": d.settling.T_max_rigorous,
                "T_max_tight": d.settling.T_max_tight,
                "metrics": o.metrics.to_dict(),
                "controller": o.result.controller,
                "problems": o.verdict.to_dict(),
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
            "form": first.design.form,
            "form_reason": first.design.reason,
            "T_max": first.design.t_max,
            "discretization": first.design.discretization,
            "T_max_meaning": T_MAX_MEANING,
            "metrics": first.metrics.to_dict(),
            "tracked": self.tracked,
            "problems": [f"[{label}] {text}" for label, text in self.problems()],
            "cases": cases,
            "paper": dict(plan.paper),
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
                f"  T_max = {s.T_max:.3f} s (paper eqs 46-48), {s.T_max_rigorous:.3f} s "
                f"(rigorous), {s.T_max_tight:.3f} s (tight); T_s = {s.T_s:.3f} s",
            ]
            if d.implicit is not None:
                b = d.implicit
                lines.append(
                    f"  T_max = {b.T_max:.3f} s for the implicit law as shipped (T_r {b.T_r:.3f} s "
                    f"per joint, T_s {b.T_s:.3f} s{' with the velocity cap' if b.capped else ''}"
                    f"; reaching in at most {b.reaching_samples} samples)"
                )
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
        target: A scenario, a robot (see :func:`sfsmc.plan.build_plan`) or a built plan.
        progress: ``progress(label, total_samples)`` may return a callback fed the samples
            done.
        wrap: Wraps each controller (the live viewer taps the joint positions this way).
        overrides: ``duration``, ``form``, ``seed``, ``samples``, ``rho_w``, ``robot_options``
            (of :func:`sfsmc.plan.build_plan`); not with a built plan.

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
    outcomes = []
    for case in plan.cases:
        case_design = design_case(plan, case)
        controller = case_design.controller()
        if wrap is not None:
            controller = wrap(controller)
        callback = progress(case.label, plan.simulation.steps) if progress is not None else None
        delta = plan.metrics.delta if plan.metrics.delta is not None else case.gains.delta
        result, metrics = simulate_case(
            plan, controller, case.q0, case.v0, delta=delta, progress=callback
        )
        verdict = assess(
            plan.plant,
            metrics,
            duration=plan.simulation.duration,
            effort_limits=plan.simulation.effort_limits,
            t_max=case_design.t_max,
        )
        outcomes.append(CaseResult(case, result, metrics, case_design, verdict))
    return TrackRun(plan, tuple(outcomes))


def versions() -> dict[str, str]:
    """Versions of what produced a run."""
    import matplotlib
    import pinocchio
    import scipy

    from . import __version__

    return {
        "sfsmc": __version__,
        "pinocchio": pinocchio.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "matplotlib": matplotlib.__version__,
        "python": platform.python_version(),
    }


def _published_key(label: str) -> str | None:
    """The ``[paper]`` key published beside a metrics row: eq 87's and eq 88's."""
    if label.startswith("IAE"):
        return "iae"
    return "eci" if label.startswith("ECI (") else None


def _fields(settings: Any) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(settings)
