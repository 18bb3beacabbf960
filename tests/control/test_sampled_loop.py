"""The sampled-loop analysis (sfsmc.control.sampled_loop) against the closed loop it models.

The analysis predicts, for a law and a measurement setup, the range of Lambda = M^-1 M_hat over
which the linearised loop contracts. On Panda with a proportional nominal model (mass_scale s:
Lambda = s I exactly) the prediction is checked on both sides of its boundary by simulating
the law on nominal models just inside and just beyond it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import sfsmc
from sfsmc.cases.case import design_case, simulate_case
from sfsmc.control.controllers.sfsmc import SFSMC
from sfsmc.control.measurement import MeasurementSetup, measurement_chain
from sfsmc.control.sampled_loop import (
    FILTERS,
    GAIN_MARGIN,
    NOISE_SHARE,
    NOISY_TDE_FILTER,
    LawModel,
    _system_at,
    analyse,
    law_model,
    loop_matrices,
    loop_matrix,
    noise_filters,
    noise_gain,
    spectral_radius,
)
from sfsmc.exceptions import GainError, SensingError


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


# --- the estimate's filter per joint, from the position noise ---------------------------------

NOISY = {"velocity": "observer", "delay": 1, "position_noise": 5e-5}


def test_each_joint_gets_the_shortest_filter_its_noise_budget_allows():
    """UR5: the shoulder (M_hat_11 up to 3.5 kg m^2, 150 N m) needs a filter, the last wrist
    (0.014 kg m^2, 28 N m) none; each choice is the shortest whose predicted torque noise is
    within NOISE_SHARE of the effort, checked here against noise_gain itself."""
    plan, _, design = _design(NOISY, "ur5", 1.0)
    filters = design.tde_filter
    assert filters[0] > 0 and filters[-1] == 0
    a = design.loop.analysis
    setup = plan.sensing.setup()
    chain, estimator = setup.chain(plan.simulation.dt), setup.estimator(plan.simulation.dt)
    inertia = design.model_error.joint_inertia_max_nominal
    top = (a.rho_range[1], a.rho_range[1])

    def torque_std(f: float, j: int) -> float:
        law = law_model(1, f, 1.0, plan.simulation.dt)
        g = noise_gain(chain, estimator, law, a.lambda_range, top, plan.simulation.dt)
        return inertia[j] * setup.position_std * g / plan.simulation.dt

    for j, f in enumerate(filters):
        limit = NOISE_SHARE * plan.robot.effort_limit[j]
        assert torque_std(f, j) <= limit
        shorter = [c for c in (0.0, *FILTERS) if c < f]
        assert all(torque_std(c, j) > limit for c in shorter), (j, f)
    assert "filters per joint" in design.loop.reason


def test_without_noise_or_effort_limits_the_filters_are_the_floor_or_the_default():
    setup = MeasurementSetup(velocity="observer", delay=1, position_std=5e-5)
    ranges = ((0.7, 0.9), (0.0, 0.99))
    clean = dataclasses.replace(setup, position_std=0.0)
    assert noise_filters(clean, 1e-3, *ranges, [1.0, 1.0], [10.0, 10.0], floor=0.003) == (
        0.003,
        0.003,
    )
    assert noise_filters(setup, 1e-3, *ranges, [1.0], [np.inf]) == (NOISY_TDE_FILTER,)
    # Levant's differentiator without its gain L known keeps one filter on every joint
    levant = dataclasses.replace(setup, velocity="differentiator")
    assert (
        noise_filters(levant, 1e-3, *ranges, [1.0, 1e-4], [10.0, 10.0]) == (NOISY_TDE_FILTER,) * 2
    )


def test_levant_s_filters_keep_the_acceleration_noise_within_its_gain():
    """Per joint, the differentiator's filter is the shortest that also keeps 3 sigma of the
    acceleration noise within its L: a joint whose L is the disturbance a light wrist must
    follow gets none, the same joint with a small L a filter, and a larger L never asks for
    a longer one; xArm7 under the noisy encoder, which one 20 ms filter left 0.3 rad off,
    tracks."""
    base = MeasurementSetup(velocity="differentiator", delay=1, position_std=5e-5)
    ranges = ((0.7, 0.9), (0.0, 0.99))
    filters = {}
    for L in (30.0, 300.0, 3000.0, 3e5):
        setup = dataclasses.replace(base, differentiator_gain=(L, L))
        filters[L] = noise_filters(setup, 1e-3, *ranges, [1.0, 1e-4], [1e6, 1e6])
    assert filters[3e5] == (0.0, 0.0)
    assert filters[30.0][0] > 0
    longest = [max(f) for f in filters.values()]
    assert longest == sorted(longest, reverse=True)
    sensing = {**NOISY, "velocity": "differentiator", "delay": 0}
    run = sfsmc.track("xarm7", sensing=sensing, duration=6.0).cases[0]
    assert run.design.tde_filter[-1] == 0
    assert max(run.metrics.final_abs_error) < 5e-3
    assert not run.verdict.failures


def test_the_noise_gain_falls_with_the_filter_and_is_zero_for_the_true_velocity():
    dt = 1e-3
    setup = MeasurementSetup(velocity="observer", delay=1, position_std=5e-5)
    chain, estimator = setup.chain(dt), setup.estimator(dt)
    gains = [
        noise_gain(chain, estimator, law_model(1, f, 1.0, dt), (0.7, 0.9), (0.99, 0.99), dt)
        for f in (0.0, 0.005, 0.02)
    ]
    assert gains[0] > gains[1] > gains[2] > 0
    exact = MeasurementSetup()
    law = law_model(1, 0.0, 1.0, dt)
    assert noise_gain(exact.chain(dt), exact.estimator(dt), law, (0.7, 0.9), (0.9, 0.9), dt) == 0


def test_the_noise_gain_predicts_the_linear_loops_simulated_noise():
    """The H2 norm against a simulation of the same linearised system driven by white noise."""
    dt = 1e-3
    setup = MeasurementSetup(velocity="observer", delay=1, position_std=5e-5)
    law = law_model(1, 0.005, 1.0, dt)
    chain, estimator = setup.chain(dt), setup.estimator(dt)
    predicted = noise_gain(chain, estimator, law, (0.8, 0.8), (0.9, 0.9), dt)
    a, b, c, d = _system_at(chain, estimator, law, 0.8, 0.9, dt)
    rng = np.random.default_rng(0)
    state, out = np.zeros(len(b)), []
    for w in rng.standard_normal(200_000):
        out.append(c @ state + d * w)
        state = a @ state + b * w
    assert np.std(out[1000:]) == pytest.approx(predicted, rel=0.03)


def test_a_per_joint_filter_is_the_kernels_per_joint_low_pass():
    """tde_filter = [f, f, ...] is the law of tde_filter = f, sample for sample; a wrong length
    is refused naming the rule."""
    plan, case, design = _design({}, "ur5", 0.05)
    uniform = SFSMC.from_values(plan.robot, {**design.law_values(), "tde_filter": 0.01})
    listed = SFSMC.from_values(plan.robot, {**design.law_values(), "tde_filter": [0.01] * 6})
    assert listed.tde_filter == (0.01,) * 6
    reference = np.stack([case.q0, np.zeros(6), np.zeros(6)])
    for k in range(5):
        q = case.q0 + 0.01 * k
        np.testing.assert_array_equal(
            uniform(k * 1e-3, q, np.zeros(6), reference),
            listed(k * 1e-3, q, np.zeros(6), reference),
        )
    with pytest.raises(GainError, match="one or 6"):
        SFSMC.from_values(plan.robot, {**design.law_values(), "tde_filter": [0.01] * 5})


def test_the_lightest_wrist_tracks_under_noise_and_delay():
    """xArm7's last joint (1e-4 kg m^2): one 20 ms filter on every joint left it 0.37 rad off
    its reference; its own (none) tracks it, and the heavy joints keep theirs."""
    run = sfsmc.track("xarm7", sensing=NOISY, duration=6.0).cases[0]
    assert run.design.tde_filter[-1] == 0 and run.design.tde_filter[0] >= 0.005
    assert max(run.metrics.final_abs_error) < 0.02
    assert not run.verdict.failures


def test_the_predicted_actuator_lag_boundary_holds_in_simulation():
    """UR5, the law as designed without a lag (no filter, the full step): the analysis puts
    the lag it survives between 0.5 and 0.6 ms; behind 0.5 ms the law tracks, behind 0.6 ms
    it does not (docs/plants.md measured 66-97 % of the samples saturated there)."""
    plan, case, design = _design({}, "ur5", 2.0)
    a = design.loop.analysis
    law = law_model(1, 0.0, 1.0, plan.simulation.dt)
    radius = {
        lag: analyse(a.chain, a.estimator, law, a.lambda_range, a.rho_range, 1e-3, lag).radius
        for lag in (5e-4, 6e-4)
    }
    assert radius[5e-4] < 1.0 < radius[6e-4]
    outcome = {}
    for lag in (5e-4, 6e-4):
        lagged = sfsmc.build_plan("ur5", plant={"actuator_lag": lag}, duration=2.0)
        controller = SFSMC.from_values(lagged.robot, design.law_values())
        outcome[lag] = _tracks(*simulate_case(lagged, controller, case.q0, case.v0, delta=0.3))
    assert outcome == {5e-4: True, 6e-4: False}


def test_a_per_joint_filter_pinned_in_a_scenario_is_the_one_that_runs(tmp_path, capsys):
    """`[controller] tde_filter = [...]`: planned, designed, printed by `bound`; a list of
    the wrong length is refused in one line naming the rule."""
    from sfsmc.cli import main

    scenario = tmp_path / "pinned.toml"
    scenario.write_text(
        'robot = "ur5"\n[controller]\ntde_filter = [0.01, 0.01, 0, 0, 0, 0]\n'
        '[sensing]\nvelocity = "observer"\ndelay = 1\nposition_noise = 5e-5\n'
    )
    plan = sfsmc.build_plan(scenario, duration=0.1)
    design = design_case(plan, plan.cases[0])
    assert design.tde_filter == (0.01, 0.01, 0.0, 0.0, 0.0, 0.0)
    assert design.controller().tde_filter == design.tde_filter
    assert main(["bound", "--scenario", str(scenario), "--no-progress"]) == 0
    out = capsys.readouterr().out
    # under noise: the accepted step with the smallest noise gain, each step's gain printed
    assert "tde_filter [10, 10, 0, 0, 0, 0] ms, reaching step 0.25 (the accepted reaching" in out
    assert "smallest noise gain" in out and "(1: " in out and "0.25: " in out
    scenario.write_text('robot = "ur5"\n[controller]\ntde_filter = [0.01, 0.01]\n')
    assert main(["bound", "--scenario", str(scenario), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "controller.tde_filter has 2 entries; ur5 has 6 joints" in err
    assert err.count("\n") == 1


def test_the_estimate_extrapolated_over_its_age_leaves_no_offset_under_a_ramp():
    """Readings item 38: behind a delay the held estimate leaves S at h^2 delta' ((d + 1) /
    (1 - rho) + d (d + 1) / 2) / Lambda under a disturbance ramp; extrapolated by its slope,
    none (the linearised loop of the kernel's arithmetic, with the true velocity)."""
    from sfsmc.control.measurement import measurement_chain

    h, rho, lam = 1e-3, 0.75, 0.8
    for d in (0, 1, 2):
        chain = measurement_chain("exact", d)
        assert chain.age == d + 1 and chain.slope_predictor == d * (d + 1) / 2
        for slope_gain, expected in (
            (0.0, ((d + 1) / (1 - rho) + d * (d + 1) / 2) / lam),
            (0.05, 0.0),
        ):
            S, x, dh = [0.0], [], []
            slope = 0.0
            for k in range(20000):
                m = S[max(k - d, 0)]
                e = S[max(k - d - 1, 0)] + (x[k - d - 1] if k - d - 1 >= 0 else 0.0)
                d_hat = m - e if k else 0.0
                if slope_gain and k > 1:
                    slope += slope_gain * ((d_hat - dh[-1]) - slope)
                dh.append(d_hat)
                estimate = d_hat + chain.age * slope
                s_now = m + sum(x[k - j] for j in range(1, d + 1) if k - j >= 0)
                s_now += d * d_hat + chain.slope_predictor * slope
                x.append((rho - 1) * s_now - estimate)
                S.append(S[-1] + lam * x[-1] + h * (k * h))  # delta' = 1 rad/s^3
            assert S[-1] / h**2 == pytest.approx(expected, abs=1e-3)


def test_the_observer_ramp_bias_is_its_velocity_error_under_a_ramp():
    """observer_ramp_bias: the noisy encoder's observer lags a ramp of the acceleration it
    misses by 4.5 samples of the estimate's slope (readings item 38); exact sensing, none."""
    from sfsmc.control.measurement import MeasurementSetup, observer_ramp_bias

    h = 1e-3
    setup = MeasurementSetup("observer", 2, position_std=5.0e-5)
    gains = setup.estimator(h).gains
    l_q, l_v, l_d = gains
    q = v = q_hat = v_hat = d_hat = 0.0
    for k in range(20000):  # the true acceleration k h (J = 1), the observer's model a = 0
        q += h * v + h * h / 2 * (k * h) + h**3 / 6
        v += h * (k * h) + h * h / 2
        q_pred, v_pred = q_hat + h * v_hat + h * h / 2 * d_hat, v_hat + h * d_hat
        r = q - q_pred
        q_hat, v_hat, d_hat = q_pred + l_q * r, v_pred + l_v / h * r, d_hat + l_d / h**2 * r
    assert observer_ramp_bias(gains, h) == pytest.approx(-(v_hat - v) / h**2, rel=1e-4)
    assert setup.chain(h).ramp_bias == pytest.approx(4.51, abs=0.01)
    assert MeasurementSetup("exact", 0).chain(h).ramp_bias == 0.0


def test_under_noise_the_step_with_the_smallest_noise_gain_is_taken():
    """With position noise the design takes the accepted reaching step that passes the least
    encoder noise into the correction (the quarter step for the raw difference behind one
    sample, each smaller step's gain lower); an exact velocity passes none, and on that tie it
    keeps the full step, as without noise."""
    import re

    noise = {"position_noise": 5e-5, "position_resolution": 2 * math.pi / 2**20}
    chosen = {}
    for velocity, extra in (("difference", noise), ("exact", noise), ("exact", {})):
        sensing = {**extra, "velocity": velocity, "delay": 1}
        plan = sfsmc.build_plan("ur5", duration=0.1, sensing=sensing)
        chosen[velocity, bool(extra)] = design_case(plan, plan.cases[0]).loop
    difference = chosen["difference", True]
    assert difference.step == 0.25 and "smallest noise gain" in difference.reason
    gains = [float(g) for g in re.findall(r"\d: ([0-9.e+]+)", difference.reason)]
    assert len(gains) == 3 and gains[0] > gains[1] > gains[2]
    assert chosen["exact", True].step == chosen["exact", False].step
    assert "smallest noise gain" not in chosen["exact", True].reason


@pytest.mark.parametrize("tone", [None, 100.0])
def test_the_loop_holds_the_observer_s_error_dynamics_with_or_without_a_resonant_mode(tone):
    """On the nominal model (lambda = 1) the plant moves as the observer predicts, so the
    observer's estimation error evolves alone, e+ = (I - K H) F e: every eigenvalue of that
    matrix (3 states, or 5 with a mode at 100 Hz) is one of the loop's."""
    from sfsmc.control.measurement import MeasurementSetup, observer_transition
    from sfsmc.control.sampled_loop import law_model, loop_matrix

    h = 1e-3
    setup = MeasurementSetup(
        "observer", 1, position_std=5e-5, observer_resonance=tone, observer_resonance_rate=2e3
    )
    estimator = setup.estimator(h)
    m = 5 if tone else 3
    assert len(estimator.gains) == m
    F = observer_transition(h, estimator.resonance)
    K = np.array(
        [estimator.gains[0], estimator.gains[1] / h, *(g / h**2 for g in estimator.gains[2:])]
    )
    error = (np.eye(m) - np.outer(K, np.eye(m)[0])) @ F
    loop = np.linalg.eigvals(
        loop_matrix(setup.chain(h), estimator, law_model(1, 0.0, 1.0, h), 1.0, 0.5, h)
    )
    for pole in np.linalg.eigvals(error):
        assert np.min(np.abs(loop - pole)) < 1e-6, pole
