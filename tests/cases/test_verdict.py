"""A run's verdict (sfsmc.cases.verdict) is computed from what it did: each rule at its edge,
and the issue's run that fell apart (Panda, a backward difference behind one sample, a law
told only the delay) reported as not tracked."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

import sfsmc
from sfsmc.cases.case import design_case, simulate_case
from sfsmc.cases.verdict import SATURATED_LIMIT, assess
from sfsmc.control.measurement import measurement_chain


@functools.cache
def healthy():
    """A short clean run of the paper's arm: its robot and metrics (every rule passes)."""
    run = sfsmc.track("paper_2dof", duration=0.5)
    return run.plan.robot, run.cases[0].metrics


def verdict(**changes):
    robot, metrics = healthy()
    changed = dataclasses.replace(metrics, **changes)
    return assess(robot, changed, duration=0.5, effort_limits=False)


def test_a_healthy_run_passes():
    result = verdict()
    assert result.failures == ()


def test_leaving_the_limits_fails_beyond_the_tolerance_only():
    _, metrics = healthy()
    tol = metrics.tolerance
    at_tolerance = verdict(limit_excursion=(tol, 0.0), initial_limit_excursion=(0.0, 0.0))
    assert at_tolerance.failures == ()
    assert any("left the joint limits" in w for w in at_tolerance.warnings)
    beyond = verdict(limit_excursion=(0.0, 1.01 * tol), initial_limit_excursion=(0.0, 0.0))
    assert any("joint2" in f and "more than the tolerance" in f for f in beyond.failures)


def test_a_start_outside_the_limits_is_a_warning_and_going_farther_a_failure():
    start = verdict(limit_excursion=(0.2, 0.0), initial_limit_excursion=(0.2, 0.0))
    assert start.failures == ()
    assert any("starts outside the joint limits" in w for w in start.warnings)
    farther = verdict(limit_excursion=(0.21, 0.0), initial_limit_excursion=(0.2, 0.0))
    assert any("left the joint limits" in f for f in farther.failures)


def test_an_error_that_grew_fails():
    _, metrics = healthy()
    delta = metrics.delta
    edge = verdict(initial_abs_error=(0.1, 0.5), final_abs_error=(delta, 0.5))
    assert edge.failures == ()  # at most max(initial, delta): not worse than it started
    grew = verdict(initial_abs_error=(0.1, 0.5), final_abs_error=(delta, 0.5001))
    assert any("joint 'joint2' ended 0.5" in f for f in grew.failures)


def test_a_tolerance_reached_only_in_the_last_tenth_of_the_run_is_said():
    assert not any("last 10%" in w for w in verdict(settling_time_tolerance=0.44).warnings)
    late = verdict(settling_time_tolerance=0.46)  # of a 0.5 s run
    assert any("only at 0.460 s, in the last 10%" in w for w in late.warnings)


def test_saturating_more_than_half_the_samples_fails():
    assert verdict(saturated_fraction=SATURATED_LIMIT).failures == ()
    over = verdict(saturated_fraction=SATURATED_LIMIT + 1e-3)
    assert any("not in control" in f for f in over.failures)


def test_the_run_that_fell_apart_is_not_tracked():
    """The issue's case: the law given only the delay (not the difference's lag)."""
    plan = sfsmc.build_plan("panda", duration=4.0, sensing={"velocity": "difference", "delay": 1})
    case = plan.cases[0]
    design = dataclasses.replace(design_case(plan, case), measurement=measurement_chain("exact", 1))
    _, metrics = simulate_case(plan, design.controller(), case.q0, case.v0, delta=0.3)
    result = assess(plan.robot, metrics, duration=4.0, effort_limits=True, t_max=design.t_max)
    text = " ".join(result.failures)
    assert "left the joint limits" in text
    assert "farther than it started" in text
    assert "not in control" in text
    # told the whole chain (what the design does), the same case tracks
    run = sfsmc.track(plan)
    assert run.tracked
    assert max(run.cases[0].metrics.final_abs_error) < 1e-3
    assert np.all(np.asarray(run.cases[0].metrics.limit_excursion) == 0)


@pytest.mark.parametrize(
    ("sensing", "match"),
    [
        ({"velocity": "exact", "delay": 2000}, r"delay = 2000 samples is as long as the run"),
        ({"position_resolution": 10.0}, r"coarser than joint 'joint1''s whole range"),
    ],
)
def test_sensing_values_that_cannot_make_sense_are_refused(sensing, match):
    with pytest.raises(sfsmc.SfsmcError, match=match) as info:
        sfsmc.build_plan("paper_2dof", duration=1.0, sensing=sensing)
    assert "\n" not in str(info.value)


def test_a_sensing_key_given_twice_is_refused(capsys):
    from sfsmc.cli import main

    status = main(["track", "paper_2dof", "--duration", "0.1", "--sensing", "delay=1,delay=2"])
    assert status == 2
    assert "--sensing: 'delay' is given twice" in capsys.readouterr().err


def test_a_per_joint_sensing_list_is_read_in_brackets_and_its_length_checked(capsys, tmp_path):
    """``--sensing observer_rate=[...]``: commas inside brackets belong to the list, and a list
    of the wrong length is one line naming the key and the joints, status 2, before any work."""
    from sfsmc.cli import main
    from sfsmc.cli.options import sensing_overrides

    table = sensing_overrides("velocity=observer,observer_rate=[1e4,2e4],delay=1")
    assert table == {"velocity": "observer", "observer_rate": [1e4, 2e4], "delay": 1}
    out = tmp_path / "run"
    sensing = "velocity=observer,observer_rate=[1e4,2e4]"
    status = main(["track", "ur5", "--sensing", sensing, "--out", str(out)])
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "sfsmc: error: ur5: sensing.observer_rate has 2 values, expected 1 or n = 6 (one per "
        "joint of ur5)"
    ]
    assert not out.exists()
