"""Every robot ``sfsmc robots`` lists tracks its default case (issue 11).

A bare robot name builds its own case (readings item 23) and the implicit law (item 25): each
known robot, run for 2 s, must not diverge, must not be marked as failed, must end within
1e-2 rad of the reference on every joint, and must keep its torque inside the URDF's efforts.
"""

from __future__ import annotations

import math
import warnings

import pytest

from sfsmc.cases.track import track
from sfsmc.model.sources import known_robot_names


@pytest.mark.parametrize("name", known_robot_names())
def test_the_default_case_tracks(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # double_pendulum's [0, 0] limits are announced
        run = track(name, duration=2.0)
    outcome = run.cases[0]
    metrics = outcome.metrics
    assert run.tracked, run.problems()
    assert max(metrics.final_abs_error) < 1e-2
    assert outcome.design.discretization == "implicit"
    ratios = [r for r in metrics.peak_effort_ratio if r is not None and not math.isnan(r)]
    assert all(r <= 1.0 + 1e-9 for r in ratios)
    assert metrics.saturated_fraction < 0.05
