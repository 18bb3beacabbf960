"""T_max at the edges of what the robot allows (issue 20): starts a turn and more from the
reference on the UR arms, a continuous joint, a prismatic joint, and the headline's keys."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import sfsmc
from sfsmc.cases.plan import default_move
from sfsmc.control.design import error_ranges
from sfsmc.control.fixed_time import reaching_time_from, worst_case_time

SLIDER = """<?xml version="1.0"?>
<robot name="slider_arm">
  <link name="base"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="2.0"/></joint>
  <link name="upper"><inertial><origin xyz="0.15 0 0"/><mass value="2.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="upper"/><child link="carriage"/>
    <origin xyz="0.3 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.2" effort="100" velocity="0.5"/></joint>
  <link name="carriage"><inertial><origin xyz="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial></link>
  <joint name="wrist" type="revolute"><parent link="carriage"/><child link="hand"/>
    <origin xyz="0.05 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="10" velocity="3.0"/></joint>
  <link name="hand"><inertial><origin xyz="0.05 0 0"/><mass value="0.5"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
</robot>
"""


def _scenario(tmp_path, name, joint, q_start, r_start, r_goal, duration=10.0):
    robot = sfsmc.load_robot(name)
    start, goal, _ = default_move(robot)
    start, goal = start.copy(), goal.copy()
    start[joint], goal[joint] = r_start, r_goal
    q0 = start.copy()
    q0[joint] = q_start
    path = tmp_path / f"{name}_{joint}.toml"
    path.write_text(
        f'robot = "{name}"\n[reference]\nkind = "quintic"\nstart = {start.tolist()}\n'
        f"goal = {goal.tolist()}\nduration = 3.0\n[initial_state]\nq = {q0.tolist()}\n"
        f"[simulation]\nduration = {duration}\n"
    )
    return path


@pytest.mark.parametrize(
    ("name", "joint", "q_start", "r_start", "r_goal"),
    [
        ("ur5", 3, 6.2, -3.0, -2.6),  # wrist_1: 3.930 s against the old 3.810 s
        ("ur10", 0, 6.2, -3.0, -2.6),  # shoulder_pan: 6.092 s against the old 5.237 s
        ("ur5", 3, 6.2, -6.0, -5.6),  # 12.2 rad apart: was stopped at 1 ms as diverged
    ],
)
def test_starts_more_than_a_turn_away_settle_within_the_printed_bounds(
    tmp_path, name, joint, q_start, r_start, r_goal
):
    run = sfsmc.track(str(_scenario(tmp_path, name, joint, q_start, r_start, r_goal)))
    case = run.cases[0]
    settle = case.metrics.settling_time_delta
    assert run.tracked, run.problems()
    assert settle <= case.run_bound.T_max <= case.design.t_max
    assert case.metrics.initial_abs_error[joint] == pytest.approx(q_start - r_start)


def test_the_traversal_covers_the_whole_range_and_the_reaching_the_velocity_limits():
    ur5 = sfsmc.load_robot("ur5")
    np.testing.assert_allclose(error_ranges(ur5), ur5.upper - ur5.lower)  # unwrapped, not cut
    assert error_ranges(ur5).max() == pytest.approx(4 * np.pi)  # +-2 pi: a start and a reference
    kinova = sfsmc.load_robot("kinova")
    assert np.all(error_ranges(kinova)[kinova.continuous] == np.pi)  # the law wraps e there
    design = sfsmc.design_case(plan := sfsmc.build_plan("ur5"), plan.cases[0])
    bound = design.implicit
    assert bound.T_max == pytest.approx(bound.T_r_sampled + bound.T_s)
    assert bound.T_r_sampled == pytest.approx(bound.reaching_samples * 1e-3)
    assert bound.T_r_sampled >= bound.T_r  # the sampled law lags the flow
    assert np.all(np.isfinite(bound.s_initial))  # from the velocity limits, not a stated 100
    # from any start the reaching bound is below the flow's supremum, and tends to it
    assert bound.T_r < worst_case_time(5.0, 5.0, 0.5, 2.5)
    assert reaching_time_from(5.0, 5.0, 2.5, 0.5, 1e9) == pytest.approx(
        worst_case_time(5.0, 5.0, 0.5, 2.5), rel=1e-4
    )
    # one run's own bound never exceeds the robot's
    start = plan.reference.evaluate(0.0)
    run = design.run_bounds(plan.cases[0].q0, plan.cases[0].v0, start)
    assert run.T_max <= bound.T_max and max(run.e_initial) == pytest.approx(0.75)


def test_a_continuous_joint_goes_the_short_way_round(tmp_path):
    robot = sfsmc.load_robot("double_pendulum_continuous")
    path = tmp_path / "wrap.toml"
    path.write_text(
        'robot = "double_pendulum_continuous"\n[reference]\nkind = "quintic"\n'
        "start = [-3.0, 0.0]\ngoal = [-3.0, 0.0]\nduration = 1.0\n"
        "[initial_state]\nq = [3.0, 0.0]\n[simulation]\nduration = 3.0\n"
    )
    run = sfsmc.track(str(path))
    result, metrics = run.cases[0].result, run.cases[0].metrics
    assert robot.continuous.all()
    # 6.0 rad apart unwrapped, 0.283 the short way: the error and the motion are the short way's
    assert metrics.initial_abs_error[0] == pytest.approx(2 * math.pi - 6.0)
    assert np.abs(result.q[:, 0] - 3.0).max() < 0.5
    assert run.tracked and metrics.settling_time_delta <= run.cases[0].run_bound.T_max


def test_a_prismatic_joint_is_a_first_class_joint(tmp_path, capsys):
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(SLIDER)
    robot = sfsmc.load_robot(str(urdf))
    scale = 0.2 / (2 * math.pi)
    np.testing.assert_allclose(robot.joint_scale, [1.0, scale, 1.0])
    plan = sfsmc.build_plan(str(urdf), duration=4.0)
    start = plan.reference.evaluate(0.0)[0]
    goal = plan.reference.evaluate(10.0)[0]
    assert goal[1] != start[1]  # the default move moves it too, by 0.5 x its length per rad
    run = sfsmc.track(plan)
    metrics = run.cases[0].metrics
    delta = run.cases[0].design.gains.delta
    np.testing.assert_allclose(metrics.joint_delta, [delta, delta * scale, delta])
    assert metrics.initial_abs_error[1] == pytest.approx(2.5 * delta * scale)  # outside its ball
    assert run.tracked and metrics.settling_time_delta <= run.cases[0].run_bound.T_max
    text = str(run)
    assert "m, " in text.split("final |e_i|")[1].splitlines()[0]  # its error in m
    assert " N," in text.split("max |tau_i|")[1].splitlines()[0]  # its force in N
    # certify's initial velocities stay within its 0.5 m/s
    from sfsmc.campaign.sampling import sample_initial_states

    _, v0, _ = sample_initial_states(robot, 64, seed=0)
    assert np.abs(v0[:, 1]).max() <= 0.5 and np.abs(v0[:, 1]).max() > 0.4


def test_bound_leads_with_the_law_that_runs_and_keys_agree(capsys, tmp_path):
    from sfsmc.cli import main

    assert main(["bound", "paper_2dof", "--json", "--samples", "256"]) == 0
    bound = json.loads(capsys.readouterr().out)
    assert main(["bound", "paper_2dof", "--samples", "256"]) == 0
    text = capsys.readouterr().out
    assert text.index("T_max of the law that runs") < text.index("paper (eqs 47-48)")
    assert f"{bound['T_max']:.4f} s" in text.split("T_max of the law that runs")[1][:20]
    out = tmp_path / "run"
    argv = ["track", "paper_2dof", "--duration", "0.2", "--samples", "256", "--no-progress"]
    assert main([*argv, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["T_max"] == bound["T_max"] and summary["paper"] == bound["paper"]
    assert summary["T_max_run"] <= summary["T_max"]
