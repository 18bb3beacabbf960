"""Fixed-time bounds (eqs 46-48) and their rigorous and tight readings (readings items 4, 5, 15)."""

from __future__ import annotations

import math

import pytest
from scipy import integrate

from sfsmc.control.fixed_time import (
    power_sum_tail,
    reaching_time_paper,
    reaching_time_rigorous,
    settling_bounds,
    sliding_time_paper,
    sliding_time_tight,
    worst_case_time,
)
from sfsmc.control.gains import SFSMCGains


def test_table1_gains_give_4_21_s():
    bounds = settling_bounds(SFSMCGains(), n=2, l=0.2859)
    assert bounds.T_r == pytest.approx(1.2485, abs=1e-4)
    assert bounds.T_s == pytest.approx(2.963, abs=1e-3)
    assert round(bounds.T_max, 2) == 4.21


@pytest.mark.parametrize(
    ("beta", "c", "expected"), [(1.5, 2.0, 5.33), (1.9, 2.0, 4.44), (1.9, 5.0, 1.77)]
)
def test_eq_86_p1_to_p3_sliding_times(beta, c, expected):
    assert sliding_time_paper(c, c, 0.7, beta) == pytest.approx(expected, abs=0.01)


def test_rigorous_reaching_time_reduces_to_eq_47_when_l_is_1():
    assert reaching_time_rigorous(5, 5, 2.5, 0.5, 2, 1.0) == pytest.approx(
        reaching_time_paper(5, 5, 2.5, 0.5, 2)
    )


def test_rigorous_reaching_time_of_the_paper_arm():
    # l = gamma1 + gamma2 = 0.2859: the proof supports about 6 s, not 1.25 s (readings item 4)
    value = reaching_time_rigorous(5, 5, 2.5, 0.5, 2, 0.28591)
    assert 5.8 < value < 6.2


def test_worst_case_time_closed_form():
    assert worst_case_time(1, 1, 0.5, 1.5) == pytest.approx(math.pi)
    a, b, p, q = 2.0, 0.7, 0.3, 1.8
    numeric, _ = integrate.quad(lambda x: 1 / (a * x**p + b * x**q), 0, math.inf)
    assert worst_case_time(a, b, p, q) == pytest.approx(numeric, rel=1e-8)


def test_tight_bounds_are_below_polyakov_bounds():
    bounds = settling_bounds(SFSMCGains(), n=2, l=0.2859)
    assert bounds.T_r_tight < bounds.T_r_rigorous
    assert bounds.T_s_tight < bounds.T_s_lemma1 == pytest.approx(bounds.T_s / 2)


def test_per_joint_gains_use_the_smallest_entry():
    gains = SFSMCGains(c1=(3.0, 2.0), c2=(3.0, 2.0), k1=(5.0, 7.0), k2=(9.0, 5.0))
    bounds = settling_bounds(gains, n=2, l=1.0)
    assert bounds.T_s == pytest.approx(sliding_time_paper(2.0, 2.0, 0.7, 1.9))
    assert bounds.T_r == pytest.approx(reaching_time_paper(5.0, 5.0, 2.5, 0.5, 2))


def test_tight_sliding_time_matches_a_simulation_of_eq_59():
    """Integrate e_dot = -c1 e^alpha - c2 e^beta from a huge e(0) down to delta."""
    c1, c2, alpha, beta, delta = 3.0, 3.0, 0.7, 1.9, 0.3
    bounds = settling_bounds(SFSMCGains(), n=2, l=1.0)

    def reach_delta(t, e):
        return e[0] - delta

    reach_delta.terminal = True
    solution = integrate.solve_ivp(
        lambda t, e: [-c1 * abs(e[0]) ** alpha - c2 * abs(e[0]) ** beta],
        (0, 10),
        [1e8],
        events=reach_delta,
        rtol=1e-10,
        atol=1e-12,
    )
    assert solution.t_events[0][0] == pytest.approx(bounds.T_s_tight, rel=1e-3)


@pytest.mark.parametrize(
    ("a", "b", "p", "q", "x0"),
    [
        (1.0, 1.0, 0.5, 1.5, 1e-6),  # a tiny start: the slow branch x^p dominates for decades
        (7.0, 0.2, 0.6, 1.4, 0.3),
        (50.0, 50.0, 0.2, 2.5, 100.0),  # far out: only the fast branch
        (0.05, 3.0, 0.9, 1.05, 1e-3),  # q near 1: a long, slow tail
        (2.0, 9.0, 0.01, 3.0, 1e3),
    ],
)
def test_power_sum_tail_agrees_with_scipy_quad(a, b, p, q, x0):
    """The numpy quadrature that keeps scipy out of the main job, against QUADPACK."""

    def f(x: float) -> float:
        return 1.0 / (a * x**p + b * x**q) if x < 1e300 else 0.0  # beyond: below 1e-15

    want = sum(
        integrate.quad(f, lo, hi, limit=500, epsabs=0.0, epsrel=1e-12)[0]
        for lo, hi in ((x0, 10 * x0), (10 * x0, 1e3 * x0), (1e3 * x0, math.inf))
    )
    assert power_sum_tail(a, b, p, q, x0) == pytest.approx(want, rel=1e-9)


def test_power_sum_tail_refuses_what_it_cannot_integrate():
    with pytest.raises(ValueError, match="q > 1"):
        power_sum_tail(1.0, 1.0, 0.5, 1.0, 1.0)  # x^-1: the tail diverges


def test_the_tight_sliding_time_is_the_whole_integral_from_delta():
    want = integrate.quad(lambda e: 1.0 / (2.0 * e**0.5 + 3.0 * e**1.5), 0.01, math.inf)[0]
    assert sliding_time_tight(2.0, 3.0, 0.5, 1.5, 0.01) == pytest.approx(want, rel=1e-9)
