"""Robot loading and Pinocchio dynamics against the paper's analytic model (eqs 68-71)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sfsmc.exceptions import SfsmcWarning
from sfsmc.model.robot import load_robot
from sfsmc.model.uncertainty import Uncertainty

from ..conftest import cached_robot

R1, R2, J1, J2, G = 1.0, 0.8, 5.0, 5.0, 9.8


def paper_dynamics(q, v, m1=0.5, m2=1.5):
    """Eqs 68-71 with H4 = J2 + m2 r2^2 and the Coriolis term of readings item 8."""
    h1 = (m1 + m2) * R1**2 + m2 * R2**2 + J1
    h2 = m2 * R1 * R2
    h3 = m2 * R2**2
    h4 = J2 + m2 * R2**2
    h5 = (m1 + m2) * R1 * G
    h6 = m2 * R2 * G
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M = np.array([[h1 + 2 * h2 * c2, h3 + h2 * c2], [h3 + h2 * c2, h4]])
    Cv = np.array([-h2 * s2 * (2 * v[0] * v[1] + v[1] ** 2), h2 * s2 * v[0] ** 2])
    g = np.array([h5 * np.cos(q[0]) + h6 * np.cos(q[0] + q[1]), h6 * np.cos(q[0] + q[1])])
    return M, Cv, g


@pytest.mark.parametrize("seed", range(5))
def test_paper_arm_matches_eqs_68_to_71(paper_arm, seed):
    rng = np.random.default_rng(seed)
    q, v = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
    M, Cv, g = paper_dynamics(q, v)
    assert np.allclose(paper_arm.mass_matrix(q), M, atol=1e-10, rtol=0)
    assert np.allclose(paper_arm.gravity_torque(q), g, atol=1e-10, rtol=0)
    assert np.allclose(paper_arm.coriolis_matrix(q, v) @ v, Cv, atol=1e-10, rtol=0)
    assert np.allclose(paper_arm.nonlinear_effects(q, v), Cv + g, atol=1e-10, rtol=0)


def test_paper_nominal_model_uses_the_nominal_masses(paper_arm):
    q, v = np.array([0.4, -1.2]), np.array([0.7, 0.3])
    M, Cv, g = paper_dynamics(q, v, m1=0.4, m2=1.2)
    assert np.allclose(paper_arm.mass_matrix(q, nominal=True), M, atol=1e-10)
    assert np.allclose(paper_arm.nonlinear_effects(q, v, nominal=True), Cv + g, atol=1e-10)


def test_forward_dynamics_inverts_inverse_dynamics(paper_arm):
    q, v, a = np.array([0.1, 0.9]), np.array([-0.5, 1.5]), np.array([2.0, -1.0])
    tau = paper_arm.inverse_dynamics(q, v, a)
    assert np.allclose(paper_arm.forward_dynamics(q, v, tau), a, atol=1e-10)


def test_coriolis_matrix_makes_mdot_minus_2c_skew(paper_arm):
    q, v, h = np.array([0.3, 1.1]), np.array([0.8, -0.6]), 1e-6
    m_dot = (paper_arm.mass_matrix(q + h * v) - paper_arm.mass_matrix(q - h * v)) / (2 * h)
    n = m_dot - 2 * paper_arm.coriolis_matrix(q, v)
    assert np.allclose(n, -n.T, atol=1e-7)


def test_rotor_parameters_are_not_doubled_by_loading_twice():
    first = load_robot("paper_2dof")
    second = load_robot("paper_2dof")
    assert np.allclose(first.model.armature, [J1, J2])
    assert np.allclose(second.model.armature, [J1, J2])
    assert np.allclose(second.nominal_model.armature, [J1, J2])


def test_paper_1dof_gravity_is_1_14_cos_q():
    link = cached_robot("paper_1dof")
    for q in np.linspace(-3, 3, 7):
        assert link.gravity_torque(np.array([q]))[0] == pytest.approx(1.14 * np.cos(q), abs=1e-6)


def test_gravity_override(paper_arm):
    flat = load_robot("paper_2dof", gravity=[0, 0, 0])
    assert np.allclose(flat.gravity_torque(np.array([0.2, 0.3])), 0)
    assert np.allclose(paper_arm.gravity, [0, 0, -9.8])
    assert np.allclose(cached_robot("ur5").gravity, [0, 0, -9.81])


def test_panda_fingers_locked_by_default_and_kept_on_request():
    panda = cached_robot("panda")
    assert panda.nv == 7
    assert panda.locked_joints == ("panda_finger_joint1", "panda_finger_joint2")
    full = load_robot("panda", keep=["panda_finger_joint1", "panda_finger_joint2"])
    assert full.nv == 9
    assert full.joints[7].kind == "prismatic"


def test_lock_an_arm_joint():
    ur5 = load_robot("ur5", lock=["wrist_3_joint"])
    assert ur5.nv == 5 and "wrist_3_joint" not in ur5.joint_names


def test_z1_gripper_locked():
    z1 = cached_robot("z1")
    assert z1.locked_joints == ("jointGripper",) and z1.nv == 6


def test_continuous_joints_use_plain_angles():
    kinova = cached_robot("kinova")
    assert kinova.nq == 9 and kinova.nv == 6 and kinova.has_continuous_joints
    q = np.array([0.3, 2.0, 3.0, -2.5, 2.0, 1.0])
    assert np.allclose(kinova.joint_positions(kinova.configuration(q)), q)
    shifted = q.copy()
    shifted[0] += 2 * np.pi
    assert np.allclose(kinova.mass_matrix(q), kinova.mass_matrix(shifted), atol=1e-12)
    assert [j.kind for j in kinova.joints].count("continuous") == 3
    assert np.allclose(kinova.lower[0], -np.pi) and np.allclose(kinova.upper[0], np.pi)


def test_zero_effort_limit_means_no_limit_and_empty_range_warns():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pendulum = load_robot("double_pendulum")
    assert np.all(np.isinf(pendulum.effort_limit))
    assert np.allclose(pendulum.lower, -np.pi) and np.allclose(pendulum.upper, np.pi)
    messages = [str(w.message) for w in caught if issubclass(w.category, SfsmcWarning)]
    assert any("joint1" in m and "full turn" in m for m in messages)


def test_ur5_effort_limits_are_read():
    assert np.allclose(cached_robot("ur5").effort_limit, [150, 150, 150, 28, 28, 28])


def test_uniform_mass_scale_scales_inertia_matrix_without_armature():
    ur5 = load_robot("ur5", uncertainty=Uncertainty(mass_scale=0.5))
    q = np.array([0.1, -0.7, 1.2, 0.3, 0.2, 0.5])
    assert np.allclose(ur5.mass_matrix(q, nominal=True), 0.5 * ur5.mass_matrix(q), atol=1e-12)


def test_nominal_from_second_urdf(tmp_path, paper_arm):
    text = paper_arm.source.urdf.read_text().replace('value="0.5"', 'value="0.4"')
    text = text.replace('value="1.5"', 'value="1.2"')
    nominal = tmp_path / "nominal.urdf"
    nominal.write_text(text)
    arm = load_robot("paper_2dof", uncertainty=Uncertainty(nominal_urdf=nominal))
    q = np.array([0.2, 0.5])
    assert np.allclose(arm.mass_matrix(q, nominal=True), paper_dynamics(q, q, 0.4, 1.2)[0])


def test_urdf_path_with_srdf_beside_it(paper_arm):
    by_path = load_robot(paper_arm.source.urdf)
    assert by_path.name == "paper_2dof"
    assert np.allclose(by_path.model.armature, [J1, J2])
    # a path loads with the default gravity and uncertainty, not the folder's robot.toml
    assert np.allclose(by_path.gravity, [0, 0, -9.81])


def test_a_folder_without_a_robot_does_not_hide_the_robot_of_its_name(tmp_path, monkeypatch):
    """`sfsmc track ur5 --out ur5` then `sfsmc certify ur5` in the same place: the run
    directory holds no URDF, so `ur5` is still the example-robot-data arm; a folder of another
    name without a robot is refused naming what it lacks."""
    from sfsmc.exceptions import RobotNotFoundError
    from sfsmc.model.sources import resolve_robot

    monkeypatch.chdir(tmp_path)
    (tmp_path / "ur5").mkdir()
    (tmp_path / "ur5" / "summary.json").write_text("{}")
    urdf = resolve_robot("ur5").urdf
    assert urdf.is_file() and tmp_path not in urdf.parents  # example-robot-data's, not ./ur5
    (tmp_path / "my_arm").mkdir()
    with pytest.raises(RobotNotFoundError, match=r"my_arm: a robot folder needs robot.toml"):
        resolve_robot("my_arm")


def test_a_run_directory_named_like_a_scenario_does_not_hide_it(tmp_path, monkeypatch):
    from sfsmc.cases.plan import build_plan

    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper_table2").mkdir()  # `sfsmc track paper_table2 --out paper_table2`
    (tmp_path / "paper_table2" / "summary.json").write_text("{}")
    plan = build_plan("paper_table2", duration=0.1)
    assert plan.scenario is not None and plan.scenario.name == "paper_table2.toml"
