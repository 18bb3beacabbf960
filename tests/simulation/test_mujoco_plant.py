"""The MuJoCo plant (``[plant] engine = "mujoco"``) against the Pinocchio plant.

With no effect the two engines integrate the same rigid bodies by the same classical RK4 at the
same step (dt / substeps), so an open-loop replay of recorded torques must agree to round-off
grown over the run: within 1e-9 rad over 2 s on paper_2dof, UR5 and Panda. In closed loop the
two part where the plants differ: MuJoCo holds the disturbance over each plant step at its
midpoint value, the Pinocchio plant evaluates it at each RK4 stage; the default case's IAE must
still agree within 1 %. A joint-order or joint-name mismatch between the two models is an error.
"""

from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from sfsmc.cases.case import design_case, simulate_case  # noqa: E402
from sfsmc.cases.plan import build_plan  # noqa: E402
from sfsmc.control.controllers.controller import Controller  # noqa: E402
from sfsmc.exceptions import ModelFileError  # noqa: E402
from sfsmc.plant_settings import PlantSettings  # noqa: E402
from sfsmc.simulation.disturbances import NoDisturbance  # noqa: E402
from sfsmc.simulation.loop import simulate  # noqa: E402
from sfsmc.simulation.mujoco_plant import _joint_maps, build_mujoco_model  # noqa: E402

MUJOCO = PlantSettings(engine="mujoco")


class Replay(Controller):
    """The k-th recorded torque at sample k, whatever the state (open loop)."""

    def __init__(self, torques: np.ndarray, dt: float) -> None:
        self.torques, self.dt = torques, dt

    def __call__(self, t, q, v, reference):
        return self.torques[round(t / self.dt)]


@pytest.mark.parametrize("name", ["paper_2dof", "ur5", "panda"])
def test_an_open_loop_replay_agrees_within_1e9_rad_over_2_s(name):
    """The torques of the default move, tracked from its start, replayed open loop on both
    engines. (From the default case's start 0.75 rad off, the saturated reaching torques swing
    Panda's open loop so that round-off grows to 7.5e-8 rad in 2 s on either engine: the
    engines agree, the unstable open loop magnifies their last bits.)"""
    plan = build_plan(name, duration=2.0)
    case, sim = plan.cases[0], plan.simulation
    q0, v0 = plan.reference.evaluate(0.0)[0], case.v0
    law = design_case(plan, case).controller()
    options = dict(dt=sim.dt, substeps=sim.substeps, duration=sim.duration)
    still = NoDisturbance(plan.robot.nv)
    recorded = simulate(plan.robot, law, plan.reference, still, q0, v0, **options)
    replay = Replay(recorded.tau, sim.dt)
    pinocchio = simulate(plan.robot, replay, plan.reference, still, q0, v0, **options)
    on_mujoco = simulate(plan.robot, replay, plan.reference, still, q0, v0, plant=MUJOCO, **options)
    assert np.abs(pinocchio.q - pinocchio.q[0]).max() > 0.3  # the arm really moved [rad]
    assert np.abs(on_mujoco.q - pinocchio.q).max() <= 1e-9


@pytest.mark.parametrize("name", ["paper_2dof", "ur5", "panda"])
def test_the_default_case_closed_loop_iae_agrees_within_1_percent(name):
    plan = build_plan(name)
    case = plan.cases[0]
    law = design_case(plan, case)
    delta = case.gains.delta
    _, on_pinocchio = simulate_case(plan, law.controller(), case.q0, case.v0, delta=delta)
    mujoco_plan = plan.replace(plant_settings=MUJOCO)
    _, on_mujoco = simulate_case(mujoco_plan, law.controller(), case.q0, case.v0, delta=delta)
    assert on_mujoco.iae == pytest.approx(on_pinocchio.iae, rel=0.01)
    assert max(on_mujoco.final_abs_error) < 1e-3


def test_every_smooth_effect_agrees_between_the_engines():
    """Lag (MuJoCo's filter actuator), damping and viscous friction (its joint damping),
    armature, and a payload 0.1 m beyond UR5's flange (a point mass on a child body of
    ``tool0``): an open-loop replay of 1 s agrees to round-off."""
    plan = build_plan("ur5", duration=1.0)
    robot = plan.robot
    q0 = np.array([0.3, -1.0, 1.2, -0.5, 0.4, 0.2])
    scale = np.array([1, 1, 1, 0.2, 0.2, 0.2])
    torques = (
        robot.gravity_torque(q0) + np.random.default_rng(3).uniform(-15, 15, (1001, 6)) * scale
    )
    spec = (
        "actuator_lag=[0.002,0.002,0.002,0,0.001,0.001],viscous_friction=0.5,damping=0.2,"
        "armature=0.01,payload=1,payload_link=tool0,payload_offset=[0,0,0.1]"
    )
    runs = {}
    for engine in ("pinocchio", "mujoco"):
        runs[engine] = simulate(
            robot,
            Replay(torques, 1e-3),
            plan.reference,
            NoDisturbance(6),
            q0,
            dt=1e-3,
            substeps=2,
            duration=1.0,
            plant=PlantSettings.from_option(f"engine={engine},{spec}"),
        )
    assert np.abs(runs["pinocchio"].q - q0).max() > 0.5
    assert np.abs(runs["mujoco"].q - runs["pinocchio"].q).max() <= 1e-9


def test_friction_on_mujoco_is_its_frictionloss_and_breaks_away_with_pinocchio():
    plan = build_plan("ur5", duration=0.5)
    robot = plan.robot
    q0 = np.array([0.3, -1.0, 1.2, -0.5, 0.4, 0.2])
    coulomb = np.array([7.5, 7.5, 7.5, 1.4, 1.4, 1.4])
    signs = np.array([1, -1, 1, -1, 1, -1])
    built = build_mujoco_model(robot, None)
    assert not np.any(built.model.dof_frictionloss)
    results = {}
    for engine in ("pinocchio", "mujoco"):
        plant = PlantSettings(engine=engine, coulomb_friction=tuple(coulomb))
        torque = robot.gravity_torque(q0) + 1.1 * signs * coulomb
        results[engine] = simulate(
            robot,
            Replay(np.repeat(torque[None], 501, axis=0), 1e-3),
            plan.reference,
            NoDisturbance(6),
            q0,
            dt=1e-3,
            substeps=2,
            duration=0.5,
            plant=plant,
        )
    moved = results["pinocchio"].q[-1] - q0
    assert np.all(np.sign(moved) == signs) and np.abs(moved).min() > 1e-2
    # the same breakaway in both engines, to MuJoCo's soft friction constraint
    assert np.abs(results["mujoco"].q - results["pinocchio"].q).max() < 1e-3


def test_a_joint_order_or_name_mismatch_is_an_error():
    plan = build_plan("ur5", duration=0.1)
    built = build_mujoco_model(plan.robot, None)
    names = list(plan.robot.joint_names)
    source = plan.robot.source
    swapped = SimpleNamespace(joint_names=tuple([names[1], names[0], *names[2:]]), source=source)
    with pytest.raises(ModelFileError, match="joint-order mismatch"):
        _joint_maps(mujoco, built.model, swapped)
    renamed = SimpleNamespace(joint_names=tuple(["pan", *names[1:]]), source=source)
    with pytest.raises(ModelFileError, match="differ from the robot's"):
        _joint_maps(mujoco, built.model, renamed)


def test_without_mujoco_the_engine_is_a_one_line_install_hint(tmp_path):
    code = (
        "import sys; sys.modules['mujoco'] = None\n"
        "from sfsmc.cli import main\n"
        "sys.exit(main(['track', 'paper_2dof', '--plant', 'engine=mujoco', '--duration', "
        f"'0.01', '--out', {str(tmp_path / 'run')!r}]))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == (
        'sfsmc: error: plant.engine = "mujoco" needs MuJoCo, which is an extra: '
        'pip install "sfsmc[mujoco]"'
    )
    assert not (tmp_path / "run").exists()
