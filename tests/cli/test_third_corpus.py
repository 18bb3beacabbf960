"""The third hostile corpus (issue 22): every case handled. Bad input is one line and exit 2,
before the work; a run that did not track is exit 1 with the run written; exit 3 only for a real
internal error; nothing the user has is lost or mixed."""

from __future__ import annotations

import pytest

from sfsmc.cli import main

from .test_bad_input import urdf

MIMIC = (
    '<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><axis xyz="0 1 0"/>'
    '<limit lower="-2" upper="2" effort="10" velocity="1"/><mimic joint="j2"/></joint>'
    '<link name="l3"><inertial><origin xyz="0.3 0 0"/><mass value="0.5"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
)


def run(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def error_line(err: str) -> str:
    """The one ``sfsmc: error:`` line (warnings before it are allowed), never a traceback."""
    assert "Traceback" not in err and "internal error" not in err, err
    errors = [line for line in err.strip().splitlines() if line.startswith("sfsmc: error:")]
    assert len(errors) == 1, err
    return errors[0]


def warning_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("sfsmc: warning:")]


def bound_urdf(capsys, tmp_path, text: str, *extra: str) -> tuple[int, str, str]:
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return run(capsys, "bound", str(path), "--samples", "64", *extra)


# -- the URDF: our own checks, one line naming the element ----------------------------------------
@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (urdf(mass="1e30"), "link 'l1' has mass 1e+30 kg, out of range"),
        (urdf(iyy="1e40"), "link 'l1' has inertia iyy = 1e+40 kg m^2, out of range"),
        (
            urdf().replace('<origin xyz="0.5 0 0"/>', '<origin xyz="nan 0 0"/>'),
            "link 'l1' has a non-finite inertial origin",
        ),
        (
            urdf().replace('<parent link="l1"/>', '<origin xyz="nan 0 0"/><parent link="l1"/>'),
            "joint 'j2' origin xyz = 'nan 0 0' must be finite",
        ),
        (
            urdf().replace('<parent link="l1"/>', '<origin rpy="0 a 0"/><parent link="l1"/>'),
            "joint 'j2' origin rpy = '0 a 0' is not 3 numbers",
        ),
        (urdf().replace('axis xyz="0 1 0"', 'axis xyz="0 0 0"'), "joint 'j2' has axis xyz"),
        (urdf(mass="heavy"), "link 'l1' has mass heavy"),
        (urdf(extra=MIMIC), "joint 'j3' mimics 'j2' (<mimic>) and would be driven"),
        (
            urdf(limit1='<limit lower="0.5" upper="0.5" effort="1" velocity="1"/>'),
            None,  # locked, said in one line: see test_equal_limits_lock_the_joint
        ),
    ],
)
def test_urdf_checks_of_our_own(capsys, tmp_path, text, expected):
    status, _, err = bound_urdf(capsys, tmp_path, text)
    if expected is None:
        assert status == 0, err
        return
    line = error_line(err)
    assert status == 2 and expected in line and "robot.urdf" in line, line
    assert "urdfdom" not in line and ".cpp" not in line


def test_equal_limits_lock_the_joint(capsys, tmp_path):
    text = urdf(limit1='<limit lower="0.5" upper="0.5" effort="1" velocity="1"/>')
    status, out, err = bound_urdf(capsys, tmp_path, text, "--json")
    assert status == 0, err
    (note,) = [w for w in warning_lines(err) if "lower = upper" in w]
    assert "'j1'" in note and "locked" in note
    import json

    report = json.loads(out)
    assert report["joints"] == ["j2"] and report["locked_joints"] == ["j1"]
    status, _, err = bound_urdf(capsys, tmp_path, text, "--keep", "j1")
    assert status == 2 and "'j1' is kept but its limits are lower = upper" in error_line(err)


def test_a_mimic_joint_is_locked_with_its_leader_or_kept_on_request(capsys, tmp_path):
    text = urdf(extra=MIMIC)
    status, out, err = bound_urdf(capsys, tmp_path, text, "--lock", "j3", "--lock", "j2")
    assert status == 0, err
    status, _, err = bound_urdf(capsys, tmp_path, text, "--keep", "j3")
    assert status == 0, err
    assert any("'j3' mimics 'j2' but is kept" in w for w in warning_lines(err))
    status, _, err = bound_urdf(capsys, tmp_path, text, "--lock", "j3")
    assert status == 0, err
    assert any("'j3' mimics 'j2' but is locked while 'j2' moves" in w for w in warning_lines(err))


def test_zero_effort_is_said_not_silently_taken(capsys, tmp_path):
    text = urdf(limit1='<limit lower="-3" upper="3" effort="0" velocity="1"/>')
    status, _, err = bound_urdf(capsys, tmp_path, text)
    assert status == 0, err
    (note,) = [w for w in warning_lines(err) if "effort = 0" in w]
    assert "'j1'" in note and "no effort limit" in note
