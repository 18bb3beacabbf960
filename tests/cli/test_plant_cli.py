"""``--plant`` and ``[plant]`` end to end: track, compare (one law on several plants), certify
(--plant-draws), and the one-line refusals before any work."""

from __future__ import annotations

import json

import pytest

from sfsmc.cases.plan import build_plan
from sfsmc.cli import main
from sfsmc.plant_settings import PlantSettings


def test_track_on_a_plant_with_friction_says_so(tmp_path, capsys):
    out = tmp_path / "run"
    status = main(
        [
            "track",
            "paper_2dof",
            "--duration",
            "0.3",
            "--out",
            str(out),
            "--no-progress",
            "--plant",
            "coulomb_friction=[5,2],viscous_friction=0.5",
        ]
    )
    captured = capsys.readouterr()
    assert status == 0
    assert "plant: pinocchio, coulomb_friction [5, 2] N m, viscous_friction 0.5" in captured.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plant"]["coulomb_friction"] == [5.0, 2.0]
    assert "outside the design's a0" in captured.err  # the bounds did not see it


@pytest.mark.parametrize(
    ("plant", "message"),
    [
        ("friction=1", "--plant: unknown key 'friction'"),
        ("viscous_friction=[1,2,3]", "plant.viscous_friction has 3 values; the robot has 2"),
        ("actuator_lag=0.02", "plant.actuator_lag = 0.02 s is above 0.005 s"),
        ("payload=1,payload_link=hand", "plant.payload_link = 'hand' is not a link"),
        ("damping=-1", "--plant.damping = -1 must be finite and >= 0"),
    ],
)
def test_a_bad_plant_is_one_line_before_any_work(plant, message, tmp_path, capsys):
    out = tmp_path / "run"
    status = main(["track", "paper_2dof", "--out", str(out), "--plant", plant])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and message in err[-1] and len(err) == 1, err
    assert not out.exists()


def test_a_scenario_plant_table_and_the_option_over_it(tmp_path):
    scenario = tmp_path / "arm.toml"
    scenario.write_text(
        'robot = "paper_2dof"\n[plant]\nengine = "pinocchio"\ncoulomb_friction = 1.0\n'
        "payload = 0.5\n"
    )
    plan = build_plan(scenario, duration=0.1)
    assert plan.plant_settings == PlantSettings(coulomb_friction=1.0, payload=0.5)
    plan = build_plan(scenario, duration=0.1, plant="coulomb_friction=2")
    assert plan.plant_settings.coulomb_friction == 2.0 and plan.plant_settings.payload == 0.5
    assert build_plan(plan.rebuild["target"], **_rebuild(plan)).plant_settings == (
        plan.plant_settings
    )


def _rebuild(plan):
    spec = dict(plan.rebuild)
    spec.pop("target")
    return spec


def test_compare_puts_one_law_on_both_engines(tmp_path, capsys):
    pytest.importorskip("mujoco")
    out = tmp_path / "cmp"
    status = main(
        [
            "compare",
            "paper_2dof",
            "--duration",
            "0.5",
            "--out",
            str(out),
            "--no-progress",
            "--plant",
            "engine=mujoco",
        ]
    )
    lines = capsys.readouterr().out.splitlines()
    assert status == 0
    rows = {line.split()[0]: line.split() for line in lines if line.startswith(("pino", "mujo"))}
    assert set(rows) == {"pinocchio", "mujoco"}
    assert rows["pinocchio"][1] == rows["mujoco"][1]  # the same IAE to 5 digits
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controllers"]["mujoco"]["plant"]["engine"] == "mujoco"
    assert (out / "trajectory-mujoco.npz").is_file()


def test_compare_with_and_without_an_effect(tmp_path, capsys):
    out = tmp_path / "cmp"
    status = main(
        [
            "compare",
            "paper_2dof",
            "--duration",
            "0.5",
            "--out",
            str(out),
            "--no-progress",
            "--plant",
            "payload=2",
        ]
    )
    captured = capsys.readouterr()
    assert status == 0
    labels = [line.split()[0] for line in captured.out.splitlines() if line.startswith("pino")]
    assert labels == ["pinocchio", "pinocchio+payload"]
    assert "[pinocchio+payload] plant: the payload's gravity" in captured.err


def test_certify_draws_plants_and_the_worst_case_replays_its_plant(tmp_path, capsys):
    out = tmp_path / "cert"
    status = main(
        [
            "certify",
            "paper_2dof",
            "--initial-states",
            "2",
            "--duration",
            "0.5",
            "--workers",
            "1",
            "--plant",
            "viscous_friction=4,payload=1",
            "--plant-draws",
            "3",
            "--no-progress",
            "--out",
            str(out),
            "--json",
        ]
    )
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert status in (0, 1)
    assert summary["runs"] == 6 and summary["plant_draws"] == 3
    assert "the payload's gravity up to" in captured.err  # the bounds did not see it
    drawn = [p["viscous_friction"] for p in summary["plants"]]
    assert drawn[0] == 4.0 and all(0 <= x <= 4.0 for x in drawn) and len(set(drawn)) == 3
    worst = (out / "worst_case.toml").read_text()
    assert "[plant]" in worst
    plan = build_plan(out / "worst_case.toml")
    assert plan.plant_settings.to_dict() == summary["worst_initial_state"]["plant"]


def test_certify_plant_draws_need_a_declared_effect(tmp_path, capsys):
    status = main(
        [
            "certify",
            "paper_2dof",
            "--initial-states",
            "2",
            "--plant-draws",
            "2",
            "--out",
            str(tmp_path / "c"),
        ]
    )
    err = capsys.readouterr().err
    assert status == 2 and "--plant-draws = 2 samples the declared plant effects" in err


@pytest.mark.parametrize("robot", ["ur5", "paper_2dof"])
def test_compare_of_a_robot_without_plants_says_what_compare_takes(capsys, robot):
    assert main(["compare", robot]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"sfsmc: error: {robot} is a robot:"), err
    assert "[[controllers]]" in err[0] and f"sfsmc compare {robot} --plant" in err[0]


def test_compare_of_a_missing_file_is_still_no_such_scenario(capsys, tmp_path):
    missing = tmp_path / "nosuch.toml"
    assert main(["compare", str(missing)]) == 2
    assert "no such scenario file" in capsys.readouterr().err
