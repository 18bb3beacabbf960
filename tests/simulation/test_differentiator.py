"""Tests of sfsmc.simulation.differentiator: Levant's differentiator in its implicit discretization.

Checked against independent things: the published non-recursive gains, the backward-difference
formulas, polynomials (exactness), the implicit Euler equations themselves, and the accuracy
laws of the theory (error ~ h^(k+1-i) without noise, ~ eps^((k+1-i)/(k+1)) with noise), whose
exponents are fitted over a range.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sfsmc.exceptions import ScenarioError
from sfsmc.simulation.differentiator import (
    Differentiator,
    lipschitz_constant,
    nonrecursive_gains,
    output_map,
)


def run(diff: Differentiator, signal: np.ndarray, h: float) -> np.ndarray:
    """Estimates for each sample of ``signal`` (the first sample is the reset's), (m, k+1, ...)."""
    out = np.empty((len(signal), diff.order + 1, *diff.shape))
    out[0] = diff.estimates
    for m in range(1, len(signal)):
        out[m] = diff.update(signal[m], h)
    return out


def sine_derivatives(t: np.ndarray, k: int) -> np.ndarray:
    """d^i/dt^i sin(t) for i = 0..k, shape (len(t), k+1)."""
    return np.stack([np.sin(t + i * np.pi / 2) for i in range(k + 1)], axis=1)


# --- gains and the output map ------------------------------------------------------------------


def test_nonrecursive_gains_match_the_published_conversion():
    # Mojallizadeh, Brogliato & Acary's toolbox prints the non-recursive gains of the recursive
    # set (1.1, 1.5, 2, 3, 5, 7) to two decimals; our conversion must reproduce them.
    lambdas = (1.1, 1.5, 2.0, 3.0, 5.0, 7.0)
    printed = {
        2: (2, 2.12, 1.1),
        3: (3, 4.16, 3.06, 1.1),
        4: (5, 10.03, 9.3, 4.57, 1.1),
        5: (7, 23.72, 32.24, 20.26, 6.75, 1.1),
    }
    for k, values in printed.items():
        np.testing.assert_allclose(nonrecursive_gains(k, lambdas), values, atol=0.006)
    # Levant 2003's set, k = 2: (lambda_2, lambda_1 lambda_2^(1/2), lambda_0)
    np.testing.assert_allclose(nonrecursive_gains(2), (3.0, 1.5 * math.sqrt(3.0), 1.1))


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
def test_output_map_is_exact_on_backward_differences_of_polynomials(k):
    # z_j = nabla^j f / h^j (what the states are on the sliding set); W z must give the exact
    # derivatives of a degree-k polynomial at the last sample.
    rng = np.random.default_rng(k)
    h, t_m = 0.1, 0.37  # coarse: nabla^j / h^j amplifies rounding by h^-j
    coefficients = rng.normal(size=k + 1)  # f(t) = sum c_j t^j / j!
    poly = np.polynomial.Polynomial(coefficients / [math.factorial(j) for j in range(k + 1)])
    samples = poly(t_m - h * np.arange(k + 1))  # f_m, f_(m-1), ..., f_(m-k)
    z = np.empty(k + 1)
    diff = samples.copy()
    for j in range(k + 1):
        z[j] = diff[0] / h**j
        diff = diff[:-1] - diff[1:]  # the next backward difference
    exact = [poly.deriv(i)(t_m) if i else poly(t_m) for i in range(k + 1)]
    np.testing.assert_allclose(output_map(k, h) @ z, exact, rtol=1e-8, atol=1e-8)


def test_output_map_gives_the_second_order_backward_difference_formula():
    h = 0.001
    w = output_map(2, h)
    # z = (f_m, (f_m - f_m-1)/h, (f_m - 2 f_m-1 + f_m-2)/h^2) on the sliding set; the velocity
    # must be BDF2's (3 f_m - 4 f_m-1 + f_m-2) / (2h)
    to_z = np.array([[1, 0, 0], [1 / h, -1 / h, 0], [1 / h**2, -2 / h**2, 1 / h**2]])
    np.testing.assert_allclose((w @ to_z)[1], [1.5 / h, -2 / h, 0.5 / h], rtol=1e-12)


# --- the implicit step -------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1, 2, 3])
def test_each_step_solves_the_implicit_euler_equations(k):
    # z_i+ = z_i + h z_(i+1)+ - h lt_i L^((i+1)/(k+1)) |s|^((k-i)/(k+1)) v with s = z_0+ - f,
    # v = sign(s) off the sliding set and v in [-1, 1] on it (module docstring).
    rng = np.random.default_rng(10 + k)
    h, n = 0.002, 6
    lipschitz = np.array([0.5, 1.0, 2.0, 10.0, 100.0, 1e4])
    noise = np.array([1e-3, 1e-4, 1e-6, 0.0, 0.0, 0.0])  # the last ones slide
    diff = Differentiator(k, lipschitz, (n,))
    diff.reset(rng.normal(size=n), [rng.normal(size=n)])
    w_inv = np.linalg.inv(output_map(k, h))
    gains = diff.gains
    checked_on, checked_off = 0, 0
    for m in range(400):
        f = np.sin(0.7 * m * h * np.arange(1, n + 1)) + noise * rng.uniform(-1, 1, n)
        z = w_inv @ diff.estimates  # implicit state before the step
        z_new = w_inv @ diff.update(f, h)
        s = z_new[0] - f
        on = diff.sliding
        assert np.all(np.abs(s[on]) <= 1e-12)  # 0 up to rounding
        v = np.where(on, -(z_new[k] - z[k]) / (h * gains[k] * lipschitz), np.sign(s))
        assert np.all(np.abs(v) <= 1 + 1e-9)
        s = np.where(on, 0.0, s)
        rounding = 4e-16 * (1 + np.abs(f))  # of s = z_0+ - f, recomputed here from the outputs
        for i in range(k + 1):
            chain = z[i] + (h * z_new[i + 1] if i < k else 0.0)
            p, scale = (k - i) / (k + 1), h * gains[i] * lipschitz ** ((i + 1) / (k + 1))
            inject = scale * np.abs(s) ** p * v
            size = scale * (np.abs(s) + lipschitz * h ** (k + 1)) ** p
            # the error the rounding of s makes in |s|^p (0 on the sliding set)
            slope = np.where(on, 0.0, p * scale * np.abs(np.where(on, 1.0, s)) ** (p - 1))
            tolerance = 1e-9 * size + slope * rounding + 1e-12
            np.testing.assert_array_less(np.abs(z_new[i] - (chain - inject)), tolerance)
        checked_on += on.sum()
        checked_off += (~on).sum()
    assert checked_on > 100 and checked_off > 100  # both branches exercised


# --- convergence ---------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1, 2, 3])
def test_converges_exactly_on_a_polynomial_of_degree_k(k):
    # f^(k+1) = 0, so any L > 0 works and the differentiator ends on its sliding set, where it is
    # the k-th order backward-difference formula: exact on degree-k polynomials.
    h, n = 0.05, 3
    t = np.arange(0, 20.0 + h / 2, h)
    rng = np.random.default_rng(k)
    coefficients = rng.uniform(-1, 1, size=(k + 1, n))  # f(t) = sum c_j t^j / j! per element
    signal = sum(coefficients[j] * (t[:, None] ** j) / math.factorial(j) for j in range(k + 1))
    diff = Differentiator(k, 4.0, (n,))
    diff.reset(np.zeros(n), [np.full(n, 5.0)])  # far from the truth
    estimates = run(diff, signal, h)
    exact = np.stack(
        [
            sum(coefficients[j + i] * t[-1] ** j / math.factorial(j) for j in range(k + 1 - i))
            for i in range(k + 1)
        ]
    )
    assert diff.sliding.all()
    rounding = 1e-13 * np.abs(signal).max() / h ** np.arange(k + 1)  # nabla^i f / h^i
    assert np.all(np.abs(estimates[-1] - exact) < rounding[:, None])
    assert np.max(np.abs(estimates[1, 1] - coefficients[1])) > 1.0  # it did start wrong


@pytest.mark.parametrize("k", [1, 2, 3])
def test_converges_on_a_sine_to_the_backward_difference_accuracy(k):
    h = 1e-3
    t = np.arange(0, 15.0, h)
    diff = Differentiator(k, 1.2, ())  # |sin^(k+1)| <= 1 < L
    estimates = run(diff, np.sin(t), h)  # from rest at 0: sin'(0) = 1 is wrong
    error = np.abs(estimates - sine_derivatives(t, k))[t > 10].max(axis=0)
    bound = 2 * 1.2 * h ** (k + 1 - np.arange(k + 1))  # ~ L h^(k+1-i)
    assert np.all(error <= bound), (error, bound)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_error_scales_as_h_to_the_k_plus_1_minus_i_without_noise(k):
    steps = np.logspace(-3, -1.5, 5)
    errors = []
    for h in steps:
        t = np.arange(0, 12.0, h)
        diff = Differentiator(k, 1.5, ())
        diff.reset(0.0, [1.0])
        estimates = run(diff, np.sin(t), h)
        errors.append(np.abs(estimates - sine_derivatives(t, k))[t > 6].max(axis=0))
    errors = np.array(errors)
    for i in range(1, k + 1):
        slope = np.polyfit(np.log(steps), np.log(errors[:, i]), 1)[0]
        assert abs(slope - (k + 1 - i)) < 0.1, (i, slope)


@pytest.mark.parametrize("k", [2, 3])
def test_error_scales_with_noise_as_eps_to_the_k_plus_1_minus_i_over_k_plus_1(k):
    # Bounded noise well above L h^(k+1): Levant's accuracy |z_i - f^(i)| ~ L^(i/(k+1))
    # eps^((k+1-i)/(k+1)). One differentiator per noise level (vectorised), same L, same h.
    h, lipschitz = 1e-3, 1.0
    eps = np.logspace(-7, -3, 5)
    t = np.arange(0, 10.0, h)
    rng = np.random.default_rng(7)
    signal = np.sin(t)[:, None] + eps * rng.uniform(-1, 1, size=(len(t), len(eps)))
    diff = Differentiator(k, lipschitz, (len(eps),))
    diff.reset(np.zeros(len(eps)), [np.ones(len(eps)), np.zeros(len(eps))][:k])
    estimates = run(diff, signal, h)
    error = estimates - sine_derivatives(t, k)[:, :, None]
    rms = np.sqrt(np.mean(error[t > 5] ** 2, axis=0))  # (k+1, len(eps))
    for i in range(k + 1):
        slope = np.polyfit(np.log(eps), np.log(rms[i]), 1)[0]
        assert abs(slope - (k + 1 - i) / (k + 1)) < 0.07, (i, slope)


def test_stays_stable_and_chattering_free_at_1_khz_with_a_large_L():
    # L = 1e7 at h = 1 ms (what lipschitz_constant gives a fast joint): explicit Euler would
    # move z_2 by lt_2 L h = 1.1e4 per step; the implicit step stays on the sliding set and
    # its error is the backward-difference formula's (h^2/3 |f'''| for the velocity).
    h, k = 1e-3, 2
    t = np.arange(0, 4.0, h)
    diff = Differentiator(k, 1e7, (2,))
    diff.reset(np.array([1.0, -1.0]), [np.array([100.0, -50.0])])  # far from sin / cos
    signal = np.stack([np.sin(t), np.cos(t)], axis=1)
    estimates = run(diff, signal, h)
    truth = np.stack([sine_derivatives(t, k), sine_derivatives(t + np.pi / 2, k)], axis=2)
    assert np.all(np.isfinite(estimates))
    late = t > 1.0
    assert np.max(np.abs(estimates[late, 1] - truth[late, 1])) < h**2  # velocity
    assert np.max(np.abs(estimates[late, 2] - truth[late, 2])) < 2 * h  # acceleration
    # with noise the error stays at the theory's level, without growing
    eps = 5e-5
    noisy = signal + eps * np.random.default_rng(0).uniform(-1, 1, signal.shape)
    diff.reset(noisy[0], [truth[0, 1]])
    error = np.abs(run(diff, noisy, h)[:, 1] - truth[:, 1])
    level = 1e7 ** (1 / 3) * eps ** (2 / 3)
    first, second = error[len(t) // 4 : len(t) // 2].max(), error[len(t) // 2 :].max()
    assert second < 5 * level and second < 2 * first


def test_a_variable_gain_keeps_the_state_and_steps_as_a_differentiator_built_with_it():
    """set_lipschitz (the tracking gain after the reaching bound): the next steps are those of
    a differentiator built with the new L and handed the same implicit state, bit for bit, and
    on a noisy sine the smaller L (still above |f''|) has the smaller error (Levant's
    accuracy (L eps)^(1/2))."""
    h, eps = 1e-3, 5e-5
    t = np.arange(0, 6.0, h)
    rng = np.random.default_rng(11)
    signal = (np.sin(t) + eps * rng.standard_normal(len(t)))[:, None] * np.ones((1, 2))
    switched = Differentiator(1, np.array([200.0, 200.0]), (2,))
    switched.reset(signal[0], [np.ones(2)])
    half = len(t) // 2
    run(switched, signal[:half], h)
    state = switched.step_arrays(h)[0]
    switched.set_lipschitz([2.0, 200.0])  # joint 0 switches, joint 1 keeps its L
    fresh = Differentiator(1, np.array([2.0, 200.0]), (2,))
    fresh.update(signal[0], h)  # build its constants, then take over the state
    fresh._state[...] = state
    np.testing.assert_array_equal(switched.step_arrays(h)[1], fresh.step_arrays(h)[1])
    after = np.array([switched.update(x, h) for x in signal[half:]])
    again = np.array([fresh.update(x, h) for x in signal[half:]])
    np.testing.assert_array_equal(after, again)
    error = np.sqrt(
        np.mean((after[half // 2 :, 1] - np.cos(t[half:][half // 2 :])[:, None]) ** 2, 0)
    )
    assert error[0] < 0.5 * error[1], error  # L = 2 against 200: (2 / 200)^(1/2) = 0.1
    with pytest.raises(ScenarioError, match=r"lipschitz = .* must be finite and > 0"):
        switched.set_lipschitz([1.0, -1.0])


def test_deterministic():
    h = 1e-3
    rng = np.random.default_rng(3)
    signal = np.sin(np.arange(2000) * h)[:, None] + 1e-4 * rng.normal(size=(2000, 4))
    first = run(Differentiator(3, 2.0, (4,)), signal, h)
    second = run(Differentiator(3, 2.0, (4,)), signal, h)
    assert np.array_equal(first, second)


def test_vectorised_elements_are_independent():
    # a (2, 3) array of differentiators equals six scalar ones, bit for bit
    h = 1e-3
    rng = np.random.default_rng(5)
    signal = rng.normal(size=(300, 2, 3)).cumsum(axis=0) * 1e-3
    lipschitz = np.array([1.0, 10.0, 100.0])
    together = run(Differentiator(2, lipschitz, (2, 3)), signal, h)
    for a in range(2):
        for b in range(3):
            alone = run(Differentiator(2, lipschitz[b], ()), signal[:, a, b], h)
            np.testing.assert_allclose(together[:, :, a, b], alone, rtol=1e-13, atol=1e-15)


def test_reset_derivatives_survive_a_change_of_step():
    diff = Differentiator(2, 1.0, ())
    diff.reset(1.0, [2.0, 3.0])
    np.testing.assert_allclose(diff.estimates, [1.0, 2.0, 3.0])
    # the parabola 1 + 2t + 1.5t^2 is followed exactly, whatever the step
    t = 0.0
    for h in (1e-3, 1e-3, 5e-3, 2e-2):
        t += h
        estimates = diff.update(1 + 2 * t + 1.5 * t**2, h)
        np.testing.assert_allclose(estimates, [1 + 2 * t + 1.5 * t**2, 2 + 3 * t, 3.0], rtol=1e-9)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: Differentiator(0, 1.0), "order = 0 must be an integer from 1 to 5"),
        (lambda: Differentiator(6, 1.0), "order = 6 must be an integer from 1 to 5"),
        (lambda: Differentiator(2.0, 1.0), "order = 2.0 must be an integer"),
        (lambda: Differentiator(2, -1.0), "lipschitz = -1 must be finite and > 0"),
        (lambda: Differentiator(2, math.nan), "must be finite and > 0"),
        (lambda: Differentiator(2, [1.0, 2.0], (3,)), "broadcasts to shape \\(3,\\)"),
        (lambda: Differentiator(2, 1.0, (3,)).update(np.zeros(2), 1e-3), "shape \\(2,\\)"),
        (lambda: Differentiator(2, 1.0).update(0.0, 0.0), "step h = 0.0 must be"),
        (lambda: Differentiator(1, 1.0).reset(0.0, [1.0, 2.0]), "2 derivatives"),
    ],
)
def test_bad_input_is_refused_with_one_line(call, match):
    with pytest.raises(ScenarioError, match=match) as info:
        call()
    assert "\n" not in str(info.value)


# --- the gain L ----------------------------------------------------------------------------------


def test_lipschitz_constant_keeps_a_zoh_driven_signal_on_the_sliding_set():
    # q'' = u with u piecewise constant, |u| <= A, changing at every sample (a zero-order-hold
    # torque): q''' does not exist, yet with L = 2^(k-1) A h^(1-k) the differentiator stays on
    # its sliding set at every sample (|nabla^(k+1) q| <= 2^(k-1) A h^2); with L / 4 it leaves it.
    h, a_max, steps = 1e-3, 50.0, 3000
    rng = np.random.default_rng(1)
    u = a_max * np.sign(rng.uniform(-1, 1, size=(steps, 4)))
    q, v = np.zeros((steps, 4)), np.zeros((steps, 4))
    for m in range(1, steps):  # exact integration of q'' = u over each sample
        q[m] = q[m - 1] + h * v[m - 1] + 0.5 * h**2 * u[m - 1]
        v[m] = v[m - 1] + h * u[m - 1]
    for k in (1, 2, 3):
        lipschitz = lipschitz_constant(a_max, k, h)
        assert lipschitz == pytest.approx(2 ** (k - 1) * a_max * h ** (1 - k))
        for factor, always in ((1.0, True), (0.25, False)):
            diff = Differentiator(k, factor * lipschitz, (4,))
            diff.reset(q[0], [v[0]])
            sliding = []
            for m in range(1, steps):
                diff.update(q[m], h)
                sliding.append(diff.sliding.all())
            assert all(sliding[k + 1 :]) is always, (k, factor)
