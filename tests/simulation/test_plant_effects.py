"""The plant's effects (``[plant]``): Coulomb friction's stick/slip switch at its edges (a
torque just below and just above the friction level, one joint and six coupled), damping and
lag in the compiled step against the Python one, a payload and armature against MuJoCo."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sfsmc.control.controllers.controller import Controller
from sfsmc.exceptions import ScenarioError
from sfsmc.model.robot import load_robot
from sfsmc.plant_settings import PlantSettings
from sfsmc.simulation.disturbances import NoDisturbance
from sfsmc.simulation.effects import plant_effects
from sfsmc.simulation.loop import simulate
from sfsmc.simulation.references import Quintic

#: UR5's friction of the benchmark: 5 % of each effort limit [N m].
UR5_COULOMB = (7.5, 7.5, 7.5, 1.4, 1.4, 1.4)
UR5_POSE = np.array([0.3, -1.0, 1.2, -0.5, 0.4, 0.2])


class Held(Controller):
    """A constant torque [N m], whatever the state; or a sequence, one row a sample."""

    def __init__(self, torque, dt: float = 1e-3) -> None:
        self.torque, self.dt = np.asarray(torque, dtype=float), dt

    def __call__(self, t, q, v, reference):
        return self.torque if self.torque.ndim == 1 else self.torque[round(t / self.dt)]


def run(robot, torque, q0, plant, native, monkeypatch, v0=None, duration=0.5):
    monkeypatch.setenv("SFSMC_NATIVE", "1" if native else "0")
    reference = Quintic(start=q0, goal=q0, duration=1.0)
    return simulate(
        robot,
        Held(torque),
        reference,
        NoDisturbance(robot.nv),
        q0,
        v0,
        dt=1e-3,
        substeps=2,
        duration=duration,
        plant=plant,
    )


@pytest.fixture(scope="module")
def link():
    return load_robot("paper_1dof")


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


@pytest.mark.parametrize("native", [True, False])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_joint_at_rest_stays_at_rest_just_below_the_friction_level(link, sign, native, mp):
    q0 = np.array([0.4])
    torque = link.gravity_torque(q0) + sign * (1.0 - 1e-9)  # F_c = 1 N m
    result = run(link, torque, q0, PlantSettings(coulomb_friction=1.0), native, mp)
    assert np.array_equal(result.q, np.broadcast_to(q0, result.q.shape))  # to the bit
    assert not np.any(result.v)


@pytest.mark.parametrize("native", [True, False])
def test_a_joint_breaks_away_just_above_the_friction_level(link, native, mp):
    q0 = np.array([0.4])
    excess = 1e-3  # [N m] above F_c = 1 N m
    torque = link.gravity_torque(q0) + 1.0 + excess
    result = run(link, torque, q0, PlantSettings(coulomb_friction=1.0), native, mp, duration=0.05)
    inertia = link.mass_matrix(q0)[0, 0]
    # it moves forward from the first sample, and at the rate the net torque excess gives
    assert np.all(np.diff(result.q[:, 0]) > 0)
    expected = 0.5 * excess / inertia * 0.05**2
    assert result.q[-1, 0] - q0[0] == pytest.approx(expected, rel=0.05)


@pytest.mark.parametrize("native", [True, False])
def test_six_coupled_joints_stay_at_rest_below_and_break_away_above(ur5, native, mp):
    gravity = ur5.gravity_torque(UR5_POSE)
    signs = np.array([1, -1, 1, -1, 1, -1])
    plant = PlantSettings(coulomb_friction=UR5_COULOMB)
    below = run(ur5, gravity + 0.9 * signs * UR5_COULOMB, UR5_POSE, plant, native, mp)
    assert np.array_equal(below.q, np.broadcast_to(UR5_POSE, below.q.shape))
    above = run(ur5, gravity + 1.1 * signs * UR5_COULOMB, UR5_POSE, plant, native, mp)
    moved = above.q[-1] - UR5_POSE
    assert np.all(np.abs(moved) > 1e-3) and np.all(np.sign(moved) == signs)


@pytest.mark.parametrize("native", [True, False])
def test_a_sliding_joint_stops_and_sticks_without_chattering(link, native, mp):
    q0 = np.array([0.4])
    torque = link.gravity_torque(q0) + 0.5  # below F_c = 1: friction decelerates it
    result = run(
        link, torque, q0, PlantSettings(coulomb_friction=1.0), native, mp, v0=np.array([0.01])
    )
    stopped = np.flatnonzero(result.v[:, 0] == 0.0)
    assert stopped.size and stopped[0] < 20  # 0.01 rad/s against 0.5 N m of net friction
    assert not np.any(result.v[stopped[0] :])  # and it stays stopped: no plant chatter
    assert np.all(result.q[stopped[0] :, 0] == result.q[stopped[0], 0])


def test_the_compiled_and_python_steps_agree_with_every_effect(ur5, monkeypatch):
    plant = PlantSettings(
        coulomb_friction=UR5_COULOMB,
        viscous_friction=0.5,
        damping=0.2,
        actuator_lag=4e-4,
        armature=0.01,
        payload=1.0,
        payload_link="tool0",
        payload_offset=(0.0, 0.0, 0.1),
    )
    gravity = ur5.gravity_torque(UR5_POSE)
    rng = np.random.default_rng(3)
    torques = gravity + rng.uniform(-15, 15, (501, 6)) * np.array([1, 1, 1, 0.2, 0.2, 0.2])
    compiled = run(ur5, torques, UR5_POSE, plant, True, monkeypatch)
    python = run(ur5, torques, UR5_POSE, plant, False, monkeypatch)
    assert np.abs(compiled.q - UR5_POSE).max() > 1e-2  # it moved
    assert np.abs(compiled.q - python.q).max() < 1e-10
    smooth = PlantSettings(viscous_friction=0.5, damping=0.2, actuator_lag=4e-4)
    compiled = run(ur5, torques, UR5_POSE, smooth, True, monkeypatch)
    python = run(ur5, torques, UR5_POSE, smooth, False, monkeypatch)
    assert np.array_equal(compiled.q, python.q)  # the same arithmetic: bit for bit


def test_the_lag_delays_the_torque_as_a_first_order_actuator(link, monkeypatch):
    """A step in the command from sample 1: the actuator torque rises as 1 - exp(-t/T), so the
    velocity change over the first samples is the integral of it."""
    q0 = np.array([0.4])
    gravity = link.gravity_torque(q0)
    torques = np.repeat(gravity[None], 51, axis=0)
    torques[1:] += 0.5
    lag = 0.01
    inertia = link.mass_matrix(q0)[0, 0]
    t = 0.02  # 20 samples after the step
    for native in (True, False):
        plant = PlantSettings(actuator_lag=lag)
        result = run(link, torques, q0, plant, native, monkeypatch, duration=0.05)
        expected = 0.5 / inertia * (t - lag * (1 - np.exp(-t / lag)))
        assert result.v[21, 0] == pytest.approx(expected, rel=1e-2)
        unlagged = run(link, torques, q0, PlantSettings(), native, monkeypatch, duration=0.05)
        assert unlagged.v[21, 0] == pytest.approx(0.5 / inertia * t, rel=1e-2)


def test_a_payload_and_armature_on_pinocchio_match_mujoco(ur5):
    mujoco_plant = pytest.importorskip("sfsmc.simulation.mujoco_plant")
    import mujoco

    plant = PlantSettings(armature=(0.1, 0.2, 0.3, 0.01, 0.02, 0.03), payload=1.0)
    effects = plant_effects(ur5, plant)  # the payload on the last link, at its origin
    built = mujoco_plant.build_mujoco_model(ur5, effects)
    data = built.data()
    pin_data = effects.model.createData()
    import pinocchio as pin

    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(ur5.lower, ur5.upper)
        data.qpos[built.qpos_index] = q
        mujoco.mj_forward(built.model, data)
        full = np.zeros((6, 6))
        mujoco.mj_fullM(built.model, data, full)
        expected = pin.crba(effects.model, pin_data, q)
        expected = np.triu(expected) + np.triu(expected, 1).T
        assert np.abs(full - expected).max() <= 1e-12 * np.abs(expected).max()
        bias = pin.computeGeneralizedGravity(effects.model, pin_data, q)
        assert np.abs(data.qfrc_bias[built.dof_index] - bias).max() <= 1e-11 * np.abs(bias).max()
    heavier = pin.crba(effects.model, pin_data, UR5_POSE)
    assert heavier[5, 5] > ur5.mass_matrix(UR5_POSE)[5, 5] + 0.029  # armature 0.03 on joint 6


def test_bad_plant_settings_are_one_line_errors(ur5):
    with pytest.raises(ScenarioError, match="unknown key 'friction'"):
        PlantSettings.from_option("friction=2")
    with pytest.raises(
        ScenarioError, match=re.escape("plant.coulomb_friction = -1 must be finite and >= 0")
    ):
        PlantSettings(coulomb_friction=-1.0)
    with pytest.raises(ScenarioError, match="has 2 values; the robot has 6 joints"):
        plant_effects(ur5, PlantSettings(viscous_friction=(1.0, 2.0)))
    with pytest.raises(ScenarioError, match="payload_link = 'gripper' is not a link of ur5"):
        plant_effects(ur5, PlantSettings(payload=1.0, payload_link="gripper"))
    with pytest.raises(ScenarioError, match="engine = 'bullet' is not one of pinocchio, mujoco"):
        PlantSettings.from_option("engine=bullet")
    with pytest.raises(ScenarioError, match="place a payload: give payload"):
        PlantSettings.from_option("payload_offset=[0,0,0.1]")
    parsed = PlantSettings.from_option("coulomb_friction=[1,2,3,4,5,6],payload=1,engine=mujoco")
    assert parsed.coulomb_friction == (1, 2, 3, 4, 5, 6) and parsed.engine == "mujoco"


@pytest.fixture
def mp(monkeypatch):
    return monkeypatch
