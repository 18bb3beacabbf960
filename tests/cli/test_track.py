"""`sfsmc track` end to end: the run directory, the paper's figures 7 and 8, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sfsmc.cases.track import track as run_track
from sfsmc.cli import main


def track(capsys, *argv):
    status = main(["track", *argv, "--no-progress"])
    out, err = capsys.readouterr()
    return status, out, err


def test_track_bare_robot_writes_a_complete_run(capsys, tmp_path):
    out = tmp_path / "run"
    status, stdout, _ = track(
        capsys, "paper_2dof", "--duration", "0.5", "--out", str(out), "--json", "--samples", "256"
    )
    assert status == 0
    names = {p.name for p in out.iterdir()}
    assert {
        "trajectory.npz",
        "summary.json",
        "positions.png",
        "errors.png",
        "torques.png",
        "sliding.png",
    } <= names
    summary = json.loads((out / "summary.json").read_text())
    assert json.loads(stdout)["out"] == str(out)
    for key in ("scenario", "seed", "cases", "T_max", "metrics", "versions", "form", "form_reason"):
        assert key in summary
    assert summary["form"] == "inertia_shaped" and "auto" in summary["form_reason"]
    with np.load(out / "trajectory.npz") as data:
        for key in ("t", "q", "v", "q_d", "v_d", "a_d", "tau", "e", "S", "disturbance"):
            assert data[key].shape[0] == 501


def test_track_never_overwrites(capsys, tmp_path):
    out = tmp_path / "existing"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    status, _, err = track(capsys, "paper_2dof", "--duration", "0.1", "--out", str(out))
    assert status == 2 and "already exists" in err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_default_run_directories_are_distinct(monkeypatch, capsys, tmp_path):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        status, _, _ = track(capsys, "paper_1dof", "--duration", "0.05", "--samples", "64")
        assert status == 0
    runs = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert len(runs) == 2 and all(r.startswith("paper_1dof-") for r in runs)


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ("[simulation]\nspeed = 2\n", "unknown key 'speed'"),
        ("[simulation]\ndt = -1.0\n", "simulation.dt = -1.0 must be > 0"),
        ("[initial_state]\nq = [1.0]\n", "initial_state.q has 1 entries"),
        ('[reference]\nkind = "sinusoid"\namplitude = nan\nfrequency = 1.0\n', "amplitude"),
        ('[controller]\nform = "magic"\n', "form"),
        ('[[variants]]\nlabel = "a"\ncolour = 1\n', "unknown key 'colour'"),
    ],
)
def test_bad_scenarios_leave_no_run_directory(capsys, tmp_path, extra, expected):
    scenario = tmp_path / "bad.toml"
    scenario.write_text('robot = "paper_2dof"\n' + extra)
    out = tmp_path / "runs" / "bad"
    status, _, err = track(capsys, str(scenario), "--out", str(out), "--duration", "0.1")
    assert status == 2 and expected in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() and not (tmp_path / "runs").exists()


def test_a_diverging_run_is_reported_and_written(capsys, tmp_path):
    """Issue 22: a run that diverged did not track (exit 1, as the README says), and its samples
    up to then are written; before, it was exit 2 with nothing written."""
    scenario = tmp_path / "wild.toml"
    scenario.write_text(
        'robot = "paper_1dof"\n[gains]\na0 = 1e4\nrho_w = 100.0\n'
        '[controller]\ndiscretization = "explicit"\n'
        "[simulation]\ndt = 0.01\nduration = 2.0\n"
    )
    out = tmp_path / "runs" / "wild"
    status, _, err = track(capsys, str(scenario), "--out", str(out))
    assert status == 1 and "diverged at t =" in err and "joint1" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tracked"] is False and summary["cases"]["sfsmc"]["diverged"]
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["wild"]
    # the same gains and 10 ms sample with the implicit law: no divergence, it settles
    status, _, err = track(
        capsys, str(scenario), "--discretization", "implicit", "--out", str(tmp_path / "calm")
    )
    assert status == 0 and "diverged" not in err, err


def short(name: str, duration: float = 3.0):
    run = run_track(name, duration=duration, samples=512)
    return run.plan, run.cases


def test_paper_fig7_every_initial_state_settles_under_2_s():
    _, outcomes = short("paper_fig7")
    assert [o.case.label for o in outcomes] == ["case1", "case2", "case3"]
    for o in outcomes:
        assert o.metrics.settling_time_tolerance < 2.0 < o.design.settling.T_max
        assert np.allclose(o.result.q[0], o.case.q0)


def test_paper_fig8_each_parameter_set_settles_under_its_t_s():
    plan, outcomes = short("paper_fig8")
    published = plan.paper["T_s"]
    for o in outcomes:
        t_s = o.design.settling.T_s
        assert t_s == pytest.approx(published[o.case.label], abs=0.01)
        assert o.metrics.settling_time_delta < t_s


def test_ur5_bare_name_uses_the_inertia_shaped_form(capsys, tmp_path):
    out = tmp_path / "ur5"
    status, stdout, _ = track(
        capsys, "ur5", "--duration", "1.0", "--out", str(out), "--samples", "256"
    )
    assert status == 0 and "inertia_shaped" in stdout
    summary = json.loads((out / "summary.json").read_text())
    case = summary["cases"]["sfsmc"]
    assert summary["form"] == "inertia_shaped"
    assert case["design"]["sigma"] == pytest.approx(0.2, abs=1e-6)
    # it starts 2.5 delta off on every joint (outside the ball T_max bounds the time to) and
    # never goes farther
    assert case["metrics"]["initial_abs_error"] == pytest.approx([0.75] * 6)
    assert max(case["metrics"]["max_abs_error"]) <= 0.75 + 1e-6
