"""The sampled-loop analysis (sfsmc.control.sampled_loop) against the closed loop it models.

The analysis predicts, for a law and a measurement setup, the range of Lambda = M^-1 M_hat over
which the linearised loop contracts. On Panda with a proportional nominal model (mass_scale s:
Lambda = s I exactly) the prediction is checked on both sides of its boundary by simulating
the law on nominal models just inside and just beyond it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import sfsmc
from sfsmc.cases.case import design_case, simulate_case
from sfsmc.control.controllers.sfsmc import SFSMC
from sfsmc.control.measurement import MeasurementSetup, measurement_chain
from sfsmc.control.sampled_loop import (
    GAIN_MARGIN,
    LawModel,
    analyse,
    loop_matrices,
    loop_matrix,
    spectral_radius,
)
from sfsmc.exceptions import SensingError


def _design(sensing: dict, name: str = "panda", duration: float = 2.0):
    plan = sfsmc.build_plan(name, sensing=sensing, duration=duration)
    case = plan.cases[0]
    return plan, case, design_case(plan, case)


def _run_on_nominal(plan, case, design, scale: float, **law_changes):
    """The design's law on a nominal model at ``scale`` x the true masses (Lambda = scale I)."""
    robot = sfsmc.load_robot(plan.robot.name, uncertainty=sfsmc.Uncertainty(mass_scale=scale))
    law = SFSMC.from_values(robot, {**design.law_values(), **law_changes})
    result, metrics = simulate_case(plan, law, case.q0, case.v0, delta=0.3)
    return result, metrics


def _tracks(result, metrics) -> bool:
    return np.abs(result.e[-1]).max() < 1e-2 and metrics.saturated_fraction < 0.05


@pytest.mark.parametrize(
    ("sensing", "inside", "beyond"),
    [
        # the true velocity: the set-valued sign's deadbeat step; the boundary is sharp
        ({"velocity": "exact"}, 0.95, 1.05),
        # a backward difference behind one sample: tanh, the boundary conservative by < 25 %
        ({"velocity": "difference", "delay": 1}, 0.95, 1.25),
    ],
)
def test_the_predicted_stability_boundary_holds_in_simulation(sensing, inside, beyond):
    plan, case, design = _design(sensing)
    analysis = design.loop.analysis
    assert analysis.accepted and analysis.lambda_range == pytest.approx((0.8, 0.8))
    edge = analysis.lambda_stable[1]
    assert 1.2 < edge < 2.0
    assert _tracks(*_run_on_nominal(plan, case, design, inside * edge))
    try:
        outside = _run_on_nominal(plan, case, design, beyond * edge)
    except sfsmc.SfsmcError:  # it ran away
        return
    assert not _tracks(*outside)


def test_a_law_told_only_the_delay_is_predicted_unstable_and_is():
    """The delay-only Smith predictor with a backward difference (main before issue 19): the
    analysis finds it unstable, the closed loop leaves the reference; told the whole chain,
    both agree it contracts."""
    plan, case, design = _design({"velocity": "difference", "delay": 1})
    blind = dataclasses.replace(design, measurement=measurement_chain("exact", 1))
    setup = MeasurementSetup(velocity="difference", delay=1)
    law = LawModel(tde=design.tde, tde_gain=1.0, step=design.step)
    told_delay = analyse(
        blind.measurement, setup.estimator(1e-3), law, (0.8, 0.8), (0.9, 0.99), 1e-3
    )
    told_all = analyse(setup.chain(1e-3), setup.estimator(1e-3), law, (0.8, 0.8), (0.9, 0.99), 1e-3)
    assert told_delay.radius > 1.0 > told_all.radius
    bad = simulate_case(plan, blind.controller(), case.q0, case.v0, delta=0.3)
    good = simulate_case(plan, design.controller(), case.q0, case.v0, delta=0.3)
    assert not _tracks(*bad)
    assert _tracks(*good)


def test_the_matrix_is_bilinear_in_lambda_and_rho():
    setup = MeasurementSetup(velocity="observer", delay=2, position_std=5e-5)
    chain, estimator, law = setup.chain(1e-3), setup.estimator(1e-3), LawModel(tde_gain=0.3)
    matrices = loop_matrices(chain, estimator, law, 1e-3)
    for lam, rho in [(0.3, 0.2), (1.7, 0.97)]:
        direct = loop_matrix(chain, estimator, law, lam, rho, 1e-3)
        np.testing.assert_allclose(matrices.at(lam, rho), direct, atol=1e-9)
    # without a reaching step (rho = 1) the law holds S where it is: one eigenvalue 1, the rest
    # (the estimate, the observer, the delay line) inside the unit circle
    moduli = np.sort(np.abs(np.linalg.eigvals(matrices.at(0.8, 1.0))))
    assert moduli[-1] == pytest.approx(1.0, abs=1e-9) and moduli[-2] < 1.0
    assert spectral_radius(matrices.at(0.8, 0.9)) < 1.0


def test_the_design_reduces_the_reaching_step_where_the_default_is_unstable():
    """UR5 in the paper's form (Lambda = m0 M^-1 spans [0.007, 1.99]): the default settings'
    loop does not contract; the design takes a smaller reaching step, and says so."""
    plan = sfsmc.build_plan("ur5", form="paper", duration=1.0)
    design = design_case(plan, plan.cases[0])
    assert design.loop.step < 1.0 and design.loop.analysis.accepted
    assert "settings tried" in design.loop.reason
    assert design.loop.analysis.margin >= GAIN_MARGIN


def test_pinned_settings_the_loop_cannot_take_are_refused_naming_the_nearest(tmp_path):
    scenario = tmp_path / "pinned.toml"
    scenario.write_text(
        'robot = "panda"\n[uncertainty]\nmass_scale = 1.6\n[controller]\nstep = 1.0\n'
        'tde_filter = 0.0\n[sensing]\nvelocity = "difference"\ndelay = 2\n'
    )
    plan = sfsmc.build_plan(scenario, duration=1.0)
    with pytest.raises(SensingError) as info:
        design_case(plan, plan.cases[0])
    message = str(info.value)
    assert "\n" not in message
    assert "unstable for Lambda in [1.6, 1.6]" in message
    assert "nearest accepted: controller.step = " in message
    # and the nearest it names is accepted
    step = float(message.split("controller.step = ")[1].split(",")[0])
    filtered = float(message.split("tde_filter = ")[1].split(" s")[0])
    accepted = scenario.read_text().replace("step = 1.0", f"step = {step}")
    scenario.write_text(accepted.replace("tde_filter = 0.0", f"tde_filter = {filtered}"))
    plan = sfsmc.build_plan(scenario, duration=1.0)
    assert design_case(plan, plan.cases[0]).loop.analysis.accepted
