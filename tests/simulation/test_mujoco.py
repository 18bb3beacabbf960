"""The Pinocchio plant against MuJoCo, an independent rigid-body engine, on the same URDF.

MuJoCo shares no code with Pinocchio: its own URDF parser, its own M(q), bias and sparse
forward dynamics, its own RK4 integrator. Built as :mod:`tests.mujoco_twin` describes (same
links, rotors from the SRDF, locked joints welded, no damping, friction or limits), the two
must agree to round-off:

- MuJoCo compiles the URDF's masses, centres of mass and inertias as written;
- at random states, M(q), C(q, v) v + g(q) and the forward dynamics agree to 1e-12 relative;
- a 0.5 s run of sfsmc's simulator, replaying the torques a PD law commanded in MuJoCo,
  follows MuJoCo's RK4 trajectory to the tolerance the per-state agreement implies.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sfsmc.control.controllers.controller import Controller
from sfsmc.model.robot import Robot, load_robot
from sfsmc.simulation.disturbances import NoDisturbance
from sfsmc.simulation.loop import simulate
from sfsmc.simulation.references import Sinusoid

from ..mujoco_twin import BOUND_INERTIA, MujocoTwin, build_twin, link_inertias, rotor_armature

#: Relative agreement asked of M, the bias and the acceleration at one state.
RELATIVE = 1e-12

#: UR5 rotors (example-robot-data's ur5.srdf has none): rotor inertia [kg m^2] and gear ratio
#: per joint, the gears unequal so armature = mass x gear^2 is told from mass x gear.
UR5_ROTORS = {
    "shoulder_pan_joint": (3.0e-5, 101.0),
    "shoulder_lift_joint": (3.0e-5, 101.0),
    "elbow_joint": (3.0e-5, 101.0),
    "wrist_1_joint": (1.0e-5, 50.0),
    "wrist_2_joint": (1.0e-5, 50.0),
    "wrist_3_joint": (1.0e-5, 50.0),
}

#: Panda with its elbow locked too: joint 4's range [-3.07, -0.07] rad excludes 0, so the
#: Robot welds it at -0.0698 rad, and the MuJoCo model must fold that angle into the origin.
PANDA_ELBOW_LOCKED = ("panda_finger_joint1", "panda_finger_joint2", "panda_joint4")

CASES = ("paper_2dof", "ur5", "panda", "z1", "xarm7", "ur5_with_rotors", "panda_elbow_locked")
CLOSED_LOOP_ROBOTS = ("paper_2dof", "ur5", "panda", "z1", "xarm7")

_built: dict[str, tuple[Robot, MujocoTwin]] = {}


def robot_and_twin(case: str, tmp_path_factory: pytest.TempPathFactory) -> tuple[Robot, MujocoTwin]:
    """The Robot of ``case`` and its MuJoCo model, built once per session."""
    if case not in _built:
        if case == "ur5_with_rotors":
            srdf = tmp_path_factory.mktemp("srdf") / "ur5_rotors.srdf"
            rows = "".join(
                f'<joint name="{name}" mass="{mass}" gear_ratio="{gear}"/>'
                for name, (mass, gear) in UR5_ROTORS.items()
            )
            srdf.write_text(f'<robot name="ur5"><rotor_params>{rows}</rotor_params></robot>')
            robot = load_robot("ur5", srdf=srdf)
        elif case == "panda_elbow_locked":
            robot = load_robot("panda", lock=PANDA_ELBOW_LOCKED)
        else:
            robot = load_robot(case)
        _built[case] = (robot, build_twin(robot))
    return _built[case]


def random_state(robot: Robot, rng: np.random.Generator):
    """Positions within the limits [rad], velocities [rad/s], torques [N m]."""
    q = rng.uniform(robot.lower, robot.upper)
    return q, rng.uniform(-3.0, 3.0, robot.nv), rng.uniform(-20.0, 20.0, robot.nv)


@pytest.mark.parametrize("case", CASES)
def test_mujoco_compiles_the_urdf_as_written(case, tmp_path_factory):
    robot, twin = robot_and_twin(case, tmp_path_factory)
    model = twin.model
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)}
    assert names == set(robot.joint_names)  # locked joints welded, nothing else moves
    assert model.nv == robot.nv
    for link, (mass, com, inertia) in link_inertias(twin.urdf).items():
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
        assert body >= 0, link
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, model.body_iquat[body])
        rotation = rotation.reshape(3, 3)
        compiled = rotation @ np.diag(model.body_inertia[body]) @ rotation.T
        assert model.body_mass[body] == mass, link  # boundmass = 0 left it alone
        assert np.allclose(model.body_ipos[body], com, rtol=0, atol=1e-15), link
        # balanceinertia off: the tensor is only diagonalised (round-off) or bounded below
        scale = np.abs(inertia).max()
        assert np.abs(compiled - inertia).max() <= max(1e-13 * scale, BOUND_INERTIA), link
    rotors = rotor_armature(robot.source.srdf.read_text()) if robot.source.srdf else {}
    for joint, info in zip(robot.joint_names, robot.joints, strict=True):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        dof = model.jnt_dofadr[jid]
        kind = (
            mujoco.mjtJoint.mjJNT_SLIDE if info.kind == "prismatic" else mujoco.mjtJoint.mjJNT_HINGE
        )
        assert model.jnt_type[jid] == kind
        assert model.dof_armature[dof] == pytest.approx(rotors.get(joint, 0.0), rel=1e-15)
        assert np.all(model.dof_damping[dof] == 0) and model.dof_frictionloss[dof] == 0
    assert np.array_equal(model.opt.gravity, robot.gravity)
    if case == "ur5_with_rotors":
        assert np.allclose(sorted(set(model.dof_armature)), [0.025, 0.30603])


@pytest.mark.parametrize("case", CASES)
def test_mass_matrix_bias_and_forward_dynamics_match_mujoco(case, tmp_path_factory):
    robot, twin = robot_and_twin(case, tmp_path_factory)
    rng = np.random.default_rng(sum(map(ord, case)))
    for _ in range(20):
        q, v, tau = random_state(robot, rng)
        mass, bias, acceleration = twin.dynamics(q, v, tau)
        expected_mass = robot.mass_matrix(q)
        expected_bias = robot.nonlinear_effects(q, v)
        expected_acceleration = robot.forward_dynamics(q, v, tau)
        norm = np.linalg.norm
        assert norm(mass - expected_mass, 2) <= RELATIVE * norm(expected_mass, 2)
        assert norm(bias - expected_bias) <= RELATIVE * norm(expected_bias)
        assert norm(acceleration - expected_acceleration) <= RELATIVE * norm(expected_acceleration)


class ReplayTorques(Controller):
    """Returns the k-th recorded torque at the k-th sample t = k dt, whatever the state."""

    def __init__(self, torques: np.ndarray, dt: float) -> None:
        self.torques, self.dt = torques, dt

    def __call__(self, t, q, v, reference):
        return self.torques[round(t / self.dt)]


def run_pd_in_mujoco(robot: Robot, twin: MujocoTwin, dt: float, duration: float, seed: int):
    """A PD law tracking a 1 Hz sinusoid, sampled every ``dt`` on MuJoCo's RK4 plant.

    Returns the initial state, the reference, and per sample k: q_k, the torque held over
    [t_k, t_k + dt) and MuJoCo's acceleration at (q_k, v_k, torque_k).
    """
    rng = np.random.default_rng(seed)
    q0 = robot.lower + (robot.upper - robot.lower) * rng.uniform(0.3, 0.7, robot.nv)
    v0 = rng.uniform(-0.5, 0.5, robot.nv)
    reference = Sinusoid(q0, 0.3, 1.0, rng.uniform(0.0, 2 * np.pi, robot.nv))
    steps, substeps = round(duration / dt), round(dt / twin.model.opt.timestep)
    q_d, v_d, _ = reference.evaluate(np.arange(steps + 1) * dt)
    inertia = np.diag(twin.dynamics(q0, v0, np.zeros(robot.nv))[0])
    omega = 2 * np.pi * 3.0  # closed-loop bandwidth [rad/s]
    kp, kd = inertia * omega**2, inertia * 2 * omega
    qs, torques = np.empty((steps + 1, robot.nv)), np.empty((steps + 1, robot.nv))
    accelerations = np.empty((steps + 1, robot.nv))
    twin.set_state(q0, v0)
    data, dofs = twin.data, twin.dof_index
    for k in range(steps + 1):
        q, v = data.qpos[twin.qpos_index].copy(), data.qvel[dofs].copy()
        qs[k] = q
        torques[k] = kp * (q_d[k] - q) + kd * (v_d[k] - v)
        data.qfrc_applied[dofs] = torques[k]
        mujoco.mj_forward(twin.model, data)
        accelerations[k] = data.qacc[dofs]
        if k < steps:
            for _ in range(substeps):
                mujoco.mj_step(twin.model, data)
    return q0, v0, reference, qs, torques, accelerations


@pytest.mark.parametrize("name", CLOSED_LOOP_ROBOTS)
def test_simulator_replaying_mujoco_torques_follows_mujoco_rk4(name, tmp_path_factory):
    """0.5 s at RK4 steps of 1e-4 s in both engines, torques held over 1 ms samples.

    Both integrate the same ODE by the same classical RK4 at the same step, so their
    truncation errors are the same and only the dynamics' disagreement is left. If every
    acceleration differs by at most eps_a = 1e-12 max_k |a_k| (what the per-state test
    asserts), then over T the positions differ by at most eps_a T^2 / 2 (the replay has no
    feedback to shrink the gap; 0.5 s is too short for the open-loop growth to matter). That
    is 1e-11 to 3e-10 rad here, far below what a first-order integrator (MuJoCo's Euler at
    the same step: 1e-4 to 3e-3 rad) or torques applied one sample late (4e-2 to 4 rad) give.
    """
    robot, twin = robot_and_twin(name, tmp_path_factory)
    dt, duration = 1e-3, 0.5
    assert twin.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert twin.model.opt.timestep == 1e-4
    q0, v0, reference, qs, torques, accelerations = run_pd_in_mujoco(
        robot, twin, dt, duration, seed=7
    )
    result = simulate(
        robot,
        ReplayTorques(torques, dt),
        reference,
        NoDisturbance(robot.nv),
        q0,
        v0,
        dt=dt,
        substeps=round(dt / twin.model.opt.timestep),
        duration=duration,
    )
    assert np.array_equal(result.tau, torques)
    assert np.abs(qs - q0).max() > 0.2  # the arm really moved [rad]
    tolerance = RELATIVE * np.linalg.norm(accelerations, axis=1).max() * duration**2 / 2
    assert np.abs(result.q - qs).max() <= tolerance
