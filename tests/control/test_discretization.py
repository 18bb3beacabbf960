"""Tests of sfsmc.control.discretization: the implicit step S+ + h F(S+) contains S_hat (issue 10).

The residual is recomputed here from the formula of F (eqs 41-44, 66-67), not through the
module; closed forms (soft thresholding, the quadratic cases) and the second-order expansion of
backward against forward Euler are independent checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sfsmc.control.discretization import ReachingLaw, explicit_step, implicit_step
from sfsmc.exceptions import GainError, ScenarioError, SfsmcError

pytestmark = pytest.mark.filterwarnings("error")

TABLE1 = {"k1": 5.0, "k2": 5.0, "nu1": 2.5, "nu2": 0.5}  # the paper's Table 1


def residual(s_plus, s_hat, h, k1, k2, nu1, nu2, w, switching, rho=None):
    """S+ + h F(S+) - S_hat with F's selection sign(S+) (the set-valued case is tested apart)."""
    s_plus = np.asarray(s_plus, dtype=float)
    a = np.abs(s_plus)
    psi = np.sign(s_plus) if switching == "unit" else np.tanh(0.5 * np.asarray(rho) * s_plus)
    f = np.sign(s_plus) * (k1 * a**nu1 + k2 * a**nu2) + w * psi
    return s_plus + h * f - s_hat


def check_solution(s_plus, s_hat, h, k1, k2, nu1, nu2, w, switching, rho=None):
    """The properties issue 10 lists, element-wise."""
    s_plus, s_hat = np.broadcast_arrays(np.asarray(s_plus), np.asarray(s_hat, dtype=float))
    assert np.all(np.isfinite(s_plus))
    assert np.all(np.abs(s_plus) <= np.abs(s_hat))  # no overshoot
    assert np.all((np.sign(s_plus) == np.sign(s_hat)) | (s_plus == 0))  # sign kept
    band = np.broadcast_to(np.abs(s_hat) <= h * w, s_hat.shape)
    if switching == "unit":
        np.testing.assert_array_equal(s_plus[band], 0.0)  # exact zero inside the band
        assert np.all(s_plus[~band] != 0)
    else:
        assert np.all(s_plus[s_hat != 0] != 0)
    r = residual(s_plus, s_hat, h, k1, k2, nu1, nu2, w, switching, rho)
    live = s_plus != 0
    rel = np.abs(r[live]) / np.abs(s_hat[live])
    assert rel.size == 0 or rel.max() <= 1e-12, f"relative residual {rel.max():.3g}"


# --- accuracy over the whole range ------------------------------------------------------------


@pytest.mark.parametrize("switching", ["unit", "tanh"])
def test_residual_sign_and_no_overshoot_from_1e_12_to_1e8(switching):
    magnitudes = np.geomspace(1e-12, 1e8, 401)
    s_hat = np.concatenate([magnitudes, -magnitudes, [0.0]])
    h, w, rho = 1e-3, 50.0, 100.0
    for k1, k2 in [(5.0, 5.0), (5.0 / 0.005, 5.0 / 0.005), (1e-2, 1e4), (1e4, 1e-2)]:
        law = ReachingLaw(k1, k2, 2.5, 0.5, switching, rho)
        s_plus = law.implicit_step(s_hat, h, w)
        check_solution(s_plus, s_hat, h, k1, k2, 2.5, 0.5, w, switching, rho)
        assert s_plus[-1] == 0.0


def test_unit_band_is_exact_zero_and_its_edge():
    h, w = 1e-3, 40.0
    law = ReachingLaw(**TABLE1, switching="unit")
    edge = h * w
    inside = np.array([edge, -edge, 0.5 * edge, 1e-300, -0.999999 * edge])
    np.testing.assert_array_equal(law.implicit_step(inside, h, w), 0.0)
    outside = np.array([edge * (1 + 1e-9), -edge * (1 + 1e-6), 2 * edge])
    s_plus = law.implicit_step(outside, h, w)
    assert np.all(s_plus != 0) and np.all(np.sign(s_plus) == np.sign(outside))
    check_solution(s_plus, outside, h, 5.0, 5.0, 2.5, 0.5, w, "unit")


@settings(max_examples=300, deadline=None)
@given(
    log_s=st.floats(-12, 8),
    negative=st.booleans(),
    log_h=st.floats(-5, -1),
    log_k1=st.floats(-2, 4),
    log_k2=st.floats(-2, 4),
    nu1=st.floats(1.01, 4.0),
    nu2=st.floats(0.05, 0.99),
    log_w=st.one_of(st.just(None), st.floats(-3, 4)),
    log_rho=st.floats(-1, 4),
    switching=st.sampled_from(["unit", "tanh"]),
)
def test_property_random_inputs(
    log_s, negative, log_h, log_k1, log_k2, nu1, nu2, log_w, log_rho, switching
):
    s_hat = (-1.0 if negative else 1.0) * 10.0**log_s
    h, k1, k2, rho = 10.0**log_h, 10.0**log_k1, 10.0**log_k2, 10.0**log_rho
    w = 0.0 if log_w is None else 10.0**log_w
    law = ReachingLaw(k1, k2, nu1, nu2, switching, rho)
    s_plus = law.implicit_step(np.array([s_hat]), h, w)
    check_solution(s_plus, np.array([s_hat]), h, k1, k2, nu1, nu2, w, switching, rho)


@settings(max_examples=100, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    switching=st.sampled_from(["unit", "tanh"]),
)
def test_property_arrays_per_joint_gains(seed, switching):
    """A (100, 7) batch with per-joint gains, per-row w: the residual, and each element as the
    scalar solve gives it alone."""
    rng = np.random.default_rng(seed)
    s_hat = rng.standard_normal((100, 7)) * 10.0 ** rng.uniform(-6, 3, (100, 7))
    k1, k2 = 10.0 ** rng.uniform(-1, 4, 7), 10.0 ** rng.uniform(-1, 4, 7)
    w = 10.0 ** rng.uniform(-1, 3, (100, 1))
    h, rho = 1e-3, 10.0 ** rng.uniform(0, 3, 7)
    law = ReachingLaw(k1, k2, 2.5, 0.5, switching, rho)
    s_plus = law.implicit_step(s_hat, h, w)
    assert s_plus.shape == (100, 7)
    check_solution(s_plus, s_hat, h, k1, k2, 2.5, 0.5, w, switching, rho)
    for b, j in ((0, 0), (57, 3), (99, 6)):
        alone = ReachingLaw(k1[j], k2[j], 2.5, 0.5, switching, rho[j])
        assert alone.implicit_step(s_hat[b, j], h, w[b, 0]) == s_plus[b, j]


# --- closed forms -----------------------------------------------------------------------------


def test_pure_sign_is_soft_thresholding():
    """K1 = K2 = 0: S+ = sign(S_hat) max(|S_hat| - h w, 0) (Acary-Brogliato's implicit sign)."""
    s_hat = np.linspace(-3, 3, 601)
    h, w = 0.01, 70.0
    law = ReachingLaw(0.0, 0.0, 2.5, 0.5, "unit")
    expected = np.sign(s_hat) * np.maximum(np.abs(s_hat) - h * w, 0.0)
    np.testing.assert_allclose(law.implicit_step(s_hat, h, w), expected, rtol=1e-14, atol=1e-15)


def test_quadratic_closed_forms():
    """Exponents where the scalar equation is a quadratic: nu2 = 1/2 with K1 = 0 (in sqrt|S+|)
    and nu1 = 2 with K2 = 0 (in |S+|)."""
    a_hat = np.geomspace(1e-10, 1e6, 200)
    h, w = 2e-3, 3.0
    c = a_hat - h * w
    c = c[c > 0]
    a_hat = a_hat[-c.size :]
    q = h * 7.0  # z^2 + q z - c = 0, z = sqrt(a); written to avoid cancellation
    z = 2 * c / (q + np.sqrt(q * q + 4 * c))
    law = ReachingLaw(0.0, 7.0, 2.5, 0.5, "unit")
    np.testing.assert_allclose(law.implicit_step(a_hat, h, w), z * z, rtol=1e-13)
    p = h * 11.0  # p a^2 + a - c = 0
    a = 2 * c / (1 + np.sqrt(1 + 4 * p * c))
    law = ReachingLaw(11.0, 0.0, 2.0, 0.5, "unit")
    np.testing.assert_allclose(law.implicit_step(-a_hat, h, w), -a, rtol=1e-13)


# --- consistency: implicit -> explicit as h -> 0 ------------------------------------------------


@pytest.mark.parametrize("switching", ["unit", "tanh"])
def test_implicit_tends_to_explicit_at_second_order(switching):
    """Backward minus forward Euler is h^2 F'(S) F(S) + O(h^3) (Taylor expansion of
    S+ = S - h F(S+)); F' is taken from the formula, not from the module."""
    s = np.array([-1.7, -0.2, 0.05, 0.6, 2.3])
    k1, k2, nu1, nu2, w, rho = 5.0, 5.0, 2.5, 0.5, 3.0, 10.0
    law = ReachingLaw(k1, k2, nu1, nu2, switching, rho)
    a = np.abs(s)
    f = np.sign(s) * (k1 * a**nu1 + k2 * a**nu2)
    df = k1 * nu1 * a ** (nu1 - 1) + k2 * nu2 * a ** (nu2 - 1)
    if switching == "unit":
        f = f + w * np.sign(s)
    else:
        th = np.tanh(0.5 * rho * s)
        f, df = f + w * th, df + w * 0.5 * rho * (1 - th**2)
    errors = []
    for h in (1e-2, 1e-3, 1e-4, 1e-5):
        gap = law.implicit_step(s, h, w) - law.explicit_step(s, h, w)
        np.testing.assert_allclose(gap / h**2, df * f, rtol=30 * h * np.max(df), atol=0)
        errors.append(np.max(np.abs(gap / (h * f))))  # relative to the step itself
    assert errors == sorted(errors, reverse=True) and errors[-1] < 1e-3


@pytest.mark.parametrize("w", [1.0, 10.0])
def test_samples_to_zero_between_the_flow_time_and_its_bound(w):
    """Unit switching reaches S = 0 exactly after N samples with G(x0) <= N h <= G(x0) +
    h (1 + ln(F(x0) / w)), G(x0) = int_0^x0 ds / F(s) the continuous settling time: the flow
    is never behind the implicit sequence, and the implicit lag is logarithmic in x0
    (proto/DERIVATION.md section 8)."""
    from scipy import integrate

    k, h = 5.0, 1e-3
    law = ReachingLaw(k, k, 2.5, 0.5, "unit")

    def F(s):
        return k * s**2.5 + k * s**0.5 + w

    for x0 in (0.05, 1.0, 30.0, 1e3):
        x, steps = np.array([x0]), 0
        while x[0] > 0:
            x = law.implicit_step(x, h, w)
            steps += 1
        g0, _ = integrate.quad(lambda s: 1.0 / F(s), 0.0, x0, limit=200)
        assert g0 <= steps * h <= g0 + h * (1.0 + math.log(F(x0) / w))


def test_explicit_overshoots_where_implicit_does_not():
    """A light joint (K / m = 1000 s^-1 per unit) at 1 ms: forward Euler flips the sign."""
    law = ReachingLaw(1000.0, 1000.0, 2.5, 0.5, "unit")
    s_hat = np.array([3.0])
    assert law.explicit_step(s_hat, 1e-3, 10.0)[0] < -3.0
    s_plus = law.implicit_step(s_hat, 1e-3, 10.0)
    assert 0 < s_plus[0] < 3.0


# --- effort box -------------------------------------------------------------------------------


@pytest.mark.parametrize("switching", ["unit", "tanh"])
def test_box_gives_the_root_of_the_saturated_equation(switching):
    """S+ = S_hat + h clip(-F(S+), u_min, u_max), checked on the returned S+ itself."""
    rng = np.random.default_rng(4)
    s_hat = rng.standard_normal(500) * 10.0 ** rng.uniform(-4, 2, 500)
    u_min, u_max = -rng.uniform(0, 300, 500), rng.uniform(0, 300, 500)
    h, w, rho = 1e-3, 20.0, 100.0
    law = ReachingLaw(800.0, 800.0, 2.5, 0.5, switching, rho)
    s_plus = law.implicit_step(s_hat, h, w, u_min, u_max)
    u = (s_plus - s_hat) / h
    assert np.all((u >= u_min - 1e-9) & (u <= u_max + 1e-9))
    free = law.implicit_step(s_hat, h, w)
    clipped = (free - s_hat) / h
    saturated = (clipped < u_min) | (clipped > u_max)
    assert saturated.sum() > 50  # the box binds for a good part of the samples
    np.testing.assert_array_equal(s_plus[~saturated], free[~saturated])
    # saturated samples: the clipped correction is -F(S+) clipped, F single-valued there
    f = residual(s_plus, s_plus, h, 800.0, 800.0, 2.5, 0.5, w, switching, rho) / h  # F(S+)
    np.testing.assert_allclose(u[saturated], np.clip(-f, u_min, u_max)[saturated], rtol=1e-9)
    assert np.all(np.abs(f[saturated]) >= np.abs(u[saturated]))  # the box did the limiting
    # a box containing 0 keeps the sign and the no-overshoot property
    assert np.all(np.abs(s_plus) <= np.abs(s_hat))
    assert np.all((np.sign(s_plus) == np.sign(s_hat)) | (s_plus == 0))


def test_box_not_containing_zero():
    """Gravity alone exceeds the effort (u_max < 0): the root is still unique, S+ = S_hat +
    h u_max, and it may cross zero (the arm cannot be held)."""
    law = ReachingLaw(**TABLE1)
    s_plus = law.implicit_step(np.array([0.01]), 1e-3, 1.0, u_min=-50.0, u_max=-20.0)
    np.testing.assert_allclose(s_plus, [0.01 - 1e-3 * 20.0])


# --- shapes, special values ---------------------------------------------------------


def test_shapes_and_scalars():
    law = ReachingLaw(np.full(7, 5.0), 5.0, 2.5, 0.5, "tanh", 100.0)
    assert law.implicit_step(np.ones((100, 7)), 1e-3, 2.0).shape == (100, 7)
    assert law.implicit_step(1.0, 1e-3, 2.0).shape == (7,)
    scalar = ReachingLaw(**TABLE1).implicit_step(0.3, 1e-3)
    assert np.ndim(scalar) == 0 and 0 < scalar < 0.3
    per_row = ReachingLaw(np.full((3, 1), 5.0), 5.0, 2.5, 0.5)
    np.testing.assert_allclose(
        per_row.implicit_step(np.ones((3, 4)), 1e-3, 0.0),
        ReachingLaw(**TABLE1).implicit_step(np.ones((3, 4)), 1e-3, 0.0),
        rtol=1e-14,
    )


def test_non_finite_inputs_pass_through():
    law = ReachingLaw(**TABLE1)
    out = law.implicit_step(np.array([np.nan, np.inf, -np.inf, 1.0]), 1e-3, 1.0)
    assert np.isnan(out[0]) and out[1] == np.inf and out[2] == -np.inf and 0 < out[3] < 1


def test_functional_forms_match_the_class():
    s = np.linspace(-2, 2, 9)
    law = ReachingLaw(**TABLE1, switching="tanh", rho=50.0)
    kwargs = {**TABLE1, "w": 4.0, "switching": "tanh", "rho": 50.0}
    np.testing.assert_array_equal(implicit_step(s, 1e-3, **kwargs), law.implicit_step(s, 1e-3, 4.0))
    np.testing.assert_array_equal(explicit_step(s, 1e-3, **kwargs), law.explicit_step(s, 1e-3, 4.0))


# --- refused input ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error", "words"),
    [
        ({"switching": "sign"}, GainError, "switching = 'sign' is not one of unit, tanh"),
        ({"k1": -1.0}, GainError, "k1 = -1.0 breaks k1 >= 0"),
        ({"k2": math.nan}, GainError, "k2 = nan"),
        ({"nu1": 1.0}, GainError, "nu1 = 1.0 breaks nu1 > 1"),
        ({"nu2": 1.0}, GainError, "nu2 = 1.0 breaks 0 < nu2 < 1"),
        ({"switching": "tanh"}, GainError, "rho = None"),
        ({"switching": "tanh", "rho": 0.0}, GainError, "rho = 0.0 breaks rho > 0"),
        ({"k1": np.ones(3), "k2": np.ones(4)}, GainError, "do not broadcast"),
    ],
)
def test_bad_gains_are_refused(kwargs, error, words):
    with pytest.raises(error, match=words.replace("(", r"\(")) as info:
        ReachingLaw(**{**TABLE1, **kwargs})
    assert isinstance(info.value, SfsmcError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("call", "error", "words"),
    [
        ({"h": 0.0}, ScenarioError, "h = 0.0 must be a finite step > 0"),
        ({"h": np.array([1e-3, -1.0])}, ScenarioError, "must be a finite step > 0"),
        ({"w": -1.0}, GainError, "w = -1.0 breaks w >= 0"),
        ({"w": np.array([1.0, np.nan])}, GainError, "breaks w >= 0"),
        ({"u_min": 1.0, "u_max": 0.0}, ScenarioError, "break u_min <= u_max"),
    ],
)
def test_bad_step_inputs_are_refused(call, error, words):
    args = {"s_hat": np.ones(2), "h": 1e-3, "w": 0.0, **call}
    with pytest.raises(error, match=words):
        ReachingLaw(**TABLE1).implicit_step(**args)
