"""The front door: a URDF path or a robot folder given to any verb, and every bad input as one
line before any work (issue 11)."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sfsmc.cases.rundir import STAGING_MARK, staged_directory
from sfsmc.cli import main
from sfsmc.exceptions import ScenarioError

from ..conftest import cached_robot
from .test_bad_input import urdf

ROBOT_FOLDER = Path(__file__).resolve().parents[2] / "robots" / "paper_2dof"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sfsmc: error:"), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def copied_arm(tmp_path) -> Path:
    """robots/paper_2dof copied under a name sfsmc does not know."""
    folder = tmp_path / "my_arm"
    shutil.copytree(ROBOT_FOLDER, folder)
    return folder


# -- a URDF path or a robot folder works with every verb ------------------------------------------
def test_track_a_urdf_file_and_view_the_run(capsys, tmp_path, copied_arm):
    urdf_file = copied_arm / "paper_2dof.urdf"
    out = tmp_path / "run"
    status, _, err = run(
        capsys,
        "track",
        str(urdf_file),
        "--duration",
        "0.2",
        "--samples",
        "64",
        "--out",
        str(out),
        "--no-progress",
    )
    assert status == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["robot_source"]["urdf"] == str(urdf_file.resolve())
    assert summary["robot_source"]["srdf"] == str((copied_arm / "paper_2dof.srdf").resolve())
    html = tmp_path / "run.html"
    status, _, err = run(capsys, "view", str(out), "--html", str(html))
    assert status == 0 and html.stat().st_size > 0, err


def test_track_and_certify_a_robot_folder(capsys, tmp_path, copied_arm):
    status, _, err = run(
        capsys,
        "track",
        str(copied_arm),
        "--duration",
        "0.1",
        "--samples",
        "64",
        "--out",
        str(tmp_path / "run"),
        "--no-progress",
    )
    assert status == 0, err
    status, _, err = run(
        capsys,
        "certify",
        str(copied_arm / "paper_2dof.urdf"),
        "--initial-states",
        "2",
        "--duration",
        "0.1",
        "--position-range",
        "0.1",
        "--velocity-range",
        "1",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "campaign"),
        "--no-progress",
    )
    assert status == 0, err
    assert (tmp_path / "campaign" / "worst_case.toml").is_file()


def test_a_urdf_is_never_read_as_toml(capsys, tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(urdf())
    status, _, err = run(
        capsys,
        "track",
        str(path),
        "--duration",
        "0.05",
        "--out",
        str(tmp_path / "run"),
        "--samples",
        "64",
        "--no-progress",
    )
    assert status == 0 and "TOML" not in err, err


# -- bad input: one line, before the work, nothing left behind ------------------------------------
def test_a_duration_that_cannot_fit_in_memory_is_refused_up_front(capsys, tmp_path):
    started = time.monotonic()
    status, _, err = run(
        capsys, "track", "paper_2dof", "--duration", "1e9", "--out", str(tmp_path / "run")
    )
    assert status == 2 and "GiB" in one_line_error(err)
    assert time.monotonic() - started < 30 and not (tmp_path / "run").exists()


@pytest.mark.parametrize("where", ["/proc/sfsmc-run", "a_file/run"])
def test_an_unwritable_out_is_refused_before_the_simulation(capsys, tmp_path, where):
    if where.startswith("a_file"):
        (tmp_path / "a_file").write_text("mine")
        where = str(tmp_path / where)
    started = time.monotonic()
    status, _, err = run(capsys, "track", "paper_2dof", "--out", where, "--no-progress")
    line = one_line_error(err)
    assert status == 2 and "cannot" in line and where in line
    assert time.monotonic() - started < 20  # not after a 10 s simulation


def test_html_into_a_missing_folder_is_refused_first(capsys, tmp_path):
    html = tmp_path / "missing" / "run.html"
    status, _, err = run(
        capsys, "track", "paper_2dof", "--out", str(tmp_path / "run"), "--html", str(html)
    )
    assert status == 2 and "does not exist" in one_line_error(err)
    assert not (tmp_path / "run").exists()


def test_a_negative_seed_is_one_line(capsys):
    status, _, err = run(capsys, "bound", "paper_2dof", "--seed", "-1")
    assert status == 2 and "--seed = -1" in one_line_error(err)


def test_an_unlimited_prismatic_joint_is_one_line(capsys, tmp_path):
    text = urdf(
        type1="prismatic", limit1='<limit lower="-1e308" upper="1e308" effort="1" velocity="1"/>'
    )
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    status, _, err = run(capsys, "bound", str(path), "--samples", "64")
    line = one_line_error(err)
    assert status == 2 and "prismatic joint 'j1'" in line and "travel" in line


def test_robot_dynamics_refuse_nan_and_wrong_sizes():
    robot = cached_robot("ur5")
    with pytest.raises(ScenarioError, match=r"q = .* must be finite"):
        robot.mass_matrix(np.full(6, np.nan))
    with pytest.raises(ScenarioError, match=r"q has shape \(5,\), the robot has nv = 6"):
        robot.mass_matrix(np.zeros(5))
    with pytest.raises(ScenarioError, match="tau has shape"):
        robot.forward_dynamics(np.zeros(6), np.zeros(6), np.zeros(7))


def test_an_internal_error_is_one_line_and_status_3(capsys, monkeypatch):
    import sfsmc.cases.bound

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(sfsmc.cases.bound, "bound", broken)
    status, _, err = run(capsys, "bound", "paper_2dof")
    lines = err.strip().splitlines()
    assert status == 3 and len(lines) == 1 and "internal error: ZeroDivisionError" in lines[0]
    assert "--debug" in lines[0]
    with pytest.raises(ZeroDivisionError):
        main(["--debug", "bound", "paper_2dof"])


def test_sigterm_while_writing_leaves_no_staging_folder(tmp_path):
    """The CLI turns SIGTERM into an exception, so the staged run directory is removed."""
    out = tmp_path / "run"
    code = (
        "import signal, os, time, sys\n"
        "from sfsmc.cli import main\n"
        "import sfsmc.cases.rundir as r\n"
        "real = r.write_track_run\n"
        "def slow(run, out):\n"
        "    with r.staged_directory(out) as s:\n"
        "        (s / 'partial').write_text('x'); print('staging', flush=True); time.sleep(30)\n"
        "r.write_track_run = slow\n"
        f"sys.exit(main(['track', 'paper_1dof', '--duration', '0.05', '--samples', '16', "
        f"'--out', {str(out)!r}, '--no-progress']))\n"
    )
    child = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert child.stdout.readline().strip() == "staging"
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 143 and "terminated" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_a_killed_runs_staging_folder_is_removed_by_the_next_run(tmp_path):
    stale = tmp_path / ".run.abc123"
    stale.mkdir()
    (stale / STAGING_MARK).write_text("999999999\n")  # no such process
    mine = tmp_path / ".hidden-but-mine"
    mine.mkdir()
    with staged_directory(tmp_path / "run") as staging:
        (staging / "x").write_text("done")
    assert not stale.exists() and mine.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".hidden-but-mine", "run"]
    assert not (tmp_path / "run" / STAGING_MARK).exists()


def test_sigint_during_start_up_prints_no_traceback(tmp_path):
    child = subprocess.Popen(
        [sys.executable, "-m", "sfsmc.cli", "bound", "panda", "--samples", "100000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(1.5)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=60)
    # 130, or killed by the SIGINT itself once the run had ended (-2): a shell shows 130 for both
    assert child.returncode in (130, -signal.SIGINT), err
    assert "Traceback" not in err and "interrupted" in err


def test_a_ctrl_c_that_cython_prints_instead_of_raising_is_not_a_traceback(capsys):
    """Cython reports an exception it cannot raise (scipy's Sobol set-up, hit by a Ctrl-C
    during ``bound``'s start-up once under load) with PyErr_PrintEx, which goes through
    sys.excepthook: during a command that hook drops a KeyboardInterrupt and passes the rest."""
    import ctypes

    from sfsmc.cli import _quiet_excepthook

    def print_from_c(kind: str) -> None:  # an exception printed by C, as Cython prints one
        ctypes.pythonapi.PyRun_SimpleString(f"raise {kind}".encode())

    previous = sys.excepthook
    seen: list[type] = []
    sys.excepthook = _quiet_excepthook(lambda kind, value, tb: seen.append(kind))
    try:
        print_from_c("KeyboardInterrupt")
        print_from_c("ValueError('a real bug')")
    finally:
        sys.excepthook = previous
    assert seen == [ValueError]
    assert "Traceback" not in capsys.readouterr().err


# -- certify --resume ------------------------------------------------------------------------------
CERTIFY = [
    *("certify", "paper_1dof", "--initial-states", "4", "--duration", "0.1"),
    *("--position-range", "0.2", "--workers", "1", "--chunk-size", "2", "--no-progress"),
]


def test_resume_of_nothing_garbage_and_a_changed_setting(capsys, tmp_path):
    out = tmp_path / "campaign"
    status, _, err = run(capsys, *CERTIFY, "--out", str(out), "--resume")
    assert status == 2 and "does not exist" in one_line_error(err)
    assert run(capsys, *CERTIFY, "--out", str(out))[0] == 0
    chunk = sorted((out / "chunks").glob("chunk-*.npz"))[0]
    chunk.write_bytes(chunk.read_bytes()[:50])  # truncated: run again
    status, stdout, err = run(capsys, *CERTIFY, "--out", str(out), "--resume", "--json")
    assert status == 0, err
    assert json.loads(stdout)["throughput"]["chunks_this_session"] == 1
    status, _, err = run(capsys, *CERTIFY[:-1], "--duration", "0.2", "--out", str(out), "--resume")
    assert status == 2 and "context.duration differs" in one_line_error(err)
    (out / "campaign.json").write_text("{ not json")
    status, _, err = run(capsys, *CERTIFY, "--out", str(out), "--resume")
    assert status == 2 and "campaign.json: is not a campaign record" in one_line_error(err)


# -- start-up and output ---------------------------------------------------------------------------
@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["robots"]])
def test_the_cheap_commands_import_neither_pinocchio_nor_matplotlib(argv):
    code = (
        "import sys\nfrom sfsmc.cli import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('pinocchio', 'matplotlib', 'scipy', 'numba') if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert "HEAVY []" in result.stdout, result.stdout + result.stderr


def test_a_run_shorter_than_the_metrics_window_says_so(capsys, tmp_path):
    status, stdout, err = run(
        capsys,
        "track",
        "paper_table2",
        "--duration",
        "1",
        "--out",
        str(tmp_path / "run"),
        "--samples",
        "64",
        "--no-progress",
        "--json",
    )
    metrics = json.loads(stdout)["metrics"]
    assert metrics["window"] == [0.0, 1.0] and "ends before metrics.start" in metrics["window_note"]
    assert "ends before metrics.start = 2 s" in err and status == 0


def test_never_is_null_in_summary_json(capsys, tmp_path):
    out = tmp_path / "run"
    run(
        capsys,
        "track",
        "paper_1dof",
        "--duration",
        "0.05",
        "--samples",
        "16",
        "--out",
        str(out),
        "--no-progress",
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["settling_time_tolerance"] is None
    assert "never" in summary["null"]

    def strings(value):
        if isinstance(value, dict):
            return [s for v in value.values() for s in strings(v)]
        if isinstance(value, list):
            return [s for v in value for s in strings(v)]
        return [value] if isinstance(value, str) else []

    assert not {"inf", "-inf", "Infinity", "NaN"} & set(strings(summary))


def test_the_scenarios_initial_velocity_reaches_the_run(tmp_path):
    from sfsmc.cases.plan import build_plan

    scenario = tmp_path / "moving.toml"
    scenario.write_text('robot = "paper_2dof"\n[initial_state]\nq = [0.1, 0.2]\nv = [0.5, -0.5]\n')
    case = build_plan(scenario).cases[0]
    assert case.q0.tolist() == [0.1, 0.2] and case.v0.tolist() == [0.5, -0.5]


def test_robots_lists_a_folder_robot_with_its_description(capsys):
    status, out, _ = run(capsys, "robots")
    line = next(row for row in out.splitlines() if row.startswith("paper_2dof "))
    assert status == 0 and "robots/" in line and "Section IV.A" in line
