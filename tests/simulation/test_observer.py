"""The model-based velocity observer (sfsmc.simulation.observer) in the closed loop."""

from __future__ import annotations

import numpy as np
import pytest

import sfsmc
from sfsmc.cases.case import design_case, simulate_case
from sfsmc.control.measurement import observer_gains
from sfsmc.exceptions import ScenarioError, SensingError, SimulationError
from sfsmc.simulation.disturbances import SinusoidDisturbance
from sfsmc.simulation.observer import JointObserver


class _Sum:
    """Two disturbances added (d(t) of each, summed)."""

    def __init__(self, *parts):
        self.parts = parts

    def __call__(self, t):
        return sum(np.asarray(p(t)) for p in self.parts)


ENCODER = 2 * np.pi / 2**20
NOISY = {"position_resolution": ENCODER, "position_noise": 5e-5, "delay": 1}


def test_on_an_exact_model_the_observer_follows_the_true_velocity():
    """A double integrator driven by a known acceleration: the observer's model is the plant,
    so its estimate converges to the true velocity (clean measurements)."""
    h, steps = 1e-3, 600
    rng = np.random.default_rng(3)
    a = rng.normal(0, 30.0, (steps, 2))
    q, v = np.zeros((steps, 2)), np.zeros((steps, 2))
    for k in range(1, steps):
        q[k] = q[k - 1] + h * v[k - 1] + 0.5 * h * h * a[k - 1]
        v[k] = v[k - 1] + h * a[k - 1]
    observer = JointObserver(observer_gains(h, 0.0, 1e3), h, lambda q, v, tau: tau, (2,))
    observer.reset(q[0], v[0] + 0.5)  # a wrong initial velocity
    estimates = np.array([observer.update(q[k], a[k - 1]) for k in range(1, steps)])
    assert np.abs(estimates[-100:] - v[-100:]).max() < 1e-6


def test_an_observer_needs_a_nominal_model():
    with pytest.raises(ScenarioError, match="observer' runs the nominal model"):
        sfsmc.build_plan("sip_table4", purpose="compare", sensing={"velocity": "observer"})


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_under_noise_it_halves_the_backward_difference_s_velocity_error(name):
    """2^20 counts, 5e-5 rad noise, one sample late: the observer's own velocity error (against
    the velocity at the sample it measured, as benchmarks/envelope.py takes it: the delay's
    transport is every estimator's) is at most half the raw difference's, and the law tracks
    with it (the issue's goals)."""
    errors, finals = {}, {}
    for velocity in ("difference", "observer"):
        plan = sfsmc.build_plan(name, duration=2.0, sensing={**NOISY, "velocity": velocity})
        case = plan.cases[0]
        law = design_case(plan, case).controller()
        result, metrics = simulate_case(plan, law, case.q0, case.v0, delta=0.3)
        then = result.v[np.maximum(np.arange(len(result.v)) - plan.sensing.delay, 0)]
        errors[velocity] = np.sqrt(np.mean(np.square(result.v_measured - then)))
        finals[velocity] = max(metrics.final_abs_error)
    assert errors["observer"] <= 0.5 * errors["difference"]
    assert finals["observer"] <= 5e-3


def test_a_light_wrist_gets_a_faster_observer_and_its_velocity_error_drops():
    """``observer_rate = "auto"`` (the default) follows the disturbance through each joint's
    inertia: xArm7's last joint (1e-4 kg m^2, eq 72's 100 Hz term) gets a rate far above 1e4,
    the heavy joints keep about it, and that wrist's velocity error is a fraction of the one
    1e4 on every joint gives (1.1 rad/s RMS at 1e4 when measured). Without the tone's mode,
    whose effect is the next test's."""
    from sfsmc.control.measurement import DEFAULT_OBSERVER_RATE

    noisy = {k: v for k, v in NOISY.items() if k != "delay"}
    noisy["observer_resonance"] = "none"
    default = sfsmc.build_plan("xarm7", duration=1.0, sensing={**noisy, "velocity": "observer"})
    auto = {**noisy, "velocity": "observer", "observer_rate": "auto"}
    assert (
        default.sensing.observer_rate
        == sfsmc.build_plan("xarm7", sensing=auto).sensing.observer_rate
    )
    errors = {}
    for rate in ("auto", DEFAULT_OBSERVER_RATE):
        sensing = {**noisy, "velocity": "observer", "observer_rate": rate}
        plan = sfsmc.build_plan("xarm7", duration=1.0, sensing=sensing)
        if rate == "auto":
            rates = plan.sensing.observer_rate
            assert min(rates) == DEFAULT_OBSERVER_RATE and max(rates[:4]) < 2 * min(rates)
            assert rates[-1] > 30 * DEFAULT_OBSERVER_RATE
        case = plan.cases[0]
        law = design_case(plan, case).controller()
        _result, metrics = simulate_case(plan, law, case.q0, case.v0, delta=0.3)
        errors[rate] = metrics.velocity_error_rms[-1]
    assert errors["auto"] < 0.4 * errors[DEFAULT_OBSERVER_RATE]


def test_per_joint_gains_reach_the_observer_and_wrong_lengths_are_refused():
    from sfsmc.simulation.loop import nominal_acceleration
    from sfsmc.simulation.sensing import SensingSettings, Sensor

    robot = sfsmc.load_robot("ur5")
    rates = (1e4, 1e4, 1e4, 1e4, 1e5, 1e6)
    settings = SensingSettings(velocity="observer", position_noise=5e-5, observer_rate=rates)
    sensor = Sensor(settings, 1e-3, 6, runs=2, acceleration=nominal_acceleration(robot))
    gains = sensor._observer.gains
    assert gains.shape == (5, 12)  # l_q, l_v, l_d, and a mode's l_1, l_2 (none here: 0)
    assert not gains[3:].any()
    assert np.array_equal(gains[:, :6], gains[:, 6:])  # every run, the same joints' gains
    assert len({tuple(column) for column in gains[:, :6].T}) == 3
    with pytest.raises(SensingError, match=r"observer_rate has 6 values, expected 1 or n = 7"):
        sfsmc.build_plan("panda", duration=0.5, sensing={**NOISY, "observer_rate": list(rates)})
    with pytest.raises(ScenarioError, match="observer_rate = 'fast' must be 'auto', a number"):
        SensingSettings(velocity="observer", observer_rate="fast")


def test_it_is_the_default_estimator_of_a_noisy_or_delayed_setup():
    plan = sfsmc.build_plan("ur5", duration=0.5, sensing={"delay": 2})
    assert plan.sensing.velocity == "observer"
    clean = sfsmc.build_plan("ur5", duration=0.5, sensing={"seed": 3})
    assert clean.sensing.velocity == "exact"


@pytest.mark.parametrize(
    ("name", "sensing"),
    [
        ("ur5", NOISY),
        ("panda", NOISY),
        ("panda", {"delay": 2}),
        ("ur5", {"position_noise": 1e-4}),
        ("ur5", {**NOISY, "delay": 0}),
        ("z1", {**NOISY, "delay": 5}),
        ("paper_2dof", {"position_resolution": 1e-3, "delay": 3}),
    ],
)
def test_the_compiled_observer_gives_the_python_observers_numbers(name, sensing, monkeypatch):
    """One run's encoder, observer and delay line sample in one C call (the rounding, the
    nominal model's ABA, the predict-correct arithmetic and the delayed rows in C++) against
    numba's encoder, Pinocchio from Python, the numba observer and the Python delay line: the
    same run, bit for bit, over more samples than one block of noise (the C path's noise drawn
    in one piece), and it is the compiled one that runs."""
    from sfsmc.simulation import loop

    plan = sfsmc.build_plan(name, duration=0.6, sensing={**sensing, "velocity": "observer"})
    case = plan.cases[0]
    from sfsmc.simulation.sensing import Sensor

    runs, used, bound = {}, [], []
    shipped, bind_run = loop.nominal_plant_step, Sensor.bind_run
    monkeypatch.setattr(
        Sensor, "bind_run", lambda self, *a: bound.append(bind_run(self, *a)) or bound[-1]
    )
    for compiled in (True, False):
        monkeypatch.setattr(
            loop,
            "nominal_plant_step",
            lambda robot, on=compiled: used.append(on) or (shipped(robot) if on else None),
        )
        law = design_case(plan, case).controller()
        runs[compiled], _ = simulate_case(plan, law, case.q0, case.v0, delta=0.3)
    assert used == [True, False]
    assert bound[0] is not None and bound[1] is None  # the C sample ran, then measure()
    for field in ("q", "v", "tau", "q_measured", "v_measured"):
        assert np.array_equal(getattr(runs[True], field), getattr(runs[False], field)), field


def test_a_compiled_observer_refuses_buffers_of_the_wrong_shape():
    from sfsmc.simulation.plant_step import native_plant

    robot = sfsmc.load_robot("paper_2dof")
    plant = native_plant(robot.nominal_model, robot.configuration)
    with pytest.raises(ValueError, match="observer state must be a C-contiguous float64"):
        plant.bind_observer(np.zeros((3, 2)), np.zeros(2), np.zeros(2), np.zeros((5, 2)), 1e-3)
    state, measured, applied = np.zeros((5, 2)), np.zeros(2), np.zeros(2)
    gains = np.tile([[0.5], [0.3], [0.1], [0.0], [0.0]], (1, 2))
    with pytest.raises(ValueError, match="modes must be a C-contiguous float64 array of shape"):
        plant.bind_observer(state, measured, applied, gains, 1e-3, np.zeros((2, 2)))
    true, torques = np.zeros(2), np.zeros((4, 2))
    seen = (np.zeros((4, 2)), np.zeros((4, 2)))
    with pytest.raises(SimulationError, match="bind_run before bind_observer"):
        plant.bind_run(true, None, 0.0, 0.0, torques, seen, 0)
    plant.bind_observer(state, measured, applied, gains, 1e-3)
    with pytest.raises(ValueError, match=r"q_seen must be a C-contiguous float64 array of shape"):
        plant.bind_run(true, None, 0.0, 0.0, torques, (np.zeros((3, 2)), seen[1]), 0)
    with pytest.raises(ValueError, match=r"noise must be a C-contiguous float64 array"):
        plant.bind_run(true, np.zeros((2, 2)), 1e-4, 0.0, torques, seen, 0)
    sample = plant.bind_run(true, None, 0.0, 0.0, torques, seen, 1)
    sample(3)  # the last row: its estimate would go to row 4, past the run: not written
    for outside in (0, 4):
        with pytest.raises(SimulationError, match="outside its bound run"):
            sample(outside)


def test_the_auto_rate_leaves_a_term_that_would_act_in_antiphase_alone():
    """The default rate follows eq 72's 100 Hz term (omega = 622 rad/s as sampled, 2 pi 100
    for a pure sinusoid) on xArm7's wrist only while (delay + 3/2) h omega < pi: behind three
    samples (2.8 rad) it does, behind four (3.4 rad) the wrist keeps 1e4 like every joint."""
    from sfsmc.cases.plan import disturbance_frequency
    from sfsmc.control.measurement import DEFAULT_OBSERVER_RATE

    class Sinusoid:
        def __call__(self, t):
            t = np.asarray(t, dtype=float)
            return np.stack([0.1 * np.sin(2 * np.pi * 100.0 * t), 0.0 * t], axis=-1)

    robot = sfsmc.load_robot("paper_2dof")
    omega = disturbance_frequency(robot, Sinusoid(), 1.0)
    assert omega[0] == pytest.approx(2 * np.pi * 100.0, rel=2e-2) and omega[1] == 0.0
    noisy = {k: v for k, v in NOISY.items() if k != "delay"}
    rates = {
        delay: sfsmc.build_plan(
            "xarm7", duration=1.0, sensing={**noisy, "velocity": "observer", "delay": delay}
        ).sensing.observer_rate
        for delay in (3, 4)
    }
    assert rates[3][-1] > 30 * DEFAULT_OBSERVER_RATE
    assert set(rates[4]) == {DEFAULT_OBSERVER_RATE}


# --- a disturbance's tone, modelled --------------------------------------------------------------


def test_with_a_resonant_mode_the_observer_follows_a_tone_exactly():
    """The internal model principle: a missed acceleration A sin(omega t) the observer's mode
    models is followed with no steady error, where the three-state observer at the same rate
    lags it (exact positions, the model's acceleration 0)."""
    from sfsmc.control.measurement import resonance_coefficients

    h, omega, amplitude = 1e-3, 2 * np.pi * 100.0, 700.0
    t = np.arange(4000) * h
    q = -amplitude / omega**2 * np.sin(omega * t)
    v = -amplitude / omega * np.cos(omega * t)
    errors = {}
    for label, gains, modes in (
        ("three", observer_gains(h, 0.0, 1e4), None),
        ("mode", observer_gains(h, 0.0, 1e4, omega, 1e3), resonance_coefficients(omega, h)),
    ):
        observer = JointObserver(gains, h, lambda q, v, tau: 0 * tau, (1,), resonance=modes)
        observer.reset(q[:1], v[:1])
        estimates = np.array(
            [observer.update(q[k : k + 1], np.zeros(1))[0] for k in range(1, 4000)]
        )
        errors[label] = np.abs(estimates[-1000:] - v[1:][-1000:]).max()
    assert errors["mode"] < 1e-6 * amplitude / omega
    assert errors["three"] > 1e-3 * amplitude / omega


def test_the_plan_models_eq_72_s_tone_on_the_light_joints_and_only_while_it_acts_in_time():
    """observer_resonance = "auto": eq 72's 100 Hz term, on the joints whose default rate would
    not follow it (xArm7's wrist among them, UR5 none), not behind five samples (its torque
    would land half a period late), none for a disturbance without a dominant tone; a tone
    given is used at the frequency given, and one at or above Nyquist is refused."""
    from sfsmc.cases.plan import disturbance_tone

    noisy = {k: v for k, v in NOISY.items() if k != "delay"}
    xarm = sfsmc.build_plan("xarm7", duration=1.0, sensing={**noisy, "velocity": "observer"})
    assert xarm.sensing.observer_resonance == pytest.approx(100.0, rel=1e-6)
    drift = np.asarray(xarm.sensing.observer_resonance_rate)
    assert drift[-1] > 10 * drift[:-1].max() and np.count_nonzero(drift) < len(drift)
    tone, amplitude = disturbance_tone(xarm.robot, xarm.disturbance, 1.0, 1e-3)
    assert tone == pytest.approx(100.0, rel=1e-6) and amplitude[-1] > 500  # rad/s^2, 1e-4 kg m^2
    ur5 = sfsmc.build_plan("ur5", duration=1.0, sensing={**noisy, "velocity": "observer"})
    assert ur5.sensing.observer_resonance == "none"
    late = sfsmc.build_plan(
        "xarm7", duration=1.0, sensing={**noisy, "velocity": "observer", "delay": 5}
    )
    assert late.sensing.observer_resonance == "none"
    calm = {**noisy, "velocity": "observer"}
    assert disturbance_tone(xarm.robot, None, 1.0, 1e-3) is None
    # a 37 Hz tone alone is found; three of equal weight in d' are no dominant tone
    n = xarm.robot.nv
    one = SinusoidDisturbance(np.zeros(n), 0.1, 37.0, 0.0)
    assert disturbance_tone(xarm.robot, one, 2.0, 1e-3)[0] == pytest.approx(37.0, rel=1e-6)
    tones = [SinusoidDisturbance(np.zeros(n), 0.1 * 37 / f, f, 0.0) for f in (37, 61, 83)]
    assert disturbance_tone(xarm.robot, _Sum(*tones), 2.0, 1e-3) is None
    given = sfsmc.build_plan(
        "xarm7", duration=1.0, sensing={**calm, "observer_resonance": 100.0, "delay": 5}
    )
    assert given.sensing.observer_resonance == 100.0  # asked for: kept behind five samples too
    assert all(rate > 0 for rate in given.sensing.observer_resonance_rate)
    from sfsmc.cases.plan import tone_settings
    from sfsmc.settings import SimulationSettings
    from sfsmc.simulation.sensing import SensingSettings

    asked = SensingSettings(velocity="observer", observer_resonance=50.0)
    with pytest.raises(SensingError, match="50 Hz: the disturbance gives it no amplitude"):
        tone_settings(asked, xarm.robot, None, SimulationSettings(duration=1.0), "xarm7")
    with pytest.raises(SensingError, match="observer_resonance = 500 Hz must be below the Nyquist"):
        sfsmc.build_plan("xarm7", duration=1.0, sensing={**calm, "observer_resonance": 500.0})


def test_with_the_tone_modelled_the_observer_halves_the_difference_on_z1():
    """Issue 19's velocity goal where the three-state observer missed it (Z1 behind none:
    0.60 of the raw difference's own error): with eq 72's tone modelled it is at most half,
    and the default case tracks within the goal's 5e-3 rad."""
    from sfsmc.cases.track import track

    noisy = {k: v for k, v in NOISY.items() if k != "delay"}
    errors, finals = {}, {}
    for label, sensing in (
        ("difference", {"velocity": "difference"}),
        ("tone", {"velocity": "observer"}),
        ("none", {"velocity": "observer", "observer_resonance": "none"}),
    ):
        run = track("z1", duration=10.0, sensing={**noisy, **sensing})
        result = run.cases[0].result
        errors[label] = np.sqrt(np.mean(np.square(result.v_measured - result.v)))
        finals[label] = max(run.cases[0].metrics.final_abs_error)
    assert errors["tone"] <= 0.5 * errors["difference"] < errors["none"], errors
    assert finals["tone"] <= 5e-3
