"""Bad input: exit status 2 and one line on stderr that names the problem, never a traceback."""

from __future__ import annotations

import pytest

from sfsmc.cli import main

GOOD = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <joint name="j1" type="{type1}">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    {limit1}
  </joint>
  <link name="l1">
    <inertial><origin xyz="0.5 0 0"/><mass value="{mass}"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="{parent2}"/><child link="l2"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/>
  </joint>
  <link name="l2">
    <inertial><origin xyz="0.4 0 0"/><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  {extra}
</robot>
"""

LIMIT = '<limit lower="-3" upper="3" effort="10" velocity="1"/>'


def urdf(**changes) -> str:
    fields = dict(type1="revolute", limit1=LIMIT, mass="2.0", iyy="0.01", parent2="l1", extra="")
    fields.update(changes)
    return GOOD.format(**fields)


def bound_stderr(capsys, tmp_path, text: str | bytes, *extra: str) -> str:
    path = tmp_path / "robot.urdf"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    status = main(["bound", str(path), "--samples", "64", *extra])
    out, err = capsys.readouterr()
    assert status == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sfsmc: error:"), err
    assert "Traceback" not in err
    return lines[0]


def test_good_template_works(capsys, tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_text(urdf())
    assert main(["bound", str(path), "--samples", "64"]) == 0
    capsys.readouterr()


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("", "is empty"),
        (b"\x7fELF\x02\x01\x01\x00\x00\x00binary", "binary"),
        ("<robot name='x'><link name='a'>", "malformed XML"),
        ("<sdf version='1.6'/>", "needs <robot>"),
        (urdf(limit1=""), "revolute joint 'j1' has no position limits"),
        (urdf(limit1='<limit effort="1" velocity="1"/>'), "joint 'j1' has no position limits"),
        (urdf(type1="floating", limit1=""), "joint 'j1' is floating"),
        (urdf(type1="planar", limit1=""), "joint 'j1' is planar"),
        (urdf(type1="prismatic", limit1=""), "prismatic joint 'j1' has no position limits"),
        (urdf(parent2="base", extra=""), None),  # a branching tree is fine
        (
            urdf(
                extra='<joint name="j3" type="fixed"><parent link="base"/><child link="l2"/>'
                "</joint>"
            ),
            "link 'l2' has two parents",
        ),
        (urdf(mass="nan"), "link 'l1' has mass nan"),
        (urdf(mass="-1.0"), "link 'l1' has mass -1.0"),
        (urdf(iyy="-5"), "link 'l1' has an inertia tensor that is not positive semi-definite"),
        (urdf(limit1='<limit lower="3" upper="-3" effort="1" velocity="1"/>'), "lower <= upper"),
        (urdf(parent2="nowhere"), "names parent link 'nowhere'"),
    ],
)
def test_bad_urdf(capsys, tmp_path, text, expected):
    if expected is None:
        path = tmp_path / "robot.urdf"
        path.write_text(text)
        assert main(["bound", str(path), "--samples", "64"]) == 0
        capsys.readouterr()
        return
    line = bound_stderr(capsys, tmp_path, text)
    assert expected in line and "robot.urdf" in line


def test_singular_inertia_matrix(capsys, tmp_path):
    # l2 (moved by j2) has neither mass nor rotational inertia
    head, tail = urdf().split('<link name="l2">')
    tail = tail.replace('value="1.0"', 'value="0"').replace('"0.01"', '"0"')
    text = head + '<link name="l2">' + tail
    line = bound_stderr(capsys, tmp_path, text)
    assert "singular" in line and "j2" in line


def test_entity_bomb_is_refused_not_expanded(capsys, tmp_path):
    bomb = (
        '<?xml version="1.0"?>\n<!DOCTYPE robot [\n<!ENTITY a "aaaaaaaaaa">\n'
        + "".join(f'<!ENTITY {chr(98 + i)} "{("&" + chr(97 + i) + ";") * 10}">\n' for i in range(8))
        + ']>\n<robot name="&i;"><link name="base"/></robot>\n'
    )
    line = bound_stderr(capsys, tmp_path, bomb)
    assert "DOCTYPE" in line and "entities" in line


def test_external_entity_never_reads_a_file(capsys, tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOPSECRET")
    text = (
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{secret}">]>\n'
        + urdf().split("\n", 1)[1].replace('name="arm"', 'name="&x;"')
    )
    line = bound_stderr(capsys, tmp_path, text)
    assert "TOPSECRET" not in line and "DOCTYPE" in line


def test_missing_file(capsys, tmp_path):
    status = main(["bound", str(tmp_path / "missing.urdf")])
    err = capsys.readouterr().err
    assert status == 2 and "missing.urdf" in err and len(err.strip().splitlines()) == 1


def test_unknown_robot_name_lists_known_ones(capsys):
    status = main(["bound", "ur42"])
    err = capsys.readouterr().err
    assert status == 2 and "unknown robot 'ur42'" in err and "panda" in err


def test_gain_that_breaks_a_rule(capsys, tmp_path):
    gains = tmp_path / "g.toml"
    gains.write_text("nu1 = 0.5\n")
    status = main(["bound", "paper_2dof", "--gains", str(gains)])
    err = capsys.readouterr().err
    assert status == 2 and "nu1 = 0.5 breaks nu1 > 1" in err


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('robot = "paper_2dof"\ncolour = "red"\n', "unknown key 'colour'"),
        ('robot = "paper_2dof"\n[gains]\nkappa = 1\n', "unknown key 'kappa'"),
        ('robot = "paper_2dof"\n[uncertainty]\nscale = 1\n', "unknown key 'scale'"),
        ('robot = "paper_2dof"\n[uncertainty]\nmass_scale = { link9 = 0.5 }\n', "link 'link9'"),
        ('robot = "paper_2dof"\n[uncertainty]\nmass_scale = -1\n', "must be finite and > 0"),
        ('robot = "paper_2dof"\ngravity = [0, 0]\n', "gravity"),
        ('robot = "paper_2dof"\nseed = "x"\n', "seed"),
        ("robot = \n", "not valid TOML"),
        ("[gains]\nc1 = 1\n", "no 'robot' key"),
        ('robot = "paper_2dof"\nlock = ["elbow"]\n', "no movable joint 'elbow'"),
        ('robot = "paper_2dof"\n[gains]\nc1 = [1.0, 2.0, 3.0]\n', "c1 has 3 entries"),
    ],
)
def test_bad_scenario(capsys, tmp_path, text, expected):
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    status = main(["bound", "--scenario", str(path), "--samples", "64"])
    err = capsys.readouterr().err
    assert status == 2 and expected in err and len(err.strip().splitlines()) == 1, err


def test_bad_samples(capsys):
    assert main(["bound", "paper_2dof", "--samples", "0"]) == 2
    assert "--samples = 0" in capsys.readouterr().err


def test_rotor_params_for_an_unknown_joint(capsys, tmp_path):
    (tmp_path / "robot.srdf").write_text(
        '<robot name="arm"><rotor_params><joint name="j9" mass="1" gear_ratio="1"/>'
        "</rotor_params></robot>"
    )
    line = bound_stderr(capsys, tmp_path, urdf())
    assert "j9" in line and "robot.srdf" in line
