"""Batched closed loops: the same runs as one-at-a-time simulate(), divergence, plant draws."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from sfsmc.cases.metrics import compute_metrics
from sfsmc.cases.plan import build_plan
from sfsmc.control.design import design
from sfsmc.control.switching import unit_direction
from sfsmc.exceptions import ScenarioError, SimulationError
from sfsmc.model.dynamics import Dynamics, has_parallel_dynamics
from sfsmc.model.robot import load_robot
from sfsmc.model.uncertainty import scale_link_inertias
from sfsmc.simulation.batch import scale_model_masses, simulate_batch
from sfsmc.simulation.loop import simulate

BACKENDS = ["loop", "parallel"] if has_parallel_dynamics() else ["loop"]


def _loop(name: str, form: str = "auto", discretization: str = "implicit", effort=None, **gains):
    plan = build_plan(name)
    case = plan.cases[0]
    controller = design(
        plan.robot,
        dataclasses.replace(case.gains, **gains),
        form=form,
        discretization=discretization,
        effort=effort,
        disturbance_bound=plan.disturbance.bound,
        samples=256,
    ).controller()
    return plan, controller


def _states(robot, count: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    span = robot.upper - robot.lower
    q0 = rng.uniform(robot.lower + 0.2 * span, robot.upper - 0.2 * span, (count, robot.nv))
    return q0, rng.uniform(-1.0, 1.0, (count, robot.nv))


def _assert_same_run(batch, b, single, metrics=None):
    other = batch.simulation_result(b)
    for name in ("q", "v", "tau", "tau_commanded", "e", "S"):
        np.testing.assert_allclose(getattr(other, name), getattr(single, name), rtol=0, atol=1e-9)
    if metrics is not None:
        assert batch.settling_time_delta[b] == metrics.settling_time_delta
        assert batch.settling_time_tolerance[b] == metrics.settling_time_tolerance
        assert batch.reaching_time[b] == metrics.reaching_time
        assert batch.saturated_fraction[b] == metrics.saturated_fraction
        np.testing.assert_allclose(batch.max_abs_torque[b], metrics.max_abs_torque, atol=1e-9)
        np.testing.assert_allclose(batch.max_abs_error[b], metrics.max_abs_error, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_batch_equals_simulate_paper_form(backend):
    plan, controller = _loop("paper_2dof", form="paper")
    robot = plan.robot
    q0, v0 = _states(robot, 3)
    kwargs = {"duration": 0.6, "tolerance": 0.05}
    batch = simulate_batch(
        robot,
        controller,
        plan.reference,
        plan.disturbance,
        q0,
        v0,
        record=True,
        backend=backend,
        **kwargs,
    )
    assert not batch.diverged.any()
    for b in range(3):
        single = simulate(
            robot,
            controller,
            plan.reference,
            plan.disturbance,
            q0[b],
            v0[b],
            duration=kwargs["duration"],
        )
        metrics = compute_metrics(single, robot, delta=0.3, tolerance=0.05)
        _assert_same_run(batch, b, single, metrics)


def test_batch_equals_simulate_inertia_shaped_unit_switching_with_effort_limits():
    robot = load_robot("paper_2dof")  # the law knows the box the loop clips to (no windup)
    plan, controller = _loop(
        "paper_2dof", form="inertia_shaped", effort=robot.effort_limit, switching="unit"
    )
    robot = plan.robot
    q0, v0 = _states(robot, 2, seed=1)
    q0[0] = [-3.0, 2.5]  # far away: the command exceeds the 200 N m effort limit
    batch = simulate_batch(
        robot,
        controller,
        plan.reference,
        plan.disturbance,
        q0,
        v0,
        duration=0.4,
        effort_limits=True,
        record=True,
    )
    # the law saturates its own correction: the command stays in the box, the law says so
    assert not batch.over_effort.any() and batch.saturated_fraction[0] > 0
    assert np.all(np.abs(batch.trajectories["tau_commanded"]) <= robot.effort_limit + 1e-9)
    for b in range(2):
        single = simulate(
            robot,
            controller,
            plan.reference,
            plan.disturbance,
            q0[b],
            v0[b],
            duration=0.4,
            effort_limits=True,
        )
        _assert_same_run(batch, b, single, compute_metrics(single, robot, delta=0.3))


def test_batch_equals_simulate_on_ur5_inertia_shaped():
    plan, controller = _loop("ur5")
    assert controller.form == "inertia_shaped"
    rng = np.random.default_rng(2)  # near the start: far away the 1 kHz loop diverges on UR5
    q0 = plan.cases[0].q0 + rng.uniform(-0.3, 0.3, (2, plan.robot.nv))
    v0 = rng.uniform(-0.5, 0.5, (2, plan.robot.nv))
    args = (plan.robot, controller, plan.reference, plan.disturbance)
    batch = simulate_batch(*args, q0, v0, duration=0.15, record=True)
    for b in range(2):
        _assert_same_run(batch, b, simulate(*args, q0[b], v0[b], duration=0.15))


def test_a_diverging_run_is_recorded_and_the_others_go_on():
    plan, controller = _loop("paper_2dof", form="paper", discretization="explicit", k1=1e5)
    robot = plan.robot
    args = (robot, controller, plan.reference, plan.disturbance)
    # on the reference S stays small and the huge K1 harmless; far from it the sampled loop blows up
    q0 = np.array([plan.reference.evaluate(0.0)[0], [2.5, -2.5]])
    with pytest.raises(SimulationError):
        simulate(*args, q0[1], duration=0.3)
    batch = simulate_batch(*args, q0, duration=0.3, record=True)
    assert batch.diverged.tolist() == [False, True]
    assert 0 < batch.diverged_at[1] <= 0.3 and "diverged" in batch.divergence[1]
    assert np.isinf(batch.settling_time_delta[1]) and np.isnan(batch.final_abs_error[1]).all()
    _assert_same_run(batch, 0, simulate(*args, q0[0], duration=0.3))


def test_scaled_model_equals_the_model_of_the_scaled_urdf(tmp_path):
    robot = load_robot("ur5")
    scaled = scale_model_masses(robot.model, 1.07)
    urdf = tmp_path / "scaled.urdf"
    urdf.write_text(scale_link_inertias(robot.urdf_xml, 1.07))
    rebuilt = load_robot(urdf).model
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper)
        v, tau = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
        a = pin.aba(scaled, scaled.createData(), q, v, tau)
        b = pin.aba(rebuilt, rebuilt.createData(), q, v, tau)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)


def test_per_run_plants_equal_separate_batches():
    plan, controller = _loop("paper_2dof", form="paper")
    robot = plan.robot
    heavy = scale_model_masses(robot.model, 1.1)
    q0, v0 = _states(robot, 3, seed=3)
    args = (robot, controller, plan.reference, plan.disturbance)
    mixed = simulate_batch(*args, q0, v0, plants=[robot.model, heavy, robot.model], duration=0.3)
    alone = simulate_batch(*args, q0[1:2], v0[1:2], plants=heavy, duration=0.3)
    nominal = simulate_batch(*args, q0[[0, 2]], v0[[0, 2]], duration=0.3)
    np.testing.assert_array_equal(mixed.max_abs_error[1], alone.max_abs_error[0])
    np.testing.assert_array_equal(mixed.max_abs_error[[0, 2]], nominal.max_abs_error)
    assert not np.array_equal(mixed.max_abs_error[1], nominal.max_abs_error[0])


def test_batch_dynamics_backends_agree_and_unit_directions_match():
    robot = load_robot("panda")
    rng = np.random.default_rng(4)
    q = rng.uniform(robot.lower, robot.upper, (5, robot.nv))
    v, tau = rng.normal(size=(5, robot.nv)), rng.normal(size=(5, robot.nv))
    results = [Dynamics(robot.model, b).aba(q, v, tau) for b in BACKENDS]
    for other in results[1:]:
        np.testing.assert_allclose(other, results[0], rtol=1e-9, atol=1e-9)
    s = np.array([[3.0, -4.0], [0.0, 0.0], [1e-300, 2e-300]])
    expected = np.array([unit_direction(row) for row in s])
    np.testing.assert_allclose(unit_direction(s), expected, rtol=1e-15, atol=0)


def test_bad_batch_input_is_one_line():
    plan, controller = _loop("paper_2dof", form="paper")
    args = (plan.robot, controller, plan.reference, plan.disturbance)
    with pytest.raises(ScenarioError, match="shape"):
        simulate_batch(*args, np.zeros(2), duration=0.01)
    with pytest.raises(ScenarioError, match="plants has 1 models"):
        simulate_batch(*args, np.zeros((2, 2)), plants=[plan.robot.model], duration=0.01)
    with pytest.raises(ScenarioError, match="backend"):
        Dynamics(plan.robot.model, "gpu")
