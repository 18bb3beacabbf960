"""MJCF input: a MuJoCo XML file works wherever a URDF does, with the same bad-input guarantees.

The MJCF here is MuJoCo's own export of UR5 (``MjSpec.to_xml`` of example-robot-data's URDF,
made by MuJoCo, not by us): Pinocchio's MJCF parser gives the law's model and MuJoCo the plant,
and the two must agree on M(q) and g(q) to round-off.
"""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from sfsmc.cli import main  # noqa: E402
from sfsmc.model.robot import load_robot  # noqa: E402
from sfsmc.simulation.mujoco_plant import build_mujoco_model, mujoco_spec  # noqa: E402


@pytest.fixture(scope="module")
def ur5_mjcf(tmp_path_factory):
    """UR5 as MuJoCo writes it in MJCF (meshes stripped, rotor-free)."""
    spec, _ = mujoco_spec(load_robot("ur5"))
    spec.compile()
    path = tmp_path_factory.mktemp("mjcf") / "ur5.xml"
    path.write_text(spec.to_xml())
    return path


def test_an_mjcf_robot_matches_mujoco_on_the_same_file(ur5_mjcf):
    robot = load_robot(ur5_mjcf)
    assert robot.source.mjcf and robot.nv == 6
    assert list(robot.effort_limit) == [150, 150, 150, 28, 28, 28]  # actuatorfrcrange
    built = build_mujoco_model(robot, None)
    data = built.data()
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = rng.uniform(robot.lower, robot.upper)
        data.qpos[built.qpos_index] = q
        mujoco.mj_forward(built.model, data)
        full = np.zeros((6, 6))
        mujoco.mj_fullM(built.model, data, full)
        mass = robot.mass_matrix(q)
        assert np.abs(full - mass).max() <= 1e-12 * np.abs(mass).max()
        gravity = robot.gravity_torque(q)
        assert np.abs(data.qfrc_bias[built.dof_index] - gravity).max() <= 1e-12 * 100
    nominal = robot.mass_matrix(q, nominal=True)
    assert np.allclose(nominal, 0.8 * mass, rtol=1e-12)  # the default 0.8 x every link


@pytest.mark.parametrize("engine", ["pinocchio", "mujoco"])
def test_track_runs_an_mjcf_file_on_both_engines(ur5_mjcf, tmp_path, engine, capsys):
    out = tmp_path / "run"
    plant = ["--plant", f"engine={engine}"]
    status = main(
        ["track", str(ur5_mjcf), "--duration", "0.3", "--out", str(out), "--no-progress", *plant]
    )
    assert status == 0
    assert (out / "summary.json").is_file()
    assert f"plant: {engine}" in capsys.readouterr().out or engine == "pinocchio"


BAD = {
    "entity": (
        '<!DOCTYPE m [<!ENTITY x "y">]><mujoco><worldbody/></mujoco>',
        "declares entities",
    ),
    "malformed": ("<mujoco><worldbody>", "malformed XML"),
    "free": (
        '<mujoco><worldbody><body name="b"><freejoint/><inertial pos="0 0 0" mass="1" '
        'diaginertia="1 1 1"/></body></worldbody></mujoco>',
        "a <freejoint>; sfsmc controls fixed-base arms only",
    ),
    "ball": (
        '<mujoco><worldbody><body name="b"><joint name="j" type="ball"/><inertial pos="0 0 0" '
        'mass="1" diaginertia="1 1 1"/></body></worldbody></mujoco>',
        "joint 'j' is ball",
    ),
    "include": ('<mujoco><include file="arm.xml"/><worldbody/></mujoco>', "<include>"),
    "mass": (
        '<mujoco><worldbody><body name="b"><joint name="j"/><inertial pos="0 0 0" mass="-1" '
        'diaginertia="1 1 1"/></body></worldbody></mujoco>',
        "body 'b' has mass -1.0",
    ),
    "nojoint": ("<mujoco><worldbody><body name='b'/></worldbody></mujoco>", "no hinge or slide"),
    "slide": (
        '<mujoco><worldbody><body name="b"><joint name="j" type="slide"/><inertial pos="0 0 0" '
        'mass="1" diaginertia="1 1 1"/></body></worldbody></mujoco>',
        "slide joint 'j' has no range",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_mjcf_file_is_one_line_and_status_2(case, tmp_path, capsys):
    text, expected = BAD[case]
    path = tmp_path / f"{case}.xml"
    path.write_text(text)
    status = main(["bound", str(path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert err[-1].startswith(f"sfsmc: error: {path}") and expected in err[-1], err


def test_an_mjcf_file_scaled_by_a_mass_draw_is_that_plant(ur5_mjcf, tmp_path):
    """What certify's worst_case.toml writes for a drawn MJCF plant (worst_plant.xml)."""
    from sfsmc.model.uncertainty import scale_mjcf_inertias

    path = tmp_path / "worst_plant.xml"
    path.write_text(scale_mjcf_inertias(ur5_mjcf.read_text(), 1.07))
    robot, drawn = load_robot(ur5_mjcf), load_robot(path)
    q = robot.lower + 0.3 * (robot.upper - robot.lower)
    assert drawn.source.mjcf
    assert np.allclose(drawn.mass_matrix(q), 1.07 * robot.mass_matrix(q), rtol=1e-12)
