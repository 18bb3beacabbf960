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
    status, _, err = bound_urdf(capsys, tmp_path, text, "--lock", "j3", "--lock", "j2")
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


# -- a run that did not track is exit 1, with the run written -------------------------------------
DIVERGING = """robot = "paper_2dof"
[controller]
discretization = "explicit"
form = "paper"
[gains]
k1 = 5000.0
k2 = 5000.0
[simulation]
duration = 0.5
"""


def test_a_diverging_loop_is_exit_1_with_the_run_written(capsys, tmp_path):
    scenario = tmp_path / "diverging.toml"
    scenario.write_text(DIVERGING)
    out = tmp_path / "run"
    status, stdout, err = run(
        capsys, "track", str(scenario), "--out", str(out), "--samples", "64", "--no-progress"
    )
    assert status == 1, err
    assert "DIVERGED: the closed loop diverged at t = " in stdout
    assert any("diverged at t = " in w for w in warning_lines(err))
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["tracked"] is False and "diverged" in summary["cases"]["sfsmc"]["diverged"]
    from sfsmc.viz import load_trajectory

    kept = load_trajectory(out / "trajectory.npz")
    assert 2 <= len(kept.t) < 500  # the samples before it diverged
    assert (out / "errors.png").is_file()


# -- exit 3 was bad input: now exit 2, one line, before the work ----------------------------------
@pytest.mark.parametrize(
    ("scenario", "expected"),
    [
        ('robot = "paper_2dof"\n[initial_state]\nq = ["a", "b"]\n', "initial_state.q = ['a', 'b']"),
        (
            'robot = "paper_2dof"\n[[variants]]\nlabel = "../escape"\n',
            "variants[0].label = '../escape' cannot name a file of the run",
        ),
        (
            'robot = "paper_2dof"\n[[variants]]\nlabel = "a/b"\n',
            "variants[0].label = 'a/b' cannot name a file",
        ),
    ],
)
def test_bad_scenario_values_name_the_key(capsys, tmp_path, scenario, expected):
    path = tmp_path / "s.toml"
    path.write_text(scenario)
    out = tmp_path / "run"
    status, _, err = run(capsys, "track", str(path), "--out", str(out), "--no-progress")
    assert status == 2 and expected in error_line(err)
    assert not out.exists()


def test_a_compare_label_with_dotdot_is_refused(capsys, tmp_path):
    path = tmp_path / "cmp.toml"
    path.write_text(
        'robot = "paper_2dof"\n[reference]\nkind = "paper"\n'
        '[[controllers]]\nkind = "sfsmc"\nlabel = "../../outside"\n'
    )
    status, _, err = run(capsys, "compare", str(path), "--out", str(tmp_path / "run"))
    assert status == 2 and "controllers[0].label = '../../outside'" in error_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmp.toml"]


def test_counts_that_cannot_fit_in_memory_are_refused_up_front(capsys, tmp_path):
    status, _, err = run(capsys, "bound", "paper_2dof", "--samples", "1000000000000")
    assert status == 2 and "bounds.samples = 1000000000000 (--samples) needs" in error_line(err)
    out = tmp_path / "campaign"
    status, _, err = run(
        capsys, "certify", "paper_1dof", "--initial-states", "1000000000000", "--out", str(out)
    )
    assert status == 2 and "--initial-states 1000000000000" in error_line(err)
    assert "GiB" in error_line(err) and not out.exists()


@pytest.mark.parametrize("where", ["dangling", "loop/run", "html-is-out", "html-inside-out"])
def test_out_and_html_paths_refused_before_the_run(capsys, tmp_path, where):
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    out, html = tmp_path / where, None
    if where == "html-is-out":
        out, html = tmp_path / "run", tmp_path / "run"
    elif where == "html-inside-out":
        out, html = tmp_path / "run", tmp_path / "run" / "page.html"
    argv = ["track", "paper_2dof", "--out", str(out), "--no-progress"]
    argv += ["--html", str(html)] if html else []
    before = sorted(p.name for p in tmp_path.iterdir())
    status, _, err = run(capsys, *argv)
    line = error_line(err)
    assert status == 2, err
    expected = {
        "dangling": "is a symbolic link to",
        "loop/run": "is a symbolic link that loops",
        "html-is-out": "is the run directory --out",
        "html-inside-out": "is inside the run directory --out",
    }[where]
    assert expected in line
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing made, nothing lost
    assert (tmp_path / "dangling").is_symlink()


def test_missing_meshes_with_html_are_named_before_the_run(capsys, tmp_path):
    from sfsmc.model.sources import resolve_robot

    text = resolve_robot("ur5").urdf.read_text()
    mesh = "package://example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"
    assert mesh in text
    (tmp_path / "arm").mkdir()
    (tmp_path / "arm" / "ur5.urdf").write_text(text.replace(mesh, "package://nowhere/gone.dae"))
    out, html = tmp_path / "run", tmp_path / "run.html"
    status, _, err = run(
        capsys,
        *("track", str(tmp_path / "arm" / "ur5.urdf"), "--out", str(out), "--html", str(html)),
        "--no-progress",
    )
    line = error_line(err)
    assert status == 2 and "package://nowhere/gone.dae" in line and "visual mesh" in line
    assert not out.exists() and not html.exists()


def test_two_tracks_to_one_out_the_second_is_refused_before_its_work(capsys, tmp_path):
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    argv = ["track", "paper_2dof", "--out", str(out), "--duration", "4", "--samples", "64"]
    first = subprocess.Popen(
        [sys.executable, "-m", "sfsmc.cli", *argv, "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    for _ in range(600):  # the first holds its --out from its checks on
        if out.exists() or first.poll() is not None:
            break
        time.sleep(0.05)
    started = time.monotonic()
    status, _, err = run(capsys, "track", "paper_2dof", "--out", str(out), "--no-progress")
    assert status == 2 and "already exists" in error_line(err)
    assert time.monotonic() - started < 15
    _, first_err = first.communicate(timeout=300)
    assert first.returncode == 0, first_err
    assert (out / "summary.json").is_file() and (out / "trajectory.npz").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no reservation left


def test_a_write_the_system_refuses_is_one_line_and_leaves_nothing(tmp_path):
    """A full disk, as the system reports it: a file-size limit makes the writes fail."""
    import subprocess
    import sys

    code = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, resource.RLIM_INFINITY))\n"
        "from sfsmc.cli import main\n"
        f"sys.exit(main(['track', 'paper_2dof', '--out', {str(tmp_path / 'run')!r}, "
        "'--samples', '64', '--no-progress']))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 2, done.stderr
    line = error_line(done.stderr)
    assert "could not be written (File too large" in line and "nothing was written" in line
    assert list(tmp_path.iterdir()) == []


def test_sigint_swallowed_in_a_finaliser_still_stops_the_run(tmp_path):
    """Ctrl-C delivered while a finaliser runs is dropped by Python ("Exception ignored in
    <finalize object>"); the run must stop anyway: exit 130, nothing written, no traceback."""
    import signal
    import subprocess
    import sys

    out = tmp_path / "run"
    code = (
        "import os, signal, sys, time, weakref\n"
        "import sfsmc.cases.case as case\n"
        "from sfsmc.cli import main\n"
        "real = case.simulate\n"
        "class Holder: pass\n"
        "def fire():\n"
        "    os.kill(os.getpid(), signal.SIGINT); time.sleep(0.2)\n"
        "def simulate(*args, progress=None, **kwargs):\n"
        "    def tick(done):\n"
        "        if done == 500:\n"
        "            holder = Holder(); weakref.finalize(holder, fire); del holder\n"
        "    return real(*args, progress=tick, **kwargs)\n"
        "case.simulate = simulate\n"
        f"sys.exit(main(['track', 'paper_2dof', '--out', {str(out)!r}, '--samples', '64', "
        "'--no-progress']))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 130, done.stderr
    assert "interrupted" in done.stderr
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr
    assert list(tmp_path.iterdir()) == []
    assert signal.SIGINT  # the child, not this process, was interrupted


# -- the Python API: the toolkit's own one-line errors, naming the argument ------------------------
@pytest.fixture(scope="module")
def ur5_law():
    import numpy as np

    from sfsmc.cases.case import design_case
    from sfsmc.cases.plan import build_plan

    plan = build_plan("ur5", samples=256)
    law = design_case(plan, plan.cases[0]).controller()
    sample = np.array([x[0] for x in plan.reference.evaluate(np.array([0.5]))])
    return plan, law, sample


def api_calls():
    import numpy as np

    nan6 = np.full(6, np.nan)
    return [
        (
            "law: q of 5",
            lambda p, law, r: law(0.0, np.zeros(5), np.zeros(5), r),
            "q has shape (5,)",
        ),
        ("law: strings", lambda p, law, r: law(0.0, ["a"] * 6, [0.0] * 6, r), "q = ['a'"),
        ("law: NaN q", lambda p, law, r: law(0.0, nan6, np.zeros(6), r), "q = [nan"),
        ("law: NaN v", lambda p, law, r: law(0.0, np.zeros(6), nan6, r), "v = [nan"),
        (
            "law: bad reference",
            lambda p, law, r: law(0.0, np.zeros(6), np.zeros(6), r[:, :3]),
            "reference has shape (3, 3)",
        ),
        (
            "law: q, v differ",
            lambda p, law, r: law(0.0, np.zeros((2, 6)), np.zeros(6), r),
            "q has shape (2, 6) and v (6,)",
        ),
        (
            "simulate: effort_limits array",
            lambda p, law, r: _simulate(p, law, effort_limits=np.ones(6)),
            "effort_limits = array(",
        ),
        (
            "simulate: duration string",
            lambda p, law, r: _simulate(p, law, duration="0.2"),
            "simulation.duration = '0.2' must be a number",
        ),
        ("simulate: NaN start", lambda p, law, r: _simulate(p, law, q0=nan6), "initial_state.q"),
        (
            "track: duration string",
            lambda p, law, r: _track(duration="0.2"),
            "duration = '0.2' must be a number",
        ),
        ("track: seed string", lambda p, law, r: _track(seed="1"), "--seed = '1'"),
        ("robot: NaN q", lambda p, law, r: p.robot.mass_matrix(nan6), "must be finite"),
    ]


def _simulate(plan, law, q0=None, **kwargs):
    from sfsmc.simulation.loop import simulate

    start = plan.cases[0].q0 if q0 is None else q0
    options = {"duration": 0.01, **kwargs}
    return simulate(plan.robot, law, plan.reference, plan.disturbance, start, **options)


def _track(**kwargs):
    from sfsmc.cases.track import track

    return track("paper_1dof", **kwargs)


@pytest.mark.parametrize(("what", "call", "expected"), api_calls(), ids=[c[0] for c in api_calls()])
def test_the_python_api_raises_its_own_errors(ur5_law, what, call, expected):
    from sfsmc.exceptions import SfsmcError

    plan, law, sample = ur5_law
    law.reset()
    with pytest.raises(SfsmcError) as caught:
        call(plan, law, sample)
    text = str(caught.value)
    assert expected in text and "\n" not in text, text
    assert "hxx" not in text and "truth value" not in text


def test_a_list_state_is_taken_as_an_array_and_the_law_recovers_after_a_nan(ur5_law):
    import numpy as np

    plan, law, sample = ur5_law
    q = plan.cases[0].q0
    law.reset()
    expected = law(0.0, q, np.zeros(6), sample)
    law.reset()
    assert np.array_equal(law(0.0, list(q), [0.0] * 6, tuple(sample)), expected)
    with pytest.raises(ValueError, match="must be finite"):
        law(0.001, np.full(6, np.nan), np.zeros(6), sample)
    assert np.array_equal(law(0.0, q, np.zeros(6), sample), expected)  # reset by the refusal


# -- nothing lost or mixed: campaigns, runs and compiled code record what they are ----------------
CERTIFY = [
    *("--initial-states", "4", "--duration", "0.1", "--position-range", "0.2"),
    *("--velocity-range", "1"),  # a short run from a gentle start: only resume is tested here
    *("--workers", "1", "--chunk-size", "2", "--no-progress"),
]


def test_resume_refuses_a_chunk_of_another_campaign(capsys, tmp_path):
    one, other = tmp_path / "seed0", tmp_path / "seed1"
    assert run(capsys, "certify", "paper_1dof", *CERTIFY, "--out", str(one))[0] == 0
    assert (
        run(capsys, "certify", "paper_1dof", *CERTIFY, "--seed", "1", "--out", str(other))[0] == 0
    )
    mine = one / "chunks" / "chunk-00001.npz"
    mine.unlink()
    import shutil

    shutil.copy(other / "chunks" / "chunk-00001.npz", mine)
    status, _, err = run(capsys, "certify", "paper_1dof", *CERTIFY, "--out", str(one), "--resume")
    line = error_line(err)
    assert status == 2 and "chunk-00001.npz: belongs to another campaign" in line
    assert mine.is_file()  # the user's file is named, not deleted


def test_resume_refuses_a_robot_whose_urdf_changed(capsys, tmp_path):
    import shutil

    from .test_front_door import ROBOT_FOLDER

    arm = tmp_path / "arm"
    shutil.copytree(ROBOT_FOLDER, arm)
    urdf_file = arm / "paper_2dof.urdf"
    out = tmp_path / "campaign"
    assert run(capsys, "certify", str(urdf_file), *CERTIFY, "--out", str(out))[0] == 0
    (out / "chunks" / "chunk-00001.npz").unlink()
    urdf_file.write_text(urdf_file.read_text().replace('value="0.5"', 'value="0.6"', 1))
    status, _, err = run(capsys, "certify", str(urdf_file), *CERTIFY, "--out", str(out), "--resume")
    line = error_line(err)
    assert status == 2 and "identity.robot_files_sha256.urdf differs" in line
    assert "the robot's URDF changed" in line


def test_view_of_a_run_whose_urdf_was_edited_refuses(capsys, tmp_path):
    import shutil

    from .test_front_door import ROBOT_FOLDER

    arm = tmp_path / "arm"
    shutil.copytree(ROBOT_FOLDER, arm)
    urdf_file = arm / "paper_2dof.urdf"
    out = tmp_path / "run"
    argv = ["track", str(urdf_file), "--duration", "1.0", "--samples", "64", "--out", str(out)]
    assert run(capsys, *argv, "--no-progress")[0] == 0
    html = tmp_path / "before.html"
    assert run(capsys, "view", str(out), "--html", str(html))[0] == 0
    urdf_file.write_text(urdf_file.read_text().replace('value="0.5"', 'value="0.6"', 1))
    status, _, err = run(capsys, "view", str(out), "--html", str(tmp_path / "after.html"))
    line = error_line(err)
    assert status == 2 and "paper_2dof.urdf: changed since the run was made" in line
    assert not (tmp_path / "after.html").exists()


def test_a_truncated_compiled_library_is_rebuilt_with_a_warning_not_a_bus_error(tmp_path):
    import subprocess
    import sys

    code = (
        "import os, shutil, warnings\n"
        "from sfsmc.simulation.plant_step import build\n"
        "build.prebuilt = lambda: None  # the cache's library, not one a wheel installed\n"
        "real = build.library_path(build.pinocchio_prefix(), build.compiler())\n"
        "build.load()\n"
        f"os.environ['SFSMC_CACHE_DIR'] = {str(tmp_path)!r}\n"
        "path = build.library_path(build.pinocchio_prefix(), build.compiler())\n"
        "shutil.copy(build.digest_path(real), build.digest_path(path))\n"
        "path.write_bytes(real.read_bytes()[: real.stat().st_size // 2])  # truncated\n"
        "def copy(prefix, cxx, output):  # the build, spared its 30 s: the real library\n"
        "    shutil.copy(real, output)\n"
        "    shutil.copy(build.digest_path(real), build.digest_path(output))\n"
        "build.build = copy\n"
        "build.load.cache_clear()\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    library = build.load()\n"
        "assert library.sfsmc_plant_step is not None\n"
        "assert path.read_bytes() == real.read_bytes()\n"
        "print('WARNED', [str(w.message) for w in caught])\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, (done.returncode, done.stderr)  # -7 was SIGBUS
    assert "do not match their recorded hash" in done.stdout and "building it again" in done.stdout


# -- what a run needs, not more --------------------------------------------------------------------
def test_a_csv_reference_covering_the_run_but_shorter_than_10_s_is_accepted(capsys, tmp_path):
    import numpy as np

    t = np.arange(0.0, 3.0001, 0.01)
    rows = ["t, q1, q2", *(f"{x:.2f}, {0.2 * np.sin(x):.6f}, {0.1 * np.cos(x):.6f}" for x in t)]
    (tmp_path / "ref.csv").write_text("\n".join(rows) + "\n")
    scenario = tmp_path / "csv.toml"
    scenario.write_text(
        'robot = "paper_2dof"\n[reference]\nkind = "csv"\nfile = "ref.csv"\n'
        "[simulation]\nduration = 2.0\n"
    )
    argv = ["track", str(scenario), "--samples", "64", "--no-progress"]
    status, _, err = run(capsys, *argv, "--out", str(tmp_path / "run"))
    assert status in (0, 1) and "outside the sampled span" not in err, err
    assert (tmp_path / "run" / "summary.json").is_file()
    status, _, err = run(capsys, *argv, "--duration", "4", "--out", str(tmp_path / "long"))
    assert status == 2 and "outside the sampled span [0, 3]" in error_line(err)  # not covered


def test_certify_of_a_scenario_runs_its_duration_and_says_so(capsys, tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text('robot = "paper_1dof"\n[simulation]\nduration = 0.3\n')
    out = tmp_path / "campaign"
    status, stdout, err = run(
        capsys, "certify", str(scenario), *CERTIFY[4:], "--initial-states", "2", "--out", str(out)
    )
    assert status == 0, err
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["duration"] == 0.3 and "the scenario's [simulation] duration" in stdout
    assert "short.toml" in summary["duration_rule"]


def test_workers_beyond_the_cores_are_capped_with_a_note(capsys, tmp_path):
    import os

    cores = len(os.sched_getaffinity(0))
    out = tmp_path / "campaign"
    argv = ["certify", "paper_1dof", "--initial-states", "4", "--duration", "0.05"]
    status, stdout, err = run(capsys, *argv, "--workers", "1000", "--out", str(out), "--json")
    assert status == 0, err
    (note,) = [w for w in warning_lines(err) if "--workers 1000" in w]
    assert "starting " in note and f"{cores} usable cores" in note and "GiB" in note
    import json

    assert json.loads(stdout)["throughput"]["workers"] <= cores


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["bound", "paper_2dof", "--samples", "1e12"], "bounds.samples = 1000000000000"),
        (["certify", "paper_1dof", "--initial-states", "1e12"], "--initial-states 1000000000000"),
        (["bound", "paper_2dof", "--samples", "2.5"], "'2.5' is not a whole number"),
        (["track"], "the following arguments are required: target"),
    ],
)
def test_counts_written_1e12_and_argparse_errors_are_one_line(capsys, argv, expected):
    try:
        status = main(argv)
    except SystemExit as stop:  # argparse's own errors exit from inside the parser
        status = stop.code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and expected in lines[0], err
    assert "usage:" not in err and "Traceback" not in err


def test_ctrl_c_while_the_figures_are_drawn_stops_every_process_and_leaves_nothing(tmp_path):
    """The figures are drawn by a helper process (and its child); Ctrl-C then kills them all
    before the staging folder is removed: exit 130, nothing written, no process left."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out, marks = tmp_path / "run", tmp_path / "marks"
    marks.mkdir()
    code = (
        "import os, sys, time\n"
        "import sfsmc.cases.figures as figures\n"
        "from sfsmc.cli import main\n"
        "def slow(result, path, *args, **kwargs):\n"
        f"    open(os.path.join({str(marks)!r}, str(os.getpid())), 'w').write(str(os.getpgid(0)))\n"
        "    time.sleep(60)\n"
        "figures.plot_positions = figures.plot_torques = slow\n"
        f"sys.exit(main(['track', 'paper_2dof', '--out', {str(out)!r}, '--samples', '64', "
        "'--duration', '1', '--no-progress']))\n"
    )
    child = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240

    def written() -> list:  # a mark is created before its group id is written in it
        return [p for p in marks.iterdir() if p.read_text()]

    while len(written()) < 2 and time.monotonic() < deadline:  # both drawing
        time.sleep(0.1)
    drawers = {int(p.name): int(p.read_text()) for p in marks.iterdir()}
    assert len(drawers) == 2 and child.pid not in drawers
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    time.sleep(0.2)
    for pid in drawers:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["marks"]
