"""Tests of sfsmc.simulation.sensing: quantization, noise, velocity estimators, delay, settings.

Quantization and delay are checked exactly (bit for bit), the estimators against closed forms
(backward difference, the filter's steady-state frequency response, white-noise variances) and
the differentiator's backward-difference accuracy.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sfsmc.control.controllers import Controller
from sfsmc.control.design import design
from sfsmc.control.gains import SFSMCGains
from sfsmc.exceptions import ScenarioError, SimulationError
from sfsmc.simulation.disturbances import PaperEq72
from sfsmc.simulation.loop import simulate
from sfsmc.simulation.references import PaperExponential
from sfsmc.simulation.sensing import VELOCITY_ESTIMATORS, SensingSettings, Sensor, noise_generator

DT = 1e-3
ENCODER = 2 * math.pi / 2**20  # 2^20 counts per turn [rad]

ESTIMATOR_SETTINGS = {
    "exact": {},
    "difference": {},
    "filtered": {"filter_cutoff": 40.0},
    "differentiator": {"differentiator_gain": 1e5},
    "observer": {},
}


def no_model(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The observer's nominal model of these tests: no acceleration known (its d_hat infers it)."""
    return np.zeros_like(v)


def make_sensor(settings: SensingSettings, dt: float, n: int, **options) -> Sensor:
    return Sensor(settings, dt, n, acceleration=no_model, **options)


def trace(sensor: Sensor, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Measurements of a whole known trajectory (K, *shape), after a reset at its start."""
    sensor.reset(q[0], v[0])
    out = [sensor.measure(q[m], v[m], np.zeros_like(q[m])) for m in range(len(q))]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def sine(amplitude: float, omega: float, steps: int, n: int = 3) -> tuple[np.ndarray, ...]:
    t = np.arange(steps) * DT
    phase = np.arange(n)  # one phase per joint
    q = amplitude * np.sin(omega * t[:, None] + phase)
    v = amplitude * omega * np.cos(omega * t[:, None] + phase)
    return t, q, v


# --- identity and exactness --------------------------------------------------------------------


@pytest.mark.parametrize("runs", [None, 4])
def test_exact_without_delay_returns_the_true_arrays_themselves(runs):
    sensor = make_sensor(SensingSettings(), DT, 7, runs=runs)
    shape = (7,) if runs is None else (runs, 7)
    rng = np.random.default_rng(0)
    q0, v0 = rng.normal(size=shape), rng.normal(size=shape)
    sensor.reset(q0, v0)
    for _ in range(3):
        q, v = rng.normal(size=shape), rng.normal(size=shape)
        q_meas, v_meas = sensor.measure(q, v)
        assert q_meas is q and v_meas is v


def test_quantization_rounds_to_the_nearest_multiple_of_the_resolution():
    sensor = make_sensor(SensingSettings(position_resolution=ENCODER, velocity="difference"), DT, 3)
    _, q, v = sine(1.3, 2.0, 500)
    q_meas, v_meas = trace(sensor, q, v)
    counts = q_meas / ENCODER
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)  # on the grid
    np.testing.assert_array_equal(q_meas, np.rint(q / ENCODER) * ENCODER)
    np.testing.assert_array_equal(np.rint(q_meas / ENCODER) * ENCODER, q_meas)  # idempotent
    assert np.max(np.abs(q_meas - q)) <= ENCODER / 2 * (1 + 1e-9)
    # the difference velocity sees whole counts only
    steps = v_meas[1:] * DT / ENCODER
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)


@pytest.mark.parametrize("velocity", VELOCITY_ESTIMATORS)
@pytest.mark.parametrize("delay", [1, 3])
def test_a_delay_of_k_samples_is_an_exact_shift_of_k_samples(velocity, delay):
    common = {"position_noise": 1e-4, "position_resolution": 1e-5, "velocity": velocity}
    common |= ESTIMATOR_SETTINGS[velocity]
    now = make_sensor(SensingSettings(**common), DT, 3)
    late = make_sensor(SensingSettings(**common, delay=delay), DT, 3)
    _, q, v = sine(0.8, 3.0, 300)
    q_now, v_now = trace(now, q, v)
    q_late, v_late = trace(late, q, v)
    np.testing.assert_array_equal(q_late[delay:], q_now[:-delay])
    np.testing.assert_array_equal(v_late[delay:], v_now[:-delay])
    # before the start: the first sample's measurement
    np.testing.assert_array_equal(q_late[:delay], np.repeat(q_now[:1], delay, axis=0))
    np.testing.assert_array_equal(v_late[:delay], np.repeat(v_now[:1], delay, axis=0))


@pytest.mark.parametrize("velocity", VELOCITY_ESTIMATORS)
@pytest.mark.parametrize("delay", [0, 2])
def test_results_do_not_change_when_the_caller_updates_its_arrays_in_place(velocity, delay):
    # the loop may integrate q and v in place: the sensor must keep no reference to them
    settings = SensingSettings(velocity=velocity, delay=delay, **ESTIMATOR_SETTINGS[velocity])
    _, q, v = sine(0.8, 3.0, 50)
    expected = trace(make_sensor(settings, DT, 3), q, v)  # fresh arrays at every sample
    sensor = make_sensor(settings, DT, 3)
    q_live, v_live = q[0].copy(), v[0].copy()
    sensor.reset(q_live, v_live)
    seen = []
    for m in range(len(q)):
        q_live[:], v_live[:] = q[m], v[m]  # the caller's arrays, overwritten in place
        q_meas, v_meas = sensor.measure(q_live, v_live, np.zeros_like(q_live))
        seen.append((q_meas.copy(), v_meas.copy()) if q_meas is q_live else (q_meas, v_meas))
    np.testing.assert_array_equal([s[0] for s in seen], expected[0])
    np.testing.assert_array_equal([s[1] for s in seen], expected[1])


# --- noise -------------------------------------------------------------------------------------


def test_runs_are_deterministic_by_seed_and_reset_replays_them():
    settings = SensingSettings(position_noise=1e-3, velocity="difference", seed=11)
    _, q, v = sine(1.0, 1.0, 200)
    first = trace(make_sensor(settings, DT, 3), q, v)
    sensor = make_sensor(settings, DT, 3)
    second, third = trace(sensor, q, v), trace(sensor, q, v)  # reset restarts the stream
    other = trace(
        make_sensor(SensingSettings(position_noise=1e-3, velocity="difference"), DT, 3), q, v
    )
    for a, b in ((first, second), (first, third)):
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(first[0], other[0])


#: Settings whose estimator changes within a run or carries more state: the differentiator's
#: switch to its tracking gain at sample 200, the observer's resonant mode at 100 Hz.
SCHEDULED = {
    "differentiator": {
        "differentiator_gain": 1e5,
        "differentiator_tracking_gain": 5.0,
        "differentiator_switch_time": 0.2,
    },
    "observer": {"observer_resonance": 100.0, "observer_resonance_rate": 1e3},
}


@pytest.mark.parametrize(
    ("velocity", "extra"),
    [(v, ESTIMATOR_SETTINGS[v]) for v in VELOCITY_ESTIMATORS] + list(SCHEDULED.items()),
)
def test_a_batch_equals_its_runs_one_by_one(velocity, extra):
    settings = SensingSettings(position_noise=2e-4, velocity=velocity, seed=5, **extra)
    _, q, v = sine(0.5, 4.0, 600)
    offsets = np.array([0.0, 0.1, -0.2, 0.3])[:, None, None]
    q_batch, v_batch = q[None] + offsets, np.repeat(v[None], 4, axis=0)  # (B, K, n)
    batch = make_sensor(settings, DT, 3, runs=4)
    q_meas, v_meas = trace(batch, q_batch.transpose(1, 0, 2), v_batch.transpose(1, 0, 2))
    chunk = make_sensor(settings, DT, 3, runs=2, first_run=2)  # a batch split in chunks
    q_chunk, v_chunk = trace(chunk, q_batch[2:].transpose(1, 0, 2), v_batch[2:].transpose(1, 0, 2))
    for b in range(4):
        single = make_sensor(settings, DT, 3, first_run=b)
        q_one, v_one = trace(single, q_batch[b], v_batch[b])
        np.testing.assert_array_equal(q_meas[:, b], q_one)
        np.testing.assert_array_equal(v_meas[:, b], v_one)
        if b >= 2:
            np.testing.assert_array_equal(q_chunk[:, b - 2], q_one)
            np.testing.assert_array_equal(v_chunk[:, b - 2], v_one)


def test_noise_is_white_with_the_given_standard_deviation_and_independent_across_runs():
    sigma, steps, runs = 5e-5, 20000, 3
    sensor = make_sensor(
        SensingSettings(position_noise=sigma, velocity="difference"), DT, 2, runs=runs
    )
    q, v = np.zeros((steps, runs, 2)), np.zeros((steps, runs, 2))
    q_meas, v_meas = trace(sensor, q, v)
    noise = q_meas.reshape(steps, -1)
    assert np.all(np.abs(noise.std(axis=0) / sigma - 1) < 0.03)
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * sigma / math.sqrt(steps))
    correlation = np.corrcoef(noise.T)
    assert np.max(np.abs(correlation - np.eye(len(correlation)))) < 0.04
    lag = np.mean(noise[1:] * noise[:-1], axis=0) / sigma**2  # white: no lag-1 correlation
    assert np.all(np.abs(lag) < 0.04)
    # the backward difference of white noise: std sqrt(2) sigma / dt
    assert np.all(
        np.abs(v_meas[1:].reshape(steps - 1, -1).std(axis=0) * DT / sigma / 2**0.5 - 1) < 0.03
    )
    # the stream is the documented generator's
    expected = noise_generator(0, 1).standard_normal((steps, 2)) * sigma
    np.testing.assert_array_equal(q_meas[:, 1], expected)


# --- velocity estimators on known signals --------------------------------------------------------


def test_difference_is_the_backward_difference_with_its_h_over_2_lag():
    amplitude, omega = 0.7, 5.0
    _, q, v = sine(amplitude, omega, 2000)
    _, v_meas = trace(make_sensor(SensingSettings(velocity="difference"), DT, 3), q, v)
    np.testing.assert_array_equal(v_meas[0], v[0])  # the first sample: the initial velocity
    np.testing.assert_array_equal(v_meas[1:], (q[1:] - q[:-1]) / DT)
    error = np.abs(v_meas - v)[1:].max()
    assert error == pytest.approx(amplitude * omega**2 * DT / 2, rel=0.02)  # ~ |a| dt / 2


def test_filtered_matches_the_steady_state_response_of_the_discrete_filter():
    amplitude, omega, cutoff = 0.7, 8.0, 15.0
    t, q, v = sine(amplitude, omega, 3000)
    _, v_meas = trace(
        make_sensor(SensingSettings(velocity="filtered", filter_cutoff=cutoff), DT, 3), q, v
    )
    alpha = 1 - math.exp(-2 * math.pi * cutoff * DT)
    z = np.exp(1j * omega * DT)
    gain = alpha / (1 - (1 - alpha) / z) * (1 - 1 / z) / DT  # low-pass(z) x difference(z)
    phase = np.arange(3)
    expected = np.imag(amplitude * gain * np.exp(1j * (omega * t[:, None] + phase)))
    late = t > 1.0  # ~94 time constants: the transient is gone
    np.testing.assert_allclose(v_meas[late], expected[late], atol=1e-9)
    # it lags: the error is far larger than the difference's
    assert np.abs(v_meas - v)[late].max() > 10 * amplitude * omega**2 * DT / 2


def test_filtered_noise_has_the_closed_form_variance():
    sigma, cutoff, steps = 1e-4, 20.0, 40000
    settings = SensingSettings(position_noise=sigma, velocity="filtered", filter_cutoff=cutoff)
    _, v_meas = trace(make_sensor(settings, DT, 4), np.zeros((steps, 4)), np.zeros((steps, 4)))
    alpha = 1 - math.exp(-2 * math.pi * cutoff * DT)
    # y = alpha/dt (w_m - alpha sum_j (1-alpha)^(j-1) w_(m-j)): var = (alpha sigma/dt)^2 2/(2-alpha)
    expected = alpha * sigma / DT * math.sqrt(2 / (2 - alpha))
    assert np.all(np.abs(v_meas[1000:].std(axis=0) / expected - 1) < 0.05)


def test_differentiator_velocity_converges_to_the_backward_difference_accuracy():
    amplitude, omega = 0.7, 5.0
    t, q, v = sine(amplitude, omega, 4000)
    jerk = amplitude * omega**3
    settings = SensingSettings(
        velocity="differentiator", differentiator_order=2, differentiator_gain=1.5 * jerk
    )
    _, v_meas = trace(make_sensor(settings, DT, 3), q, v)
    np.testing.assert_array_equal(v_meas[0], v[0])
    error = np.abs(v_meas - v)[t > 1.0].max()
    assert error <= jerk * DT**2 / 3 * 1.05  # BDF2: dt^2 |q'''| / 3
    assert error < amplitude * omega**2 * DT / 2 / 100  # 100 x better than the difference


def test_exact_velocity_ignores_position_noise():
    settings = SensingSettings(position_noise=1e-3, position_resolution=1e-4)
    _, q, v = sine(0.5, 2.0, 100)
    q_meas, v_meas = trace(make_sensor(settings, DT, 3), q, v)
    np.testing.assert_array_equal(v_meas, v)
    assert not np.array_equal(q_meas, q)


# --- settings ------------------------------------------------------------------------------------


def test_from_mapping_builds_the_settings_and_fills_the_defaults():
    settings = SensingSettings.from_mapping(
        {
            "position_resolution": ENCODER,
            "position_noise": 5e-5,
            "velocity": "differentiator",
            "delay": 1,
            "seed": 3,
        }
    )
    assert settings.differentiator_order == 1 and settings.differentiator_gain == "auto"
    assert settings.delay == 1 and not settings.is_identity
    assert SensingSettings.from_mapping({}).is_identity
    gains = SensingSettings.from_mapping(
        {"velocity": "differentiator", "differentiator_gain": [1.0, 2.0]}
    )
    assert gains.differentiator_gain == (1.0, 2.0)


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"position_noise": -1e-3}, "sensing.position_noise = -0.001 must be finite and >= 0"),
        ({"position_resolution": math.nan}, "sensing.position_resolution = nan must be finite"),
        ({"position_noise": "big"}, "sensing.position_noise = 'big' must be a number"),
        (
            {"velocity": "kalman"},
            "sensing.velocity = 'kalman' is not known; accepted: exact, difference, filtered, "
            "differentiator",
        ),
        ({"delay": 1.5}, "sensing.delay = 1.5 must be an integer number of samples >= 0"),
        ({"delay": -1}, "sensing.delay = -1 must be an integer number of samples >= 0"),
        ({"delay": True}, "sensing.delay = True must be an integer"),
        ({"seed": -2}, "sensing.seed = -2 must be an integer >= 0"),
        ({"velocity": "filtered"}, "sensing.filter_cutoff is required by velocity = 'filtered'"),
        ({"velocity": "filtered", "filter_cutoff": 0}, "filter_cutoff = 0 must be finite and > 0"),
        ({"filter_cutoff": 30.0}, "filter_cutoff = 30 is only used by velocity = 'filtered'"),
        ({"differentiator_order": 2}, "is only used by velocity = 'differentiator'"),
        (
            {"velocity": "differentiator", "differentiator_order": 7},
            "sensing.differentiator_order = 7 must be an integer from 1 to 5",
        ),
        (
            {"velocity": "differentiator", "differentiator_gain": -3},
            "sensing.differentiator_gain = -3 must be 'auto', a number > 0 or one per joint",
        ),
        (
            {"velocity": "differentiator", "differentiator_gain": "big"},
            "differentiator_gain = 'big' must be 'auto'",
        ),
        (
            {"noise": 1e-3},
            "sensing: unknown key 'noise' (accepted: position_resolution, position_noise, "
            "velocity, filter_cutoff, differentiator_order, differentiator_gain, "
            "differentiator_tracking_gain, differentiator_switch_time, observer_rate, "
            "observer_resonance, observer_resonance_rate, delay, seed, stream)",
        ),
        (
            {
                "velocity": "differentiator",
                "differentiator_gain": 40.0,
                "differentiator_switch_time": 0.5,
            },
            "sensing.differentiator_switch_time = 0.5 needs a differentiator_tracking_gain",
        ),
        (
            {
                "velocity": "differentiator",
                "position_noise": 5e-5,
                "differentiator_switch_time": -0.1,
            },
            "sensing.differentiator_switch_time = -0.1 must be 'auto' or a number >= 0 [s]",
        ),
        (
            {"velocity": "differentiator", "differentiator_tracking_gain": [1.0, 0.0]},
            "sensing.differentiator_tracking_gain = [1, 0] must be 'auto', a number > 0",
        ),
        (
            {"velocity": "difference", "differentiator_tracking_gain": 3.0},
            "differentiator_tracking_gain = 3 is only used by velocity = 'differentiator'",
        ),
    ],
)
def test_bad_settings_are_refused_with_one_line(table, match):
    with pytest.raises(ScenarioError) as info:
        SensingSettings.from_mapping(table)
    assert match in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (
            lambda: make_sensor(SensingSettings(velocity="filtered", filter_cutoff=600.0), DT, 2),
            "sensing.filter_cutoff = 600 Hz must be below the Nyquist frequency 500 Hz",
        ),
        (
            lambda: make_sensor(SensingSettings(velocity="differentiator"), DT, 2),
            "differentiator_gain = 'auto' must be resolved from the robot first",
        ),
        (
            lambda: make_sensor(
                SensingSettings(velocity="differentiator", differentiator_gain=(1.0, 2.0, 3.0)),
                DT,
                2,
            ),
            "differentiator_gain has 3 values, expected 1 or n = 2",
        ),
        (lambda: make_sensor(SensingSettings(), 0.0, 2), "dt = 0.0 must be a finite number > 0"),
        (lambda: make_sensor(SensingSettings(), DT, 2).reset(np.zeros(3), np.zeros(3)), "shape"),
    ],
)
def test_bad_sensor_arguments_are_refused_with_one_line(build, match):
    with pytest.raises(ScenarioError, match=match) as info:
        build()
    assert "\n" not in str(info.value)


def test_measure_before_reset_is_refused():
    with pytest.raises(SimulationError, match=r"before Sensor\.reset"):
        make_sensor(SensingSettings(velocity="difference"), DT, 2).measure(np.zeros(2), np.zeros(2))


def test_auto_gain_is_resolved_per_joint_from_the_accelerations_the_run_needs():
    """L = lipschitz_constant(2 max |a_d| + K1 |S0|^nu1 + K2 |S0|^nu2 + max |d| (M^-1)_ii): the
    reference's and the reaching law's accelerations at the case's start and the disturbance's
    on the joint, not the worst case of effort over inertia (readings item 35)."""
    from sfsmc.cases.plan import build_plan, needed_acceleration, reaching_speed
    from sfsmc.control.gains import SFSMCGains
    from sfsmc.simulation.differentiator import lipschitz_constant

    plan = build_plan("paper_2dof", sensing={"velocity": "differentiator"}, duration=2.0)
    case = plan.cases[0]
    _, _, a_d = plan.reference.evaluate(np.linspace(0.0, 2.0, 2001))
    s0 = reaching_speed(plan.robot, case.gains, case.q0, case.v0, plan.reference)
    needed = 2 * np.abs(a_d).max(axis=0) + 5.0 * s0**2.5 + 5.0 * s0**0.5  # Table 1's K, nu
    np.testing.assert_allclose(
        needed, needed_acceleration(np.abs(a_d).max(axis=0), case.gains, 2, s0)
    )
    # eq 72's peaks, 2.5 and 1.5 N m (reached within 0.01 over 2 s), through M^-1 at q = 0
    times = np.arange(0.0, 2.0, 2.5e-4)
    peaks = np.abs(plan.disturbance(times)).max(axis=0)
    np.testing.assert_allclose(peaks, [2.5, 1.5], atol=0.02)
    pushed = peaks * np.diag(np.linalg.inv(plan.robot.mass_matrix(np.zeros(2))))
    resolved = plan.sensing.differentiator_gain
    np.testing.assert_allclose(resolved, lipschitz_constant(needed + pushed, 1, DT), rtol=1e-9)
    assert plan.sensing.differentiator_order == 1
    # a start inside the ball still asks the reaching law's K1 + K2 at |S| = 1 rad/s
    small = needed_acceleration(np.zeros(2), SFSMCGains(), 2, np.zeros(2))
    np.testing.assert_allclose(small, [10.0, 10.0])
    # without noise one gain throughout: on its sliding set L changes nothing
    assert plan.sensing.differentiator_tracking_gain is None
    # under noise, once the surface is reached, that floor replaces the start's reaching part
    noisy = {"velocity": "differentiator", "position_noise": 5e-5}
    plan = build_plan("paper_2dof", sensing=noisy, duration=2.0)
    np.testing.assert_allclose(plan.sensing.differentiator_gain, resolved, rtol=1e-12)
    tracking = 2 * np.abs(a_d).max(axis=0) + small + pushed
    np.testing.assert_allclose(
        plan.sensing.differentiator_tracking_gain, lipschitz_constant(tracking, 1, DT), rtol=1e-9
    )
    assert np.all(np.asarray(plan.sensing.differentiator_tracking_gain) < resolved)
    assert plan.sensing.differentiator_switch_time == "auto"  # the design's bound, later
    assert SensingSettings().resolve_gain(1.0, DT) == SensingSettings()
    sensor = make_sensor(plan.sensing.resolve_switch_time(0.25), DT, 2)
    np.testing.assert_allclose(sensor.lipschitz, resolved)
    assert sensor.switch_sample == 250


# --- in the loop -------------------------------------------------------------------------------


class Sensed(Controller):
    """A controller that sees the sensor's measurements (how a loop would plug a Sensor in)."""

    def __init__(self, inner: Controller, sensor: Sensor) -> None:
        self.inner, self.sensor, self._fresh = inner, sensor, True

    def reset(self) -> None:
        self.inner.reset()
        self._fresh = True

    def __call__(self, t, q, v, reference):
        if self._fresh:  # the first sample: the state the run starts from
            self.sensor.reset(q, v)
            self._fresh = False
        q_meas, v_meas = self.sensor.measure(q, v)
        return self.inner(t, q_meas, v_meas, reference)

    def diagnostics(self):
        return self.inner.diagnostics()


def test_in_the_loop_exact_sensing_reproduces_todays_run_bit_for_bit(paper_arm):
    controller = design(
        paper_arm, SFSMCGains(), form="paper", samples=256, discretization="explicit"
    ).controller()
    args = (PaperExponential(), PaperEq72(), [1.0, 1.5])
    today = simulate(paper_arm, controller, *args, duration=1.5)
    sensed = simulate(
        paper_arm, Sensed(controller, make_sensor(SensingSettings(), DT, 2)), *args, duration=1.5
    )
    for name in ("q", "v", "tau", "S"):
        np.testing.assert_array_equal(getattr(sensed, name), getattr(today, name))
    realistic = SensingSettings(
        position_resolution=ENCODER, position_noise=5e-5, velocity="difference", delay=1
    )
    noisy = simulate(
        paper_arm, Sensed(controller, make_sensor(realistic, DT, 2)), *args, duration=1.5
    )
    assert not np.array_equal(noisy.tau, today.tau)
    assert np.all(np.isfinite(noisy.q))


@pytest.mark.parametrize("velocity", VELOCITY_ESTIMATORS)
@pytest.mark.parametrize(
    "sensing",
    [
        {"position_noise": 5e-5, "position_resolution": ENCODER, "delay": 2},
        {"position_noise": 1e-4},
        {"position_resolution": 1e-3, "delay": 5},
    ],
)
def test_a_bound_run_gives_the_numbers_of_measure(velocity, sensing, monkeypatch):
    """One run's measurement after its first sample as the loop runs it, one compiled call a
    sample on the loop's arrays (Sensor.bind_run: numba's sample_run, the observer's C call),
    against Sensor.measure sample by sample: the same run, bit for bit, over more samples
    than one block of noise, and it is the bound path that ran."""
    import sfsmc
    from sfsmc.cases.case import design_case, simulate_case
    from sfsmc.cases.plan import with_switch_time

    extra = ESTIMATOR_SETTINGS.get(velocity, {})
    if velocity == "differentiator":  # a tracking gain, switched in at the reaching bound
        extra = {**extra, "differentiator_tracking_gain": 50.0}  # off its sliding set
    plan = sfsmc.build_plan(
        "panda", duration=0.6, sensing={**sensing, **extra, "velocity": velocity}
    )
    case = plan.cases[0]
    plan = with_switch_time(plan, design_case(plan, case))
    if velocity == "differentiator":  # its gain changes within the run, on both paths
        assert 0 < plan.sensing.differentiator_switch_time < 0.6
    runs, bound, bind_run = {}, [], Sensor.bind_run
    for on in (True, False):
        monkeypatch.setattr(
            Sensor,
            "bind_run",
            lambda self, *a, on=on: bound.append(bind_run(self, *a) if on else None) or bound[-1],
        )
        law = design_case(plan, case).controller()
        runs[on], _ = simulate_case(plan, law, case.q0, case.v0, delta=0.3)
    assert bound[0] is not None and bound[1] is None
    for field in ("q", "v", "tau", "q_measured", "v_measured"):
        assert np.array_equal(getattr(runs[True], field), getattr(runs[False], field)), field


# --- the differentiator's two gains -------------------------------------------------------------


def test_the_sensor_switches_the_differentiator_to_its_tracking_gain_at_the_switch_sample():
    """From the first sample at or after differentiator_switch_time on, the differentiator runs
    with the tracking L (one per joint), and before it with the reaching one; a switch at 0
    starts with the tracking L; unresolved 'auto' values are refused before the run."""
    settings = SensingSettings(
        velocity="differentiator",
        position_noise=1e-4,
        differentiator_gain=(400.0, 300.0),
        differentiator_tracking_gain=(4.0, 3.0),
        differentiator_switch_time=0.0045,  # samples at 0, 1 ms, ...: the fifth, k = 5
    )
    sensor = make_sensor(settings, DT, 2)
    assert sensor.switch_sample == 5
    sensor.reset(np.zeros(2), np.zeros(2))
    seen = []
    for k in range(8):
        sensor.measure(np.full(2, 1e-3 * k), np.full(2, 1.0))
        seen.append(sensor._differentiator.lipschitz.copy())
    np.testing.assert_array_equal(seen[4], [400.0, 300.0])
    np.testing.assert_array_equal(seen[5], [4.0, 3.0])
    np.testing.assert_array_equal(seen[7], [4.0, 3.0])
    at_once = make_sensor(dataclasses.replace(settings, differentiator_switch_time=0.0), DT, 2)
    at_once.reset(np.zeros(2), np.zeros(2))
    np.testing.assert_array_equal(at_once._differentiator.lipschitz, [4.0, 3.0])
    with pytest.raises(ScenarioError, match="switch_time = 'auto' must be resolved first"):
        make_sensor(dataclasses.replace(settings, differentiator_switch_time="auto"), DT, 2)


def test_the_switch_time_is_the_design_s_reaching_bound_and_the_explicit_law_keeps_one_gain():
    """with_switch_time: the implicit law's sampled bound on the reaching phase T_r (valid from
    any start), written into the plan's rebuild so that a campaign's workers and the worst
    case's replay measure alike; the explicit law has no such bound and keeps one gain."""
    import sfsmc
    from sfsmc.cases.case import design_case
    from sfsmc.cases.plan import rebuild_plan, with_switch_time

    noisy = {"position_noise": 5e-5, "position_resolution": ENCODER, "velocity": "differentiator"}
    plan = sfsmc.build_plan("ur5", duration=1.0, sensing=noisy)
    design = design_case(plan, plan.cases[0])
    resolved = with_switch_time(plan, design)
    assert resolved.sensing.differentiator_switch_time == design.implicit.T_r_sampled > 0
    rebuilt = resolved.rebuild["sensing"]
    assert rebuilt["differentiator_switch_time"] == design.implicit.T_r_sampled
    assert rebuilt["differentiator_tracking_gain"] == list(
        resolved.sensing.differentiator_tracking_gain
    )
    assert rebuild_plan(resolved.rebuild).sensing == resolved.sensing
    explicit = sfsmc.build_plan("ur5", duration=1.0, sensing=noisy, discretization="explicit")
    one_gain = with_switch_time(explicit, design_case(explicit, explicit.cases[0]))
    assert one_gain.sensing.differentiator_tracking_gain is None
    assert one_gain.sensing.differentiator_gain == explicit.sensing.differentiator_gain
    pinned = sfsmc.build_plan("ur5", duration=1.0, sensing={**noisy, "differentiator_gain": 50.0})
    assert pinned.sensing.differentiator_tracking_gain is None  # a gain given: one gain


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_with_its_tracking_gain_the_differentiator_halves_the_difference_s_velocity_error(name):
    """Issue 19's goal at the edge where it was missed (no delay, where the raw difference is
    best): 2^20 counts and 5e-5 rad of noise, the default case over 10 s. The differentiator's
    own velocity error is at most half the raw difference's, and holding the reaching gain
    throughout (what the automatic gain did before) does not reach it."""
    from sfsmc.cases.track import track

    noisy = {"position_noise": 5e-5, "position_resolution": ENCODER}

    def error(sensing: dict):
        run = track(name, duration=10.0, sensing={**noisy, **sensing})
        result = run.cases[0].result
        return np.sqrt(np.mean(np.square(result.v_measured - result.v))), run

    errors = {"difference": error({"velocity": "difference"})[0]}
    errors["two gains"], run = error({"velocity": "differentiator"})
    assert run.plan.sensing.differentiator_switch_time < 0.5
    assert not run.cases[0].verdict.failures
    reaching = list(run.plan.sensing.differentiator_gain)
    errors["one gain"], _ = error({"velocity": "differentiator", "differentiator_gain": reaching})
    assert errors["two gains"] <= 0.5 * errors["difference"], errors
    assert errors["one gain"] > errors["two gains"], errors
