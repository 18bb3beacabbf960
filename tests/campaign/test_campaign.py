"""sfsmc certify: sampling, chunks on any executor, dead workers, resume, outputs, bad input."""

from __future__ import annotations

import argparse
import concurrent.futures
import functools
import json
import math
import os
import signal

import numpy as np
import pytest

from sfsmc.campaign import (
    RUN_FIELDS,
    CampaignError,
    certify,
    run_chunk,
    sample_initial_states,
    sample_mass_factors,
)
from sfsmc.campaign.sampling import STOP_SHARE, stoppable_velocities
from sfsmc.cli import certify as certify_verb
from sfsmc.exceptions import ScenarioError, SfsmcError
from sfsmc.model.robot import load_robot

#: A small campaign: 6 initial states x 2 plants, 4 chunks of 3 runs, 0.5 s each.
SMALL = {"initial_states": 6, "uncertainty_draws": 2, "chunk_size": 3, "duration": 0.5}
RESULT_KEYS = ("runs", *RUN_FIELDS, "q0", "v0", "draw", "mass_factor")
#: summary.json entries that describe the session, not the result.
SESSION_KEYS = ("throughput", "runs_per_second", "out", "created", "histogram", "worst_scenario")


def _threads(tmp_path, name: str, **options):
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        return certify("paper_2dof", **SMALL, executor=pool, out=tmp_path / name, **options)


def _same_result(a, b) -> None:
    for key in RESULT_KEYS:
        np.testing.assert_array_equal(a.runs[key], b.runs[key], err_msg=key)
    strip = lambda s: {k: v for k, v in s.items() if k not in SESSION_KEYS}  # noqa: E731
    assert strip(a.summary) == strip(b.summary)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return _threads(tmp_path_factory.mktemp("campaign"), "threads")


def test_samples_are_seeded_and_within_the_limits():
    robot = load_robot("ur5")
    q0, v0, _ = sample_initial_states(robot, 50, seed=3, velocity_range=0.5)
    again, _, _ = sample_initial_states(robot, 50, seed=3, velocity_range=0.5)
    other, _, _ = sample_initial_states(robot, 50, seed=4, velocity_range=0.5)
    np.testing.assert_array_equal(q0, again)
    assert not np.array_equal(q0, other)
    assert np.all(q0 >= robot.lower) and np.all(q0 <= robot.upper)
    assert np.all(np.abs(v0) <= 0.5) and q0.shape == v0.shape == (50, 6)
    # by default: the whole range of every joint (UR5's +-2 pi, not cut to a turn), velocities up
    # to the URDF limits, and each run's reference start anywhere in the limits
    q0, v0, starts = sample_initial_states(robot, 64, seed=3, reference_starts=True)
    assert np.all(q0.max(axis=0) - q0.min(axis=0) > 0.9 * (robot.upper - robot.lower))
    assert np.all(np.abs(v0) <= robot.velocity_limit)
    assert np.all(np.abs(v0).max(axis=0) > 0.9 * robot.velocity_limit)
    assert np.all(starts >= robot.lower) and np.all(starts <= robot.upper)
    assert np.abs(q0 - starts).max() > 2 * np.pi  # starts and references a turn apart and more
    factors = sample_mass_factors(4, seed=3, mass_range=(0.8, 1.2))
    assert factors[0] == 1.0 and np.all((factors >= 0.8) & (factors <= 1.2))


def test_no_start_is_drawn_that_cannot_stop_before_its_limit():
    """UR5's elbow 0.6 mrad from its upper limit, drawn at 2.23 rad/s towards it, needs 9.7 mrad
    to stop at the largest deceleration its effort could give it: the drawn speed is capped at
    sqrt(2 a d) with a half that authority less gravity's share; away from the limit it is kept."""
    robot = load_robot("ur5")
    q = np.array([0.0, -1.5, robot.upper[2] - 6e-4, -1.5, 0.5, 0.0])
    drawn = np.array([[0.3, -0.3, 2.23, 0.1, 0.1, 0.1], [0.3, -0.3, -2.23, 0.1, 0.1, 0.1]])
    capped = stoppable_velocities(robot, np.stack([q, q]), drawn)
    spare = robot.effort_limit[2] - abs(robot.gravity_torque(q)[2])  # what gravity leaves
    authority = STOP_SHARE * spare * np.linalg.inv(robot.mass_matrix(q))[2, 2]
    assert capped[0, 2] == pytest.approx(np.sqrt(2 * authority * 6e-4))
    assert capped[0, 2] < 0.6 and drawn[0, 2] ** 2 / (2 * authority / STOP_SHARE) > 6e-4
    np.testing.assert_array_equal(capped[1], drawn[1])  # moving away: as drawn
    np.testing.assert_array_equal(np.delete(capped[0], 2), np.delete(drawn[0], 2))
    # at the limit itself, moving out: at rest
    at_limit = q.copy()
    at_limit[2] = robot.upper[2]
    assert stoppable_velocities(robot, at_limit[None], drawn[:1])[0, 2] == 0.0


def test_summary_histogram_and_the_worst_case_replays_with_track(reference):
    from sfsmc.cases.track import track

    s = reference.summary
    for key in ("runs", "worst_settling_time", "worst_initial_state", "T_max", "paper"):
        assert key in s
    assert s["runs"] == 12 and s["diverged"] == 0
    assert s["paper"]["T_max"] == pytest.approx(4.2114, abs=1e-4)  # eqs 46-48, the paper's case
    assert s["T_max"] == s["T_max_readings"]["implicit"]  # the bound of the law that ran
    assert set(s["fraction_within"]) == {"paper", "rigorous", "tight", "implicit"}
    assert "delta" in s["settling_time_meaning"] and "ideal sliding" in s["settling_time_meaning"]
    assert (reference.out / "histogram.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((reference.out / "summary.json").read_text()) == s
    worst = s["worst_run"]
    never = s["worst_settling_time"] is None  # JSON null: never within the run
    worst_time = math.inf if never else s["worst_settling_time"]
    assert worst_time == max(reference.runs["settling_time_delta"])
    assert s["worst_initial_state"]["q"] == reference.runs["q0"][worst].tolist()
    # the replay is the same law on the same plant: exact on draw 0, to rounding on a drawn one
    replay = track(s["worst_scenario"]).cases[0]
    assert replay.design.discretization == "implicit"
    assert replay.metrics.settling_time_delta == pytest.approx(worst_time, abs=1e-3)
    np.testing.assert_allclose(
        np.abs(replay.result.e[-1]), reference.runs["final_abs_error"][worst], atol=1e-9
    )


def test_commands_over_the_effort_limits_are_a_warning_not_a_quiet_summary(reference):
    """paper_2dof runs with effort limits off (its robot.toml): from anywhere, the first sample
    asks far more than the URDF's 200 N m, and the campaign must say so."""
    s = reference.summary
    assert s["effort_limits"] is False and s["saturated"] > 0
    (line,) = [w for w in reference.warnings if "effort limits" in w]
    assert f"in {s['saturated']} of {s['runs']} runs" in line and "effort limits are off" in line


def test_a_settling_time_in_the_run_s_last_moments_is_flagged_not_trusted(reference):
    """xArm7's wrist ripples around 1e-3 rad: it can dip under it at the last sample, and
    "settled at 5.996 s of 6 s" must not read as settled."""
    from dataclasses import replace

    from sfsmc.campaign.report import CertifyReport, _distribution, format_report

    d = _distribution(np.array([1.0, 5.8, 5.999, math.inf]), duration=6.0)
    assert (d["settled"], d["never"], d["late"]) == (3, 1, 2)
    assert reference.summary["settling_time_tolerance"]["late"] == 0  # paper_2dof settles early
    summary = {**reference.summary}
    summary["settling_time_tolerance"] = {**summary["settling_time_tolerance"], "late": 3}
    late = replace(reference, summary=summary)
    assert isinstance(late, CertifyReport)
    assert "only in the last 5% of the run: 3" in format_report(summary)
    words = "3 of 12 runs reached |e_i| <= 0.001 only in the last 5%"
    assert any(words in w for w in late.warnings)


def test_local_pools_and_a_dask_local_cluster_give_identical_results(reference, tmp_path):
    from distributed import Client, LocalCluster

    one = certify("paper_2dof", **SMALL, workers=1, out=tmp_path / "one")
    two = certify("paper_2dof", **SMALL, workers=2, out=tmp_path / "two")
    with (
        LocalCluster(
            processes=True, n_workers=2, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        dask = certify("paper_2dof", **SMALL, executor=client, out=tmp_path / "dask")
    for other in (one, two, dask):
        _same_result(reference, other)
    assert dask.summary["throughput"]["workers"] == 2


def kill_once(context, chunk, marker):
    """A chunk function whose process dies the first time it runs (a lost worker)."""
    if chunk.index == 1 and not os.path.exists(marker):
        open(marker, "w").close()
        os.kill(os.getpid(), signal.SIGKILL)
    return run_chunk(context, chunk)


def test_a_worker_that_dies_loses_only_its_chunk(reference, tmp_path):
    marker = tmp_path / "killed"
    runner = functools.partial(kill_once, marker=str(marker))
    report = certify("paper_2dof", **SMALL, workers=2, out=tmp_path / "run", runner=runner)
    assert marker.exists()
    _same_result(reference, report)


def fail_on_chunk_two(context, chunk):
    if chunk.index == 2:
        raise RuntimeError("interrupted")
    return run_chunk(context, chunk)


def test_an_interrupted_campaign_keeps_its_chunks_and_resume_completes_it(reference, tmp_path):
    out = tmp_path / "run"
    with (
        concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool,
        pytest.raises(CampaignError, match="chunk 2"),
    ):
        certify("paper_2dof", **SMALL, executor=pool, out=out, runner=fail_on_chunk_two, retries=0)
    kept = sorted(p.name for p in (out / "chunks").glob("chunk-*.npz"))
    assert "chunk-00002.npz" not in kept and len(kept) >= 2
    with pytest.raises(ScenarioError, match="already exists"):
        certify("paper_2dof", **SMALL, out=out)
    with pytest.raises(CampaignError, match="seed differs"):
        certify("paper_2dof", **SMALL, seed=1, out=out, resume=True)
    resumed = _threads(tmp_path, "run", resume=True)
    assert resumed.summary["throughput"]["chunks_this_session"] == 4 - len(kept)
    _same_result(reference, resumed)


def _cli(argv):
    parser = argparse.ArgumentParser(prog="sfsmc")
    certify_verb.add_parser(parser.add_subparsers(dest="verb", required=True))
    args = parser.parse_args(argv)
    return args.run(args)


@pytest.mark.parametrize(
    ("options", "error", "message"),
    [
        ({"initial_states": 0}, ScenarioError, "initial-states = 0 must be an integer >= 1"),
        ({"executor": "dask://nohost"}, ScenarioError, "dask://HOST:PORT"),
        ({"executor": "spark://a:1"}, ScenarioError, "must be 'local' or dask://HOST:PORT"),
        ({"mass_range": (1.1, 1.2)}, ScenarioError, "LOW <= 1 <= HIGH"),
        ({"velocity_range": -1.0}, ScenarioError, "velocity-range"),
        ({"executor": "dask://127.0.0.1:9", "connect_timeout": 1.0}, CampaignError, "cannot reach"),
    ],
)
def test_bad_input_is_one_sfsmc_error(tmp_path, options, error, message):
    kwargs = {"initial_states": 2, "duration": 0.01, "out": tmp_path / "x", **options}
    with pytest.raises(error, match=message) as caught:
        certify("paper_2dof", **kwargs)
    assert isinstance(caught.value, SfsmcError) and "\n" not in str(caught.value)
    assert not (tmp_path / "x").exists()


def test_cli_prints_the_report_and_json(tmp_path, capsys):
    argv = ["certify", "paper_1dof", "--initial-states", "3", "--duration", "0.2"]
    argv += ["--position-range", "0.3"]  # from anywhere, the explicit law diverges here
    assert _cli([*argv, "--out", str(tmp_path / "a"), "--workers", "1", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "worst settling time" in text and "within T_max tight" in text
    assert _cli([*argv, "--out", str(tmp_path / "b"), "--json", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["runs"] == 3 and summary["worst_scenario"].endswith("worst_case.toml")
    anywhere = ["certify", "paper_1dof", "--initial-states", "3", "--duration", "0.2"]
    explicit = [*anywhere, "--discretization", "explicit"]
    assert _cli([*explicit, "--out", str(tmp_path / "c"), "--no-progress"]) == 1
    assert "runs diverged" in capsys.readouterr().err
    assert _cli([*anywhere, "--out", str(tmp_path / "d"), "--no-progress"]) == 0  # implicit
    captured = capsys.readouterr()
    assert "diverged 0," in captured.out and "claim is not checked" in captured.err
    with pytest.raises(SfsmcError, match="initial-states"):
        _cli(["certify", "paper_1dof", "--initial-states", "0"])


def test_a_first_use_campaign_compiles_before_its_clock_starts(tmp_path):
    """An empty numba cache (a fresh install): the kernels compile once, announced, in the
    campaign's own process before the clock starts, and the worker loads them, so neither the
    throughput nor a chunk's wall time counts the ~10 s compile (issue 22)."""
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "campaign"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    sfsmc_command = str(Path(sys.executable).with_name("sfsmc"))
    done = subprocess.run(
        [
            sfsmc_command,
            "certify",
            "paper_2dof",
            "--initial-states",
            "4",
            "--duration",
            "0.5",
            "--workers",
            "1",
            "--out",
            str(out),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-500:]
    assert done.stderr.count("compiling the law's") == 1  # it did compile, once
    throughput = json.loads((out / "summary.json").read_text())["throughput"]
    chunk_seconds = throughput["runs_this_session"] / throughput["runs_per_second_per_worker"]
    assert chunk_seconds < 4.0, throughput  # 4 runs of 0.5 s: well under a second, not ~10 s
    assert throughput["wall_time"] < 8.0, throughput
