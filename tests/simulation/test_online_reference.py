"""Tests of sfsmc.simulation.online_reference: ruckig motions from the measured state through
waypoints.

The plan must start exactly at (q0, v0), rest on every waypoint and end on the last, stay
within the velocity, acceleration and jerk limits (sampled densely), be C2, and plug into the
loop as any Reference does.
"""

from __future__ import annotations

import numpy as np
import pytest

from sfsmc.control.design import design
from sfsmc.control.gains import SFSMCGains
from sfsmc.exceptions import ScenarioError
from sfsmc.simulation.disturbances import NoDisturbance
from sfsmc.simulation.loop import simulate
from sfsmc.simulation.online_reference import OnlineReference, online_reference

from ..conftest import cached_robot

H = 1e-6  # finite-difference step [s]
UR5_WAYPOINTS = [[0.5, -1.0, 1.2, 0.0, 1.5, 0.0], [0.0, -1.5, 1.5, -0.3, 1.5, 0.2]]


@pytest.fixture(scope="module")
def ur5():
    return cached_robot("ur5")


@pytest.fixture(scope="module")
def plan(ur5):
    spec = {
        "kind": "online",
        "waypoints": UR5_WAYPOINTS,
        "max_acceleration": [2.0, 2.0, 3.0, 4.0, 4.0, 4.0],
        "max_jerk": 20.0,
        "max_velocity": [1.0, 1.0, 1.5, 2.0, 2.0, 2.0],
        "t0": 0.2,
    }
    q0 = np.array([0.1, -0.8, 1.0, 0.2, 1.4, -0.1])
    v0 = np.array([0.4, -0.2, 0.0, 0.5, 0.0, -0.3])
    return online_reference(spec, q0, v0, ur5), q0, v0


def test_starts_exactly_at_the_measured_state(plan):
    reference, q0, v0 = plan
    q, v, a = reference.evaluate(reference.t0)
    np.testing.assert_array_equal(q, q0)
    np.testing.assert_array_equal(v, v0)
    np.testing.assert_array_equal(a, 0.0)
    # before t0: the initial state continued at constant velocity (C2 at t0 since a = 0)
    q, v, a = reference.evaluate(np.array([0.0, 0.1]))
    np.testing.assert_allclose(q, q0 + v0 * np.array([[-0.2], [-0.1]]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(v, [v0, v0])
    np.testing.assert_array_equal(a, 0.0)


def test_rests_on_every_waypoint_and_holds_the_last(plan):
    reference, _, _ = plan
    ends = reference.segment_ends
    assert len(ends) == 2 and reference.duration == pytest.approx(ends[-1] - reference.t0)
    q, v, a = reference.evaluate(ends - 1e-12)
    np.testing.assert_allclose(q, UR5_WAYPOINTS, atol=1e-9)
    np.testing.assert_allclose(v, 0.0, atol=1e-9)
    np.testing.assert_allclose(a, 0.0, atol=1e-9)
    q, v, a = reference.evaluate(np.array([ends[-1], ends[-1] + 5.0]))
    np.testing.assert_array_equal(q, [UR5_WAYPOINTS[-1]] * 2)
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(a, 0.0)


def test_never_exceeds_the_limits_sampled_densely(plan, ur5):
    reference, _, _ = plan
    step = 1e-4
    t = np.arange(reference.t0, reference.segment_ends[-1] + 0.1, step)
    q, v, a = reference.evaluate(t)
    assert np.all(np.abs(v) <= reference.max_velocity * (1 + 1e-9))
    assert np.all(np.abs(a) <= reference.max_acceleration * (1 + 1e-9))
    jerk = np.diff(a, axis=0) / step  # a mean of the jerk over each step: bounded by max_jerk
    assert np.all(np.abs(jerk) <= reference.max_jerk * (1 + 1e-6))
    assert np.all((q >= ur5.lower) & (q <= ur5.upper))
    # the limits are used, not just respected (these moves are too short to cruise at the
    # velocity limit; test_velocity_defaults_to_the_urdf_limits reaches it)
    assert np.max(np.abs(a) / reference.max_acceleration) > 0.99
    assert np.max(np.abs(jerk) / reference.max_jerk) > 0.99


def test_velocity_defaults_to_the_urdf_limits(ur5):
    spec = {
        "kind": "online",
        "waypoints": [UR5_WAYPOINTS[0]],
        "max_acceleration": 50.0,
        "max_jerk": 2000.0,
    }
    reference = online_reference(spec, np.zeros(6), np.zeros(6), ur5)
    np.testing.assert_array_equal(reference.max_velocity, ur5.model.velocityLimit)
    _, v, _ = reference.evaluate(np.arange(0, reference.duration, 1e-4))
    assert np.all(np.abs(v) <= ur5.model.velocityLimit * (1 + 1e-9))
    assert np.max(np.abs(v) / ur5.model.velocityLimit) > 0.99


def test_q_v_a_are_continuous_and_consistent(plan):
    reference, _, _ = plan
    # across t0, the segment boundary and the end: no jump in q, v or a
    instants = np.concatenate([[reference.t0], reference.segment_ends])
    left = reference.evaluate(instants - 1e-9)
    right = reference.evaluate(instants + 1e-9)
    for before, after in zip(left, right, strict=True):
        np.testing.assert_allclose(before, after, rtol=0, atol=1e-7)
    # and everywhere: v = dq/dt, a = dv/dt (central differences)
    times = np.linspace(0.0, reference.segment_ends[-1] + 0.5, 997)
    q_plus, v_plus, _ = reference.evaluate(times + H)
    q_minus, v_minus, _ = reference.evaluate(times - H)
    _, v, a = reference.evaluate(times)
    np.testing.assert_allclose(v, (q_plus - q_minus) / (2 * H), rtol=0, atol=1e-6)
    np.testing.assert_allclose(a, (v_plus - v_minus) / (2 * H), rtol=0, atol=1e-4)


def test_the_loop_uses_it_like_any_reference():
    arm = cached_robot("paper_2dof")
    q0, v0 = np.array([0.3, 1.2]), np.array([0.0, 0.5])
    spec = {"kind": "online", "waypoints": [[0.8, 0.6]], "max_acceleration": 4.0, "max_jerk": 40.0}
    reference = online_reference(spec, q0, v0, arm)
    q, v, a = reference.evaluate(0.5)  # a scalar time: arrays of shape (n,)
    assert q.shape == v.shape == a.shape == (2,)
    controller = design(arm, SFSMCGains(), form="paper", samples=256).controller()
    result = simulate(arm, controller, reference, NoDisturbance(2), q0, v0, duration=3.0)
    np.testing.assert_array_equal(result.e[0], 0.0)  # the reference starts where the robot is
    assert np.abs(result.e[-1]).max() < 1e-2


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (
            {"waypoints": [[0.5, -1.0, 1.2, 0.0, 1.5, 7.0]]},
            "reference.waypoints[0][5] = 7 is outside joint 'wrist_3_joint' limits",
        ),
        ({"max_acceleration": 0.0}, "reference.max_acceleration[0] = 0 must be > 0"),
        ({"max_jerk": [20.0, 20.0, -1.0, 20.0, 20.0, 20.0]}, "reference.max_jerk[2] = -1 must be"),
        ({"max_velocity": [1.0, 1.0, 1.0]}, "reference.max_velocity has 3 values, expected n = 6"),
        ({"waypoints": [[0.5, -1.0, 1.2]]}, "reference.waypoints[0] has 3 values, expected n = 6"),
        ({"waypoints": []}, "reference.waypoints = [] must be a non-empty list"),
        (
            {"max_velocity": [1.0, 5.0, 1.0, 1.0, 1.0, 1.0]},
            "reference.max_velocity[1] = 5 exceeds joint 'shoulder_lift_joint' URDF velocity "
            "limit 3.15 rad/s",
        ),
        ({"speed": 1.0}, "reference.speed is not a key of kind = 'online'"),
    ],
)
def test_bad_specs_are_refused_with_one_line(ur5, change, match):
    spec = {
        "kind": "online",
        "waypoints": UR5_WAYPOINTS,
        "max_acceleration": 2.0,
        "max_jerk": 20.0,
    } | change
    with pytest.raises(ScenarioError) as info:
        online_reference(spec, np.zeros(6), np.zeros(6), ur5)
    assert match in str(info.value)
    assert "\n" not in str(info.value)


def test_a_plan_carried_past_a_joint_limit_is_refused(ur5):
    # elbow at 3.0 rad moving at 3 rad/s towards its limit pi: braking at 1 rad/s^2 overshoots
    q0 = np.array([0.0, -1.0, 3.0, 0.0, 0.0, 0.0])
    v0 = np.array([0.0, 0.0, 3.0, 0.0, 0.0, 0.0])
    spec = {
        "kind": "online",
        "waypoints": [[0.0, -1.0, 2.0, 0.0, 0.0, 0.0]],
        "max_acceleration": 1.0,
        "max_jerk": 10.0,
    }
    with pytest.raises(ScenarioError, match="would take joint 'elbow_joint' to") as info:
        online_reference(spec, q0, v0, ur5)
    assert "\n" not in str(info.value)


def test_a_joint_without_urdf_velocity_limit_needs_one_in_the_spec(ur5):
    model = ur5.model.copy()
    model.velocityLimit = np.array([3.15, 0.0, 3.15, 3.2, 3.2, 3.2])

    class NoVelocityLimit:  # the robot's attributes, one velocity limit missing
        def __getattr__(self, name):
            return getattr(ur5, name)

    robot = NoVelocityLimit()
    robot.model = model
    spec = {"kind": "online", "waypoints": UR5_WAYPOINTS, "max_acceleration": 2.0, "max_jerk": 20.0}
    with pytest.raises(ScenarioError, match="joint 'shoulder_lift_joint' has no velocity limit"):
        online_reference(spec, np.zeros(6), np.zeros(6), robot)
    reference = online_reference(spec | {"max_velocity": 1.0}, np.zeros(6), np.zeros(6), robot)
    assert np.all(reference.max_velocity == 1.0)


def test_a_plan_ruckig_cannot_compute_is_refused_with_one_line():
    # 1 rad at 1e-9 rad/s: a duration far beyond ruckig's range
    with pytest.raises(ScenarioError, match="ruckig could not plan segment 0") as info:
        OnlineReference(
            waypoints=[[1.0, 1.0]],
            q0=[0.0, 0.0],
            v0=[0.0, 0.0],
            max_velocity=1e-9,
            max_acceleration=1.0,
            max_jerk=1.0,
        )
    assert "\n" not in str(info.value)


def test_direct_construction_checks_its_limits():
    with pytest.raises(ScenarioError, match=r"OnlineReference.max_jerk\[1\] = 0 must be finite"):
        OnlineReference(
            waypoints=[[1.0, 1.0]],
            q0=[0.0, 0.0],
            v0=[0.0, 0.0],
            max_velocity=1.0,
            max_acceleration=1.0,
            max_jerk=[1.0, 0.0],
        )
