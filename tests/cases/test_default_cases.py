"""Every robot ``sfsmc robots`` lists tracks its default case (issues 11, 20).

A bare robot name builds its own case (readings item 23) and the implicit law (item 25): each
known robot, run for the default 10 s or its own T_max(e0, v0) and a second more (the case
starts 2.5 delta off the reference, issue 20), must not diverge, must not be marked as failed,
must settle into the delta-ball within that bound, must end within 1e-2 rad of the reference on
every joint, and must keep its torque inside the URDF's efforts.
"""

from __future__ import annotations

import math
import warnings

import pytest

from sfsmc.cases.case import design_case
from sfsmc.cases.plan import build_plan
from sfsmc.cases.track import track
from sfsmc.model.sources import known_robot_names


@pytest.mark.parametrize("name", known_robot_names())
def test_the_default_case_tracks(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # double_pendulum's [0, 0] limits are announced
        plan = build_plan(name)
        case = plan.cases[0]
        start = plan.reference.evaluate(0.0)
        bound = design_case(plan, case).run_bounds(case.q0, case.v0, start)
        run = track(name, duration=max(10.0, math.ceil(bound.T_max) + 1.0))
    outcome = run.cases[0]
    metrics = outcome.metrics
    assert run.tracked, run.problems()
    assert min(abs(e) for e in metrics.initial_abs_error) > outcome.design.gains.delta  # outside
    assert metrics.settling_time_delta <= outcome.run_bound.T_max
    assert max(metrics.final_abs_error) < 1e-2
    assert outcome.design.discretization == "implicit"
    ratios = [r for r in metrics.peak_effort_ratio if r is not None and not math.isnan(r)]
    if run.plan.simulation.effort_limits:  # the paper's arms keep them off, as the paper does
        assert all(r <= 1.0 + 1e-9 for r in ratios)
    assert metrics.saturated_fraction < 0.05
