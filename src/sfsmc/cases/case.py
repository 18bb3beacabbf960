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

from ..control.actuator_lag import check_actuator_lag, lag_tde_filter
from ..control.controllers.controller import Controller
from ..control.design import SPEED_HORIZON, Design, design, reference_peak_speed, tde_filter_for
from ..control.measurement import MeasurementChain, measurement_chain
from ..simulation.loop import check_memory, simulate
from ..simulation.results import SimulationResult
from .metrics import Metrics, compute_metrics
from .plan import Case, Plan
from .verdict import Verdict


def design_case(plan, case) -> Design:
    """The design of one case of a :class:`sfsmc.cases.plan.Plan` (its settings and disturbance).

    A plant with an actuator lag (``[plant] actuator_lag``) gets the implicit law's time-delay
    estimate low-passed for it (:func:`sfsmc.control.actuator_lag.lag_tde_filter`), or is
    refused before any work above the measured limit
    (:func:`sfsmc.control.actuator_lag.check_actuator_lag`).
    """
    controller, sim = plan.controller, plan.simulation
    lag = float(np.max(plan.plant_settings.per_joint("actuator_lag", plan.robot.joint_names)))
    check_actuator_lag(lag, sim.dt, controller.discretization)
    tde_filter = tde_filter_for(controller.tde_filter, plan.sensing)
    if controller.tde_filter is None:
        tde_filter = max(tde_filter, lag_tde_filter(lag, sim.dt))
    # a run that cannot fit is refused before the design's sampling and the reference's grid
    check_memory(plan.robot.nv, dt=sim.dt, substeps=sim.substeps, duration=sim.duration)
    speed = reference_peak_speed(plan.reference, max(sim.duration, SPEED_HORIZON), sim.dt)
    effort = plan.robot.effort_limit if sim.effort_limits else None
    return design(
        plan.robot,
        case.gains,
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
        measurement=chain_of(plan.sensing, sim.dt),
        tde_filter=tde_filter,
        reference_speed=speed,
    )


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
        plant=plan.plant_settings,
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


def chain_of(sensing, dt: float) -> MeasurementChain:
    """The measurement chain the law models for ``[sensing]`` (:mod:`sfsmc.control.measurement`)."""
    return measurement_chain(
        sensing.velocity,
        sensing.delay,
        dt=dt,
        filter_cutoff=sensing.filter_cutoff,
        differentiator_order=sensing.differentiator_order,
    )
