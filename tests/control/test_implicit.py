"""The implicit SFSMC law in the loop (issue 10): limits, stability from far away, its bounds.

The scalar solve itself is tested in test_discretization.py.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

from sfsmc.cases.case import design_case, simulate_case
from sfsmc.cases.plan import build_plan
from sfsmc.cli import main
from sfsmc.control.controllers.sfsmc import SFSMC
from sfsmc.control.design import design
from sfsmc.control.discretization import implicit_root
from sfsmc.control.gains import SFSMCGains
from sfsmc.exceptions import BoundsError, GainError, ScenarioError, SfsmcWarning
from sfsmc.model.robot import load_robot
from sfsmc.model.uncertainty import Uncertainty
from sfsmc.simulation.batch import simulate_batch
from sfsmc.simulation.loop import simulate

from ..conftest import cached_robot


def _pair(robot, dt: float):
    """The paper-form law, explicit and implicit at step dt, with the same gains and sigma."""
    explicit = design(robot, SFSMCGains(), form="paper", samples=256, discretization="explicit")
    values = explicit.law_values()
    implicit = dict(values, discretization="implicit", dt=dt, tde=0)
    return SFSMC.from_values(robot, values), SFSMC.from_values(robot, implicit)


def test_the_implicit_law_tends_to_the_explicit_one_as_h_goes_to_zero(paper_arm):
    rng = np.random.default_rng(0)
    q, v = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
    reference = np.array([rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)])
    gaps = []
    for h in (1e-3, 1e-4, 1e-5, 1e-6):
        explicit, implicit = _pair(paper_arm, h)
        gaps.append(np.abs(implicit(0.0, q, v, reference) - explicit(0.0, q, v, reference)).max())
    assert gaps[0] > 1e-4  # the two laws differ at 1 kHz ...
    for coarse, fine in itertools.pairwise(gaps):  # ... by O(h)
        assert 0.05 < fine / coarse < 0.2
    assert gaps[-1] < 1e-4 * np.abs(explicit(0.0, q, v, reference)).max()


def test_the_reaching_sequence_keeps_its_bound_in_samples():
    gains = SFSMCGains()
    design_ = design(cached_robot("ur5"), gains, samples=256)
    bound = design_.implicit
    k1 = k2 = 5.0  # the inertia-shaped law's Table 1 gains, as accelerations
    w, h = 0.01 / 1e-3, 1e-3  # the band h w of the bound's statement (SAMPLES_BAND)
    s, count = 100.0, 0
    while s != 0.0:
        s = float(implicit_root(s, h, h * w, k1, 2.5, k2, 0.5, 100.0, False))
        count += 1
        assert count < 10 * bound.reaching_samples
    assert count <= bound.reaching_samples
    assert bound.reaching_samples * h < 2 * bound.T_r  # fixed time: a log term beyond the flow


def test_panda_from_far_away_converges_within_its_limits():
    """Anywhere in the joint limits, +-1 rad/s: no divergence, torques and speeds within the
    URDF's, on the reference by T_max (the bare name's defaults: implicit, effort limits on)."""
    plan = build_plan("panda", samples=256)
    robot = plan.robot
    law = design_case(plan, plan.cases[0])
    rng = np.random.default_rng(3)
    q0 = rng.uniform(robot.lower, robot.upper, (3, robot.nv))
    v0 = rng.uniform(-1, 1, (3, robot.nv))
    duration = math.ceil(law.t_max)
    batch = simulate_batch(
        robot,
        law.controller(),
        plan.reference,
        plan.disturbance,
        q0,
        v0,
        duration=duration,
        effort_limits=True,
        record=True,
    )
    assert not batch.diverged.any()
    assert np.all(batch.settling_time_delta <= law.t_max)
    assert np.all(batch.final_abs_error < 1e-2)
    assert np.all(np.abs(batch.trajectories["tau_commanded"]) <= robot.effort_limit + 1e-9)
    after_start = batch.trajectories["v"][:, 200:]  # past the +-1 rad/s start's transient
    assert np.all(np.abs(after_start) <= robot.velocity_limit)


def _paper_case(discretization: str, switching: str):
    plan = build_plan("paper_table2", duration=3.0, samples=256, discretization=discretization)
    case = plan.cases[0]
    case = dataclasses.replace(case, gains=dataclasses.replace(case.gains, switching=switching))
    controller = design_case(plan, case).controller()
    return simulate_case(plan, controller, case.q0, case.v0, delta=0.3)[1]


def test_with_the_sign_the_explicit_law_chatters_and_the_implicit_one_does_not():
    """The paper's case (form paper, eq 72) with unit switching: the held sign of eq 43 chatters
    at the sample rate; the implicit step lands on S = 0 instead."""
    explicit, implicit = _paper_case("explicit", "unit"), _paper_case("implicit", "unit")
    assert min(explicit.chattering) > 10.0 > 1.0 > max(implicit.chattering)
    assert implicit.iae < 0.1 * explicit.iae and implicit.eci < explicit.eci


def test_the_paper_case_with_the_implicit_law_rejects_the_disturbance(capsys, tmp_path):
    def run(*extra):
        argv = ["track", "paper_table2", "--duration", "3", "--samples", "256", "--json"]
        status = main([*argv, "--no-progress", "--out", str(tmp_path / str(len(extra))), *extra])
        assert status == 0
        return json.loads(capsys.readouterr().out)["cases"]["sfsmc"]["metrics"]

    explicit, implicit = run(), run("--discretization", "implicit")
    assert implicit["iae"] < 0.1 * explicit["iae"]  # the time-delay estimate cancels eq 72
    assert implicit["eci"] == pytest.approx(explicit["eci"], rel=0.01)  # at the same effort


def test_bound_and_track_agree_on_the_law_s_t_max(capsys, tmp_path):
    assert main(["bound", "ur5", "--json", "--samples", "256"]) == 0
    bound = json.loads(capsys.readouterr().out)
    argv = ["track", "ur5", "--duration", "0.05", "--samples", "256", "--json", "--no-progress"]
    main([*argv, "--out", str(tmp_path / "run")])
    track = json.loads(capsys.readouterr().out)
    assert track["T_max"] == bound["T_max"] <= 10.0
    assert track["paper"] == bound["paper"]
    assert track["discretization"] == bound["discretization"] == "implicit"


def test_an_unknown_discretization_is_refused_with_the_accepted_ones(paper_arm, capsys, tmp_path):
    with pytest.raises(GainError, match="'euler' is not one of implicit, explicit"):
        design(paper_arm, SFSMCGains(), discretization="euler")
    scenario = tmp_path / "bad.toml"
    scenario.write_text('robot = "paper_2dof"\n[controller]\ndiscretization = "euler"\n')
    with pytest.raises(ScenarioError, match="'euler' is not one of implicit, explicit"):
        build_plan(scenario)
    with pytest.raises(SystemExit):
        main(["track", "paper_2dof", "--discretization", "euler"])
    assert "explicit" in capsys.readouterr().err


def test_a_nominal_model_too_far_for_the_estimate_is_refused():
    """Nominal link masses 4x the true ones: Lambda = M^-1 M_hat reaches 2.67, beyond 2."""
    robot = load_robot("paper_2dof", uncertainty=Uncertainty(mass_scale=4.0))  # armature kept
    with pytest.raises(BoundsError, match=r"M\^-1 M_n lie in \[1\.0\d*, 2\.6.*within \(0, 2\)"):
        design(robot, SFSMCGains(), form="inertia_shaped", samples=128)


def test_the_loop_warns_when_it_clips_what_the_implicit_law_does_not_know(paper_arm):
    law = design(paper_arm, SFSMCGains(), samples=128).controller()  # no effort box
    args = (build_plan("paper_2dof").reference, build_plan("paper_2dof").disturbance)
    with pytest.warns(SfsmcWarning, match="winds up"):
        simulate(paper_arm, law, *args, [1.0, 1.5], duration=0.01, effort_limits=True)
