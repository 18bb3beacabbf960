"""The measurement chain the implicit law models (sfsmc.control.measurement): each estimator's
G(z) equals what the estimator of sfsmc.simulation.sensing computes, sample for sample."""

from __future__ import annotations

import numpy as np
import pytest

from sfsmc.control.measurement import (
    MeasurementChain,
    backward_derivative_weights,
    measurement_chain,
    observer_gains,
)
from sfsmc.exceptions import GainError
from sfsmc.simulation.sensing import SensingSettings, Sensor

DT = 1e-3


def zoh_trajectory(steps: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """q, v of a joint under a piecewise-constant acceleration (the zero-order hold), exact."""
    rng = np.random.default_rng(seed)
    a = rng.normal(0.0, 20.0, steps)
    q, v = np.zeros(steps), np.zeros(steps)
    for k in range(1, steps):
        q[k] = q[k - 1] + DT * v[k - 1] + 0.5 * DT**2 * a[k - 1]
        v[k] = v[k - 1] + DT * a[k - 1]
    return q, v


def apply(chain: MeasurementChain, v: np.ndarray) -> np.ndarray:
    """z^-d B/A applied to v (v before the start taken as v[0])."""
    b, a = chain.expected_numerator, np.asarray(chain.denominator)
    pad = max(b.size, a.size)
    x = np.concatenate([np.full(pad, v[0]), v])
    y = np.full(x.size, v[0])
    for k in range(pad, x.size):
        y[k] = b @ x[k - np.arange(b.size)] - a[1:] @ y[k - 1 - np.arange(a.size - 1)]
    return y[pad:]


@pytest.mark.parametrize(
    ("velocity", "options"),
    [
        ("exact", {}),
        ("difference", {}),
        ("filtered", {"filter_cutoff": 40.0}),
        ("differentiator", {"differentiator_order": 1, "differentiator_gain": 1e6}),
        ("differentiator", {"differentiator_order": 2, "differentiator_gain": 1e9}),
    ],
)
@pytest.mark.parametrize("delay", [0, 2])
def test_the_chain_is_what_the_estimator_computes(velocity, options, delay):
    """Under the zero-order hold every estimator is exactly the chain's linear filter of the
    true velocity (the differentiator on its sliding set: a gain large enough to stay on it)."""
    q, v = zoh_trajectory(400)
    sensor = Sensor(SensingSettings(velocity=velocity, delay=delay, **options), DT, 1)
    sensor.reset(q[:1], v[:1])
    measured = np.array([sensor.measure(q[k : k + 1], v[k : k + 1])[1][0] for k in range(400)])
    chain = measurement_chain(
        velocity,
        delay,
        dt=DT,
        **{k: val for k, val in options.items() if k != "differentiator_gain"},
    )
    expected = apply(chain, v)
    start = delay + 8  # past the estimators' start from the initial velocity
    np.testing.assert_allclose(measured[start:], expected[start:], rtol=0, atol=1e-9)


def test_the_predictor_is_the_chain_s_lag_and_reduces_to_the_smith_predictor():
    for velocity, delay in [("exact", 3), ("difference", 1), ("differentiator", 2)]:
        chain = measurement_chain(velocity, delay, differentiator_order=2)
        q, a = chain.predictor_numerator, np.asarray(chain.denominator)
        b = chain.expected_numerator
        size = max(a.size, b.size, q.size + 1)
        lhs = np.zeros(size)
        lhs[: a.size] += a
        lhs[: b.size] -= b
        rhs = np.zeros(size)
        rhs[: q.size] += q
        rhs[1 : q.size + 1] -= q
        np.testing.assert_allclose(lhs, rhs, atol=1e-12)  # A - z^-d B = (1 - z^-1) Q
    exact = measurement_chain("exact", 3)
    np.testing.assert_array_equal(exact.predictor_numerator, [1.0, 1.0, 1.0])  # sum of 3 h u
    assert exact.lag == 3.0
    assert measurement_chain("difference", 1).lag == 1.5  # half a sample more
    assert measurement_chain("observer", 2).lag == 2.0  # the observer lags nothing itself
    assert measurement_chain("exact", 0).predictor_numerator.size == 0


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_backward_derivative_weights_differentiate_polynomials_exactly(order):
    weights = backward_derivative_weights(order)
    for degree in range(order + 1):
        samples = (-np.arange(order + 1, dtype=float)) ** degree  # t^degree at t = 0, -1, ...
        assert weights @ samples == pytest.approx(1.0 if degree == 1 else 0.0, abs=1e-12)


def test_observer_gains_make_a_stable_observer():
    h = DT
    F = np.array([[1.0, h, h * h / 2], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
    H = np.array([[1.0, 0.0, 0.0]])
    for std, rate in [(5e-5, 1e3), (1e-6, 1e4), (0.0, 1e3)]:
        l_q, l_v, l_d = observer_gains(h, std, rate)
        K = np.array([l_q, l_v / h, l_d / h**2])[:, None]
        error = (np.eye(3) - K @ H) @ F  # the estimation error's transition
        assert max(abs(np.linalg.eigvals(error))) < 1.0
    slow, fast = observer_gains(h, 5e-5, 1e2), observer_gains(h, 5e-5, 1e4)
    assert slow[1] < fast[1]  # trusting the model more: a slower correction


def test_bad_chains_are_refused():
    with pytest.raises(GainError, match="G\\(1\\)"):
        MeasurementChain("difference", 0, (0.5, 0.4))
    with pytest.raises(GainError, match="delay"):
        MeasurementChain("exact", -1)
    with pytest.raises(GainError, match="not one of"):
        measurement_chain("psychic", 0)
    with pytest.raises(GainError, match="filter_cutoff"):
        measurement_chain("filtered", 0)


def test_a_resonant_mode_is_an_exact_internal_model_of_its_tone():
    """observer_transition with a mode at omega: its rows are the exact integrals of
    r1(t) = r1 cos(omega t) + r2 sin(omega t) over a sample (against the matrix exponential of
    q' = v, v' = d + r1, r1' = omega r2, r2' = -omega r1), the observer with it stays stable,
    and without one the gains are the three of before."""
    from scipy.linalg import expm

    from sfsmc.control.measurement import observer_transition

    h, omega = DT, 2 * np.pi * 100.0
    continuous = np.zeros((5, 5))
    continuous[0, 1] = continuous[1, 2] = continuous[1, 3] = 1.0
    continuous[3, 4], continuous[4, 3] = omega, -omega
    F = observer_transition(h, omega)
    np.testing.assert_allclose(F, expm(continuous * h), rtol=1e-12, atol=1e-15)
    gains = observer_gains(h, 5e-5, 1e4, omega, 2e3)
    assert len(gains) == 5
    K = np.array([gains[0], gains[1] / h, *(g / h**2 for g in gains[2:])])[:, None]
    H = np.eye(5)[:1]
    assert max(abs(np.linalg.eigvals((np.eye(5) - K @ H) @ F))) < 1.0
    assert observer_gains(h, 5e-5, 1e4, 0.0, 0.0) == observer_gains(h, 5e-5, 1e4)
    assert len(observer_gains(h, 5e-5, 1e4)) == 3
