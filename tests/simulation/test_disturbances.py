"""Tests of sfsmc.simulation.disturbances: guaranteed bounds, eq 72, seeded noise, specs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sfsmc.exceptions import ScenarioError
from sfsmc.simulation.disturbances import (
    BandLimitedNoise,
    Disturbance,
    GeneralisedEq72,
    NoDisturbance,
    PaperEq72,
    SinusoidDisturbance,
    default_disturbance,
    disturbance_from_spec,
)

# 20 s at 10 kHz: 100 samples per period of eq 72's 100 Hz term
DENSE = np.arange(0.0, 20.0, 1e-4)

DISTURBANCES = {
    "none": lambda: NoDisturbance(3),
    "paper": PaperEq72,
    "default1": lambda: GeneralisedEq72(1),
    "default5": lambda: GeneralisedEq72(5),
    "sinusoid": lambda: SinusoidDisturbance(
        offset=[0.3, -0.2, 0.0], amplitude=[1.0, -0.5, 2.0], frequency=[1.0, 7.0, 0.3], phase=0.4
    ),
    "noise1": lambda: BandLimitedNoise(1, bound=1.5, cutoff_hz=5.0, seed=3),
    "noise2": lambda: BandLimitedNoise(2, bound=2.0, cutoff_hz=20.0, seed=0, components=3),
    "noise6": lambda: BandLimitedNoise(6, bound=4.0, cutoff_hz=10.0, seed=7, components=16),
}


def norms(d: Disturbance, times: np.ndarray) -> np.ndarray:
    return np.linalg.norm(d(times), axis=1)


@pytest.mark.parametrize("name", DISTURBANCES)
def test_bound_holds_on_dense_grid(name):
    d = DISTURBANCES[name]()
    # the noise is below 20 Hz: 100 s at 200 Hz resolves it and covers more of its phases
    times = np.arange(0.0, 100.0, 0.005) if name.startswith("noise") else DENSE
    values = d(times)
    assert values.shape == (len(times), d.n)
    assert np.all(np.isfinite(values))
    assert norms(d, times).max() <= d.bound * (1 + 1e-12)


@pytest.mark.parametrize("name", DISTURBANCES)
def test_scalar_equals_vectorised(name):
    d = DISTURBANCES[name]()
    times = np.linspace(0, 3, 13)
    batch = d(times)
    for k, t in enumerate(times):
        value = d(float(t))
        assert value.shape == (d.n,)
        np.testing.assert_allclose(value, batch[k], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("d", [PaperEq72(), GeneralisedEq72(3)])
def test_eq72_bounds_are_tight(d):
    """Eq 72's amplitude-sum bound is attained near t = 3 pi / 2, not merely safe."""
    assert norms(d, DENSE).max() >= 0.995 * d.bound


def test_no_disturbance():
    d = NoDisturbance(4)
    assert d.bound == 0.0
    np.testing.assert_array_equal(d(1.3), np.zeros(4))


def test_paper_eq72_formula():
    t = 0.3137
    fast = 0.5 * math.sin(200 * math.pi * t)
    expected = [2 * math.sin(t) + fast, math.cos(2 * t) + fast]
    np.testing.assert_allclose(PaperEq72()(t), expected, rtol=1e-15)
    assert PaperEq72().n == 2
    assert PaperEq72().bound == pytest.approx(math.sqrt(2.5**2 + 1.5**2), rel=1e-15)


def test_default_disturbance_for_two_joints_is_eq72():
    d = default_disturbance(2)
    np.testing.assert_array_equal(d(DENSE), PaperEq72()(DENSE))
    assert d.bound == PaperEq72().bound
    assert d.n == 2


def test_default_disturbance_alternates_joints():
    d = default_disturbance(5)(DENSE[:2000])
    eq72 = PaperEq72()(DENSE[:2000])
    for joint in range(5):
        np.testing.assert_array_equal(d[:, joint], eq72[:, joint % 2])
    assert default_disturbance(5).bound == pytest.approx(math.sqrt(3 * 2.5**2 + 2 * 1.5**2))


def test_noise_is_deterministic_per_seed():
    times = np.linspace(0, 10, 2001)
    first = BandLimitedNoise(3, bound=1.0, cutoff_hz=5.0, seed=42)(times)
    again = BandLimitedNoise(3, bound=1.0, cutoff_hz=5.0, seed=42)(times)
    other = BandLimitedNoise(3, bound=1.0, cutoff_hz=5.0, seed=43)(times)
    np.testing.assert_array_equal(first, again)
    assert np.abs(first - other).max() > 0.1
    assert np.abs(first[:, 0] - first[:, 1]).max() > 0.1  # joints are independent
    assert BandLimitedNoise(3, 1.0, 5.0, 42) == BandLimitedNoise(3, 1.0, 5.0, 42)


@pytest.mark.parametrize(("n", "least"), [(1, 0.75), (2, 0.55), (6, 0.4)])
def test_noise_reaches_a_fair_fraction_of_its_bound(n, least):
    """Over 200 s the default noise gets within the fractions stated in its docstring."""
    times = np.arange(0.0, 200.0, 0.01)  # 20 samples per period at the 5 Hz cutoff
    for seed in range(3):
        d = BandLimitedNoise(n, bound=2.0, cutoff_hz=5.0, seed=seed)
        assert norms(d, times).max() >= least * d.bound


def test_noise_is_band_limited():
    cutoff, dt = 5.0, 0.01
    times = np.arange(0.0, 400.0, dt)
    signal = BandLimitedNoise(2, bound=1.0, cutoff_hz=cutoff, seed=5, components=12)(times)
    window = np.hanning(len(times))[:, None]  # keeps leakage from the components negligible
    power = np.abs(np.fft.rfft(signal * window, axis=0)) ** 2
    freqs = np.fft.rfftfreq(len(times), dt)
    assert power[freqs > 1.2 * cutoff].sum() < 1e-8 * power.sum()
    assert power[freqs < cutoff].sum() > 0.999 * power.sum()


def test_noise_with_zero_bound_is_zero():
    d = BandLimitedNoise(2, bound=0.0, cutoff_hz=1.0, seed=0)
    np.testing.assert_array_equal(d(np.linspace(0, 5, 11)), 0.0)


def test_constructor_errors():
    with pytest.raises(ScenarioError, match=r"^BandLimitedNoise\.bound = -1 must be >= 0$"):
        BandLimitedNoise(2, bound=-1.0, cutoff_hz=1.0, seed=0)
    with pytest.raises(ScenarioError, match=r"cutoff_hz = 0 must be > 0"):
        BandLimitedNoise(2, bound=1.0, cutoff_hz=0.0, seed=0)
    with pytest.raises(ScenarioError, match=r"seed = -3 must be an integer >= 0"):
        BandLimitedNoise(2, bound=1.0, cutoff_hz=1.0, seed=-3)
    with pytest.raises(ScenarioError, match=r"^NoDisturbance\.n = 0 must be an integer >= 1$"):
        NoDisturbance(0)
    with pytest.raises(ScenarioError, match=r"frequency = \[-1\] must be >= 0"):
        SinusoidDisturbance(0.0, 1.0, [-1.0], 0.0)


# --- spec --------------------------------------------------------------------------------------


def test_spec_builds_every_kind():
    assert isinstance(disturbance_from_spec({"kind": "none"}, 3, seed=0), NoDisturbance)
    assert isinstance(disturbance_from_spec({"kind": "paper"}, 2, seed=0), PaperEq72)
    default = disturbance_from_spec({"kind": "default"}, 4, seed=0)
    assert isinstance(default, GeneralisedEq72) and default.n == 4
    spec = {"kind": "sinusoid", "amplitude": 1.0, "frequency": [1, 2, 3], "offset": -0.5}
    sinus = disturbance_from_spec(spec, 3, seed=0)
    np.testing.assert_array_equal(sinus.amplitude, [1, 1, 1])  # scalar broadcast
    assert sinus.bound == pytest.approx(math.sqrt(3) * 1.5)
    noise_spec = {"kind": "noise", "bound": 2.0, "cutoff": 5, "components": 4}
    noise = disturbance_from_spec(noise_spec, 3, seed=11)
    assert noise == BandLimitedNoise(3, bound=2.0, cutoff_hz=5.0, seed=11, components=4)
    assert noise != disturbance_from_spec(noise_spec, 3, seed=12)


SPEC_ERRORS = [
    ({"kind": "gaussian"}, "accepted kinds: none, paper, sinusoid, noise, default"),
    ({"bound": 1}, "disturbance.kind is missing"),
    (
        {"kind": "noise", "bound": 1, "cutoff": 1, "sigma": 1},
        "disturbance.sigma is not a key of kind = 'noise'; accepted keys: kind, bound, cutoff, "
        "components",
    ),
    ({"kind": "none", "bound": 1}, "accepted keys: kind"),
    ({"kind": "noise", "bound": 1}, "disturbance.cutoff is missing"),
    ({"kind": "noise", "bound": -1, "cutoff": 1}, "disturbance.bound = -1 must be >= 0"),
    ({"kind": "noise", "bound": 1, "cutoff": 0}, "disturbance.cutoff = 0 must be > 0"),
    ({"kind": "noise", "bound": math.nan, "cutoff": 1}, "disturbance.bound = nan must be finite"),
    ({"kind": "noise", "bound": 1, "cutoff": 1, "components": 2.5}, "components = 2.5 must be"),
    ({"kind": "noise", "bound": 1, "cutoff": 1, "components": 0}, "components = 0 must be an"),
    (
        {"kind": "sinusoid", "amplitude": [1, 2], "frequency": 1},
        "disturbance.amplitude has 2 values, expected n = 3",
    ),
    ({"kind": "sinusoid", "amplitude": 1, "frequency": [1, math.inf, 1]}, "must be finite"),
    ({"kind": "sinusoid", "amplitude": 1}, "disturbance.frequency is missing"),
    ({"kind": "paper"}, "needs n = 2 joints, the robot has n = 3"),
]


@pytest.mark.parametrize(("spec", "message"), SPEC_ERRORS)
def test_spec_errors(spec, message):
    with pytest.raises(ScenarioError) as info:
        disturbance_from_spec(spec, 3, seed=0)
    assert message in str(info.value)
    assert "\n" not in str(info.value)
