"""Tests of sfsmc.control.switching against the paper's formulas (eqs. 6-8, 30-35, 43, 67)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sfsmc.control.switching import (
    D_diag,
    f,
    h,
    psi,
    sig,
    switching_constants,
    unit_direction,
)
from sfsmc.exceptions import GainError, SfsmcError

# Every function here must be warning-free, even at 0 and for huge arguments.
pytestmark = pytest.mark.filterwarnings("error")

PAPER_DELTAS = [0.01, 0.05, 0.1, 0.2, 0.3, 0.35]
# (delta, alpha, r) outside the paper's case alpha = 1 - delta, r = alpha + 1.
OTHER_PARAMS = [(0.3, 0.7, 1.3), (0.2, 0.5, 1.5), (0.1, 0.9, 2.5), (0.3, 0.4, 1.4)]
ALL_PARAMS = [(d, None, None) for d in PAPER_DELTAS] + OTHER_PARAMS


def eq31(delta: float, alpha: float) -> tuple[float, float]:
    den = alpha - delta * math.log(delta)
    return (-1 - math.log(delta)) / den, delta ** (2 * alpha - 2) / den


def dense_grid(delta: float) -> np.ndarray:
    # Geometric near 0 (where the bounds are approached) plus linear across +-delta.
    pos = np.concatenate([np.geomspace(1e-12, 10.0, 200_001), np.linspace(0, 2 * delta, 20_001)])
    pos = pos[pos > 0]
    return np.concatenate([pos, -pos])


# --- sig, D_diag (eqs. 6-8) -------------------------------------------------------------------


@pytest.mark.parametrize("r", [0.0, 0.1, 0.5, 1.0, 1.1, 1.7, 3.0])
def test_sig_zero_odd_and_formula(r):
    assert sig(0.0, r) == 0.0
    x = np.linspace(-3, 3, 601)
    np.testing.assert_array_equal(sig(-x, r), -sig(x, r))
    nz = x != 0
    np.testing.assert_allclose(sig(x[nz], r), np.abs(x[nz]) ** r * np.sign(x[nz]), rtol=1e-15)
    assert np.all(np.isfinite(sig(x, r)))


def test_sig_special_cases_and_shapes():
    x = np.array([[-2.5, 0.0], [1e-300, 7.0]])
    np.testing.assert_array_equal(sig(x, 1.0), x)
    np.testing.assert_array_equal(sig(x, 0.0), np.sign(x))
    assert sig(x, 1.3).shape == (2, 2)
    assert np.ndim(sig(-2.0, 2.0)) == 0 and sig(-2.0, 2.0) == -4.0
    with pytest.raises(GainError, match=r"r = -0\.5"):
        sig(1.0, -0.5)


def test_D_diag():
    x = np.array([-2.0, 0.0, 0.5])
    np.testing.assert_allclose(D_diag(x, 0.1), [2.0**0.1, 0.0, 0.5**0.1])
    np.testing.assert_array_equal(D_diag(x, 0.0), [1.0, 1.0, 1.0])  # 0^0 = 1
    # It is the diagonal of D^r: D^r(x) @ v == D_diag(x, r) * v.
    v = np.array([1.0, -3.0, 2.0])
    np.testing.assert_allclose(np.diag(np.abs(x) ** 0.1) @ v, D_diag(x, 0.1) * v)
    with pytest.raises(GainError, match="r = -1"):
        D_diag(x, -1.0)


# --- switching constants (eqs. 30, 31, 33) ----------------------------------------------------


def test_notes_numbers_delta_0_3():
    c = switching_constants(0.3)
    assert (c.delta, c.alpha, c.r) == (0.3, 0.7, 1.7)
    assert c.K_a == pytest.approx(0.19221, abs=1e-5)
    assert c.K_b == pytest.approx(1.94059, abs=1e-5)
    assert c.k_f == pytest.approx(2.13280, abs=1e-5)
    assert c.k_h == pytest.approx(2.78219, abs=1e-5)


@pytest.mark.parametrize("delta", PAPER_DELTAS)
def test_eq31_solves_the_continuity_system(delta):
    alpha, r = 1 - delta, 2 - delta
    a = [
        [delta**r, delta ** (delta + 1)],
        [r * delta ** (r - 1), (delta * math.log(delta) + 1) * delta**delta],
    ]
    b = [delta**alpha, alpha * delta ** (alpha - 1)]
    np.testing.assert_allclose(np.linalg.solve(a, b), eq31(delta, alpha), rtol=1e-12)
    c = switching_constants(delta)
    np.testing.assert_allclose([c.K_a, c.K_b], eq31(delta, alpha), rtol=1e-15)


def test_eq31_does_not_fit_when_alpha_is_not_one_minus_delta():
    # Eq. 31 is only the solution for alpha = 1 - delta; with another alpha (and r = alpha + 1)
    # it would make f jump at delta, so the solved constants must differ from it.
    c = switching_constants(0.2, alpha=0.5)
    assert c.r == 1.5
    K_a31, K_b31 = eq31(0.2, 0.5)
    f_left_eq31 = K_a31 * 0.2**1.5 + K_b31 * 0.2**0.2 * 0.2
    assert abs(f_left_eq31 - 0.2**0.5) > 1e-2
    assert abs(c.K_a - K_a31) > 1e-2


@pytest.mark.parametrize("delta, alpha, r", ALL_PARAMS)
def test_f_and_h_continuous_at_delta(delta, alpha, r):
    c = switching_constants(delta, alpha, r)
    for edge in (delta, -delta):
        inside = np.nextafter(edge, 0.0)  # last float with |x| < delta
        assert abs(f(inside, c) - f(edge, c)) < 1e-9
        assert abs(h(inside, c) - h(edge, c)) < 1e-9
    # The outer branch at delta is the paper's sig^alpha and alpha |x|^(alpha-1).
    assert f(delta, c) == pytest.approx(delta**c.alpha, rel=1e-15)
    assert h(delta, c) == pytest.approx(c.alpha * delta ** (c.alpha - 1), rel=1e-15)


@pytest.mark.parametrize("delta, alpha, r", ALL_PARAMS)
def test_h_is_derivative_of_f(delta, alpha, r):
    c = switching_constants(delta, alpha, r)
    x = np.concatenate([np.linspace(-1, 1, 4001), delta * np.array([-1.001, -0.999, 0.999, 1.001])])
    # Skip exactly +-delta (the branch point) and a neighbourhood of 0, where f'' is infinite
    # (|x|^(r-2)) and the difference quotient is off by K_a eps^(r-1); h(0) is tested apart.
    x = x[(np.abs(np.abs(x) - delta) > 0) & (np.abs(x) > 1e-3)]
    eps = 1e-6
    fd = (f(x + eps, c) - f(x - eps, c)) / (2 * eps)
    np.testing.assert_allclose(fd, h(x, c), rtol=1e-6, atol=5e-6)


@pytest.mark.parametrize("delta, alpha, r", ALL_PARAMS)
def test_f_odd_h_even_and_values_at_zero(delta, alpha, r):
    c = switching_constants(delta, alpha, r)
    x = dense_grid(delta)[::50]
    np.testing.assert_array_equal(f(-x, c), -f(x, c))
    np.testing.assert_array_equal(h(-x, c), h(x, c))
    assert f(0.0, c) == 0.0
    assert h(0.0, c) == c.K_b
    # h is continuous at 0 (r > 1), but only Hoelder: h(x) - K_b ~ K_a r |x|^(r-1).
    assert h(1e-40, c) == pytest.approx(c.K_b, rel=1e-6)
    # The inner branch is eq. 30 itself.
    xi = np.linspace(-0.99 * delta, 0.99 * delta, 101)
    ref = c.K_a * np.abs(xi) ** c.r * np.sign(xi) + c.K_b * delta ** np.abs(xi) * xi
    np.testing.assert_allclose(f(xi, c), ref, rtol=1e-13, atol=1e-16)


def test_f_h_shapes_and_huge_arguments():
    c = switching_constants(0.3)
    x = np.array([[-1e308, 0.0], [0.1, 1e308]])
    assert f(x, c).shape == h(x, c).shape == (2, 2)
    assert np.all(np.isfinite(f(x, c))) and np.all(np.isfinite(h(x, c)))
    assert np.ndim(f(0.2, c)) == 0 and np.ndim(h(0.2, c)) == 0


@pytest.mark.parametrize("delta, alpha, r", ALL_PARAMS)
def test_bounds_hold_on_dense_grid(delta, alpha, r):
    for mode in ("paper", "tight"):
        c = switching_constants(delta, alpha, r, bounds=mode)
        x = dense_grid(delta)
        assert np.all(np.abs(f(x, c)) <= c.k_f * np.abs(x) * (1 + 1e-12))
        assert np.all(np.abs(h(x, c)) <= c.k_h * (1 + 1e-12))


@pytest.mark.parametrize("delta, alpha, r", ALL_PARAMS)
def test_tight_bounds_are_attained(delta, alpha, r):
    c = switching_constants(delta, alpha, r, bounds="tight")
    x = dense_grid(delta)
    # With K_a < 0 the supremum is the limit at x = 0: |f(x)|/|x| -> |K_b| and h(0) = K_b.
    sup_f = max(np.max(np.abs(f(x, c)) / np.abs(x)), abs(c.K_b))
    sup_h = max(np.max(np.abs(h(x, c))), abs(h(0.0, c)))
    assert sup_f >= c.k_f * (1 - 1e-7)
    assert sup_h >= c.k_h * (1 - 1e-7)


@pytest.mark.parametrize("delta", [0.1, 0.2, 0.3])
def test_eq33_is_valid_but_not_tight(delta):
    # Measured: eq. 33 bounds f and h (test above) but is not their least bound. Its k_f is
    # K_a + K_b, while sup |f|/|x| and sup |h| both sit just above K_b, near x = 0; for
    # delta = 0.3 eq. 33 is 10 % (k_f) and 43 % (k_h) above them.
    paper = switching_constants(delta)
    tight = switching_constants(delta, bounds="tight")
    assert paper.k_f == pytest.approx(paper.K_a + paper.K_b, rel=1e-12)
    assert paper.k_f > 1.05 * tight.k_f
    assert paper.k_h > 1.3 * tight.k_h
    assert tight.k_f == pytest.approx(paper.K_b, rel=1e-3)
    assert tight.k_h == pytest.approx(paper.K_b, rel=1e-3)
    # The constants K_a, K_b do not depend on the bounds mode.
    assert (tight.K_a, tight.K_b) == (paper.K_a, paper.K_b)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"delta": 0.5}, "delta = 0.5"),
        ({"delta": 0.0}, "delta = 0.0"),
        ({"delta": -0.1}, "delta = -0.1"),
        ({"delta": math.exp(-1)}, "delta = "),
        ({"delta": float("nan")}, "delta = nan"),
        ({"delta": 0.3, "alpha": 1.0}, "alpha = 1.0"),
        ({"delta": 0.3, "alpha": 0.0}, "alpha = 0.0"),
        ({"delta": 0.3, "alpha": 0.7, "r": 1.0}, "r = 1.0"),
        ({"delta": 0.3, "alpha": 0.7, "r": 0.5}, "r = 0.5"),
    ],
)
def test_bad_parameters_raise_gain_error(kwargs, name):
    with pytest.raises(GainError, match=name) as info:
        switching_constants(**kwargs)
    assert "breaks" in str(info.value)
    assert isinstance(info.value, SfsmcError) and isinstance(info.value, ValueError)


def test_bad_bounds_mode():
    with pytest.raises(GainError, match="bounds"):
        switching_constants(0.3, bounds="loose")  # type: ignore[arg-type]


# --- psi (eq. 67) and b(S) (eq. 43) -----------------------------------------------------------


def test_psi_matches_eq67_and_saturates():
    s = np.linspace(-5, 5, 1001)
    for rho in (0.5, 2.0, 100.0):
        arg = rho * s
        ok = np.abs(arg) < 700  # where exp does not overflow
        ref = (np.exp(arg[ok]) - 1) / (np.exp(arg[ok]) + 1)
        np.testing.assert_allclose(psi(rho, s[ok]), ref, rtol=1e-12, atol=1e-15)
    huge = psi(100.0, np.array([1e6, -1e6, 1e300, -1e300]))
    np.testing.assert_array_equal(huge, [1.0, -1.0, 1.0, -1.0])
    assert psi(100.0, 0.0) == 0.0
    # Element-wise, with one rho per entry too.
    np.testing.assert_allclose(psi([1.0, 2.0], [1.0, 1.0]), np.tanh([0.5, 1.0]))
    with pytest.raises(GainError, match="rho_w"):
        psi(0.0, 1.0)


def test_unit_direction():
    rng = np.random.default_rng(0)
    for n in (1, 2, 6, 7):
        for _ in range(20):
            s = rng.normal(size=n) * 10.0 ** rng.uniform(-200, 200)
            b = unit_direction(s)
            assert np.linalg.norm(b) == pytest.approx(1.0, rel=1e-14)
            np.testing.assert_allclose(
                b * np.linalg.norm(s / np.max(np.abs(s))), s / np.max(np.abs(s))
            )
    np.testing.assert_array_equal(unit_direction(np.zeros(3)), np.zeros(3))
    np.testing.assert_allclose(unit_direction([3.0, -4.0]), [0.6, -0.8])
    np.testing.assert_allclose(unit_direction([1e-320, 0.0]), [1.0, 0.0])
    np.testing.assert_allclose(unit_direction([1e300, 1e300]), [2**-0.5, 2**-0.5])
    assert np.all(np.isnan(unit_direction([np.inf, 1.0])))
    rows = rng.normal(size=(5, 3)) * 10.0 ** rng.uniform(-200, 200, size=(5, 1))
    rows[1] = 0.0
    np.testing.assert_allclose(unit_direction(rows), [unit_direction(r) for r in rows], rtol=1e-15)
    with pytest.raises(ValueError, match="vector"):
        unit_direction(1.0)
