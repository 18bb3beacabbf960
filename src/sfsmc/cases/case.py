"""One case of a plan: designed, simulated and measured.

:func:`design_case` designs SFSMC for a case with the plan's settings (the design
:func:`sfsmc.control.design.design` makes for ``bound``, ``track`` and ``certify`` alike);
:func:`simulate_case` runs its closed loop (:func:`sfsmc.simulation.loop.simulate`) and measures
it (:func:`sfsmc.cases.metrics.compute_metrics`); :class:`CaseResult` holds what came out.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..control.actuator_lag import check_actuator_lag
from ..control.controllers.controller import Controller
from ..control.design import SPEED_HORIZON, Design, design, reference_peak_speed, tde_filter_for
from ..control.fixed_time import ImplicitBounds
from ..simulation.loop import check_memory, simulate
from ..simulation.results import SimulationResult
from .design_cache import cached_design
from .metrics import Metrics, compute_metrics
from .plan import Case, Plan
from .verdict import Verdict


def design_case(plan, case) -> Design:
    """The design of one case of a :class:`sfsmc.cases.plan.Plan` (its settings and disturbance),
    read from the design cache when the same robot, inputs and code made it before
    (:mod:`sfsmc.cases.design_cache`).

    A plant with an actuator lag (``[plant] actuator_lag``) is part of the implicit law's
    sampled-loop analysis (:mod:`sfsmc.control.sampled_loop`), which chooses the estimate's
    filter and the reaching step for it; a lag beyond the measured limit is refused before any
    work (:func:`sfsmc.control.actuator_lag.check_actuator_lag`).
    """
    controller, sim = plan.controller, plan.simulation
    lag = float(np.max(plan.plant_settings.per_joint("actuator_lag", plan.robot.joint_names)))
    check_actuator_lag(lag, sim.dt, controller.discretization)
    # a run that cannot fit is refused before the design's sampling and the reference's grid
    check_memory(plan.robot.nv, dt=sim.dt, substeps=sim.substeps, duration=sim.duration)
    speed = reference_peak_speed(plan.reference, speed_horizon(plan.reference, sim), sim.dt)
    effort = plan.robot.effort_limit if sim.effort_limits else None
    options = dict(
        form=plan.controller.form,
        disturbance_bound=plan.disturbance.bound,
        **plan.sampling.design_options(),
        paper_literal=controller.paper_literal,
        dt=sim.dt,
        discretization=controller.discretization,
        velocity_cap=True if controller.velocity_cap is None else controller.velocity_cap,
        tde=1 if controller.tde is None else controller.tde,
        effort=effort,
        sigma=controller.sigma,
        m0=controller.m0,
        measurement=plan.sensing.setup(),
        tde_filter=controller.tde_filter,
        preferred_tde_filter=tde_filter_for(None, plan.sensing),
        step=controller.step,
        actuator_lag=lag,
        reference_speed=speed,
    )
    return cached_design(
        plan.robot,
        {"gains": case.gains, **options},
        lambda: design(plan.robot, case.gains, **options),
    )


def speed_horizon(reference, sim) -> float:
    """The span [0, horizon] over which the velocity cap reads the reference's speed [s].

    :data:`sfsmc.control.design.SPEED_HORIZON` (10 s) or the run if longer, so that a law does
    not change with the length of the run; but never beyond what a sampled reference covers
    (a CSV file's last sample, :attr:`sfsmc.simulation.references.CsvReference.span`) when the
    run needs less: a file that covers the run is enough.
    """
    horizon = max(sim.duration, SPEED_HORIZON)
    span = getattr(reference, "span", None)
    if span is not None:
        horizon = max(sim.duration, min(horizon, float(span[1])))
    return horizon


def with_plant_warnings(verdict: Verdict, plan: Plan, case_design: Design) -> Verdict:
    """The verdict with a warning for each declared plant effect the design's w or sigma does
    not cover (:func:`sfsmc.cases.plant_check.plant_warnings`)."""
    if plan.plant_settings.is_nominal:
        return verdict
    from .plant_check import plant_warnings

    extra = plant_warnings(plan.robot, case_design, plan.plant_settings)
    return dataclasses.replace(verdict, warnings=(*verdict.warnings, *extra))


@dataclass(frozen=True)
class CaseResult:
    """A simulated case: the arrays, their metrics, the controller's design and the verdict."""

    case: Case
    result: SimulationResult
    metrics: Metrics
    design: Design
    verdict: Verdict = field(default_factory=Verdict)
    run_bound: ImplicitBounds | None = None  # T_max(e0, v0) of the implicit law
    diverged: str | None = None  # why the run stopped early; its arrays end there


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
    online reference planned from its measured start), and its ``[metrics]``.

    Raises:
        SimulationError: The run diverged; ``error.result`` holds the samples before.
    """
    sim = plan.simulation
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
        plant=plan.plant_settings,
    )
    return result, measure(plan, result, delta)


def measure(plan: Plan, result: SimulationResult, delta: float) -> Metrics:
    """The plan's ``[metrics]`` of one run (a whole one, or the samples before it diverged)."""
    met = plan.metrics
    return compute_metrics(
        result,
        plan.plant,
        start=met.start,
        delta=delta,
        tolerance=met.tolerance,
        s_tolerance=met.s_tolerance,
    )
