"""Sensing in the closed loop (issue 12): what the controller sees, end to end.

The measurement chain itself (quantization, noise, estimators, delay line) is tested in
test_sensing.py; here it is wired into the loops, the plan, the CLI and certify.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sfsmc.campaign.certify import certify
from sfsmc.cases.case import design_case, simulate_case
from sfsmc.cases.plan import build_plan
from sfsmc.cases.track import track
from sfsmc.cli import main
from sfsmc.control.controllers.sfsmc import SFSMC
from sfsmc.exceptions import ScenarioError
from sfsmc.simulation.batch import simulate_batch
from sfsmc.simulation.loop import simulate
from sfsmc.simulation.results import SimulationResult
from sfsmc.simulation.sensing import SensingSettings

ENCODER = 2 * math.pi / 2**20
REALISTIC = {"position_resolution": ENCODER, "position_noise": 5e-5, "delay": 1}


def _loop(name: str, sensing=None, duration: float = 0.3):
    plan = build_plan(name, duration=duration, samples=128, sensing=sensing)
    case = plan.cases[0]
    return plan, case, design_case(plan, case)


def test_exact_sensing_with_no_delay_is_todays_run_bit_for_bit(tmp_path):
    plain = track("paper_2dof", duration=0.3, samples=128).cases[0].result
    exact = {"velocity": "exact", "delay": 0, "position_noise": 0.0}
    sensed = track("paper_2dof", duration=0.3, samples=128, sensing=exact).cases[0].result
    for name in ("q", "v", "tau", "S"):
        np.testing.assert_array_equal(getattr(sensed, name), getattr(plain, name))
    assert sensed.q_measured is None  # the true state: nothing else to record


@pytest.mark.parametrize("delay", [1, 3])
def test_a_delay_shows_as_a_shift_of_exactly_that_many_samples(delay):
    plan, case, law = _loop("paper_2dof", {"delay": delay})
    result, _ = simulate_case(plan, law.controller(), case.q0, case.v0, delta=0.3)
    np.testing.assert_array_equal(result.q_measured[delay:], result.q[:-delay])
    np.testing.assert_array_equal(result.v_measured[delay:], result.v[:-delay])
    np.testing.assert_array_equal(result.q_measured[:delay], np.repeat(result.q[:1], delay, 0))


def test_runs_are_deterministic_by_seed_and_a_batch_draws_each_run_s_stream():
    plan, case, law = _loop("ur5", {**REALISTIC, "velocity": "difference"}, duration=0.1)
    rng = np.random.default_rng(0)
    q0 = case.q0 + rng.uniform(-0.05, 0.05, (3, plan.robot.nv))
    v0 = np.zeros_like(q0)
    args = (plan.robot, law.controller(), plan.reference, plan.disturbance)
    batch = simulate_batch(*args, q0, v0, duration=0.1, record=True, sensing=plan.sensing)
    again = simulate_batch(*args, q0, v0, duration=0.1, record=True, sensing=plan.sensing)
    np.testing.assert_array_equal(batch.trajectories["tau"], again.trajectories["tau"])
    for b in range(3):  # run b of the batch is the single run that draws stream b
        stream = SensingSettings(**{**plan.sensing.__dict__, "stream": b})
        single = simulate(*args, q0[b], v0[b], duration=0.1, sensing=stream)
        np.testing.assert_allclose(batch.trajectories["q_measured"][b], single.q_measured, 0, 1e-12)
        np.testing.assert_allclose(batch.trajectories["tau"][b], single.tau, 0, 1e-9)
    reseeded = SensingSettings(**{**plan.sensing.__dict__, "seed": 1})
    other = simulate_batch(*args, q0, v0, duration=0.1, record=True, sensing=reseeded)
    assert not np.array_equal(other.trajectories["q_measured"], batch.trajectories["q_measured"])
    assert np.all(batch.velocity_error_rms > 0)


def test_the_implicit_law_compensates_a_known_measurement_delay():
    """One sample of delay on Panda: the law's prediction (the corrections sent since, with the
    lumped-uncertainty estimate) keeps it on the reference; told no delay, it is far off."""
    plan, case, law = _loop("panda", {"delay": 1}, duration=4.0)
    told, _ = simulate_case(plan, law.controller(), case.q0, case.v0, delta=0.3)
    blind = SFSMC.from_values(plan.robot, {**law.law_values(), "measurement": None})
    untold, _ = simulate_case(plan, blind, case.q0, case.v0, delta=0.3)
    assert np.abs(told.e[-1]).max() < 1e-4
    assert np.abs(untold.e[-1]).max() > 100 * np.abs(told.e[-1]).max()


@pytest.mark.parametrize(
    ("name", "sensing"),
    [
        ("panda", {"velocity": "difference"}),
        ("ur5", {"velocity": "filtered", "filter_cutoff": 50.0}),
        ("paper_2dof", {"velocity": "differentiator"}),
    ],
)
def test_an_estimated_velocity_still_tracks_the_default_case(name, sensing):
    """A deadbeat step on a lagging velocity estimate alternates and saturates (Panda with a
    backward difference: IAE 3.1 rad, 98 % saturated): the design must pick tanh switching,
    and a TDE no faster than a velocity filter, by itself."""
    run = track(name, duration=2.0, sensing=sensing)
    outcome = run.cases[0]
    assert outcome.design.gains.switching == "tanh"
    assert outcome.metrics.saturated_fraction < 0.01
    assert max(outcome.metrics.final_abs_error) < 1e-3
    exact = _loop(name)[2]
    assert exact.gains.switching == "unit"  # the true velocity keeps the set-valued sign


def test_track_cli_records_what_the_controller_measured(capsys, tmp_path):
    out = tmp_path / "run"
    sensing = "velocity=filtered,filter_cutoff=50,delay=1,position_noise=5e-5"
    argv = ["track", "ur5", "--duration", "0.3", "--samples", "128", "--no-progress", "--json"]
    assert main([*argv, "--sensing", sensing, "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    metrics = summary["cases"]["sfsmc"]["metrics"]
    assert summary["sensing"]["velocity"] == "filtered" and summary["sensing"]["delay"] == 1
    assert len(metrics["velocity_error_rms"]) == 6 and min(metrics["velocity_error_rms"]) > 0
    result = SimulationResult.load(out / "trajectory.npz")
    assert result.q_measured.shape == result.q.shape == result.v_measured.shape
    noise = result.q_measured[1:] - result.q[:-1]  # one sample late, plus the noise
    assert 2e-5 < noise.std() < 1e-4


@pytest.mark.parametrize(
    ("sensing", "words"),
    [
        ("delay=-1", "sensing.delay = -1 must be an integer number of samples >= 0"),
        ("delay=0.5", "sensing.delay = 0.5 must be an integer"),
        ("position_noise=-1e-3", "sensing.position_noise = -0.001 must be finite and >= 0"),
        ("velocity=magic", "accepted: exact, difference, filtered, differentiator"),
        ("noise=1", "unknown key 'noise'"),
        ("delay", "'delay' is not KEY=VALUE"),
    ],
)
def test_bad_sensing_is_refused_with_one_line(capsys, tmp_path, sensing, words):
    status = main(["track", "paper_2dof", "--sensing", sensing, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert status == 2 and words in err and "\n" not in err, err
    assert not (tmp_path / "x").exists()


def test_an_online_reference_starts_where_the_robot_is_measured(tmp_path):
    scenario = tmp_path / "online.toml"
    scenario.write_text(
        'robot = "ur5"\n[reference]\nkind = "online"\n'
        "waypoints = [[0.5, -1.0, 1.2, 0.0, 1.5, 0.0]]\nmax_acceleration = 3.0\nmax_jerk = 30.0\n"
        "[initial_state]\nq = [0.0, -1.5, 1.5, 0.0, 1.5, 0.0]\nv = [0.3, 0, 0, 0, 0, 0]\n"
        "[sensing]\nposition_resolution = 1e-4\n"
    )
    plan = build_plan(scenario, duration=0.2, samples=128)
    q_d, v_d, _ = plan.reference.evaluate(np.array([0.0]))
    measured = np.round(plan.cases[0].q0 / 1e-4) * 1e-4  # the encoder's reading of q0
    np.testing.assert_allclose(q_d[0], measured, atol=1e-12)
    np.testing.assert_allclose(v_d[0], plan.cases[0].v0, atol=1e-12)
    other = plan.reference_from(plan.cases[0].q0 + 0.1, np.zeros(6))
    assert not np.allclose(other.evaluate(np.array([0.0]))[0], q_d)
    beyond = scenario.read_text().replace("max_jerk = 30.0", "max_jerk = 30.0\nmax_velocity = 9.0")
    scenario.write_text(beyond)
    with pytest.raises(ScenarioError, match=r"exceeds joint .* URDF velocity limit"):
        build_plan(scenario)


def test_certify_under_sensing_is_chunk_independent_and_replays_its_worst_run(tmp_path):
    options = {"initial_states": 4, "duration": 0.3, "position_range": 0.2, "workers": 1}
    sensing = {**REALISTIC, "velocity": "difference"}
    one = certify("paper_2dof", **options, chunk_size=4, sensing=sensing, out=tmp_path / "a")
    two = certify("paper_2dof", **options, chunk_size=1, sensing=sensing, out=tmp_path / "b")
    for key in ("final_abs_error", "velocity_error_rms", "max_abs_torque"):
        np.testing.assert_array_equal(one.runs[key], two.runs[key])
    assert one.summary["velocity_error"]["rms_max"] > 0
    worst = one.summary["worst_run"]
    replay = track(one.summary["worst_scenario"]).cases[0]
    np.testing.assert_allclose(
        np.abs(replay.result.e[-1]), one.runs["final_abs_error"][worst], atol=1e-12
    )
