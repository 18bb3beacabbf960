"""Fixed-time bounds T_max = T_r + T_s (eqs 46-48), as printed and as the proof supports.

Three readings are computed side by side:

* **paper**: eqs 47 and 48 as printed (T_max = 4.21 s for Table 1).
* **rigorous**: the reaching bound that actually follows from the proof once the factor between
  V and ||S|| dropped from eq 58 is restored (readings item 4): with ||S||^2 = l V,
  ``T_r <= 2 / (k1 n^((1-nu1)/2) l^((1+nu1)/2) (nu1-1)) + 2 / (k2 l^((1+nu2)/2) (1-nu2))``.
  The sliding phase keeps eq 48, which is valid (conservative by a factor 2, readings item 5).
* **tight**: the least upper bounds of the same comparison systems (readings item 15): for
  ``x_dot = -a x^p - b x^q`` the worst case over all initial states is
  ``Gamma(m_p) Gamma(m_q) / (q - p) a^(-m_q) b^(-m_p)`` (Aldana-Lopez et al., 2019), and the
  sliding phase's time to reach |e| = delta from anywhere is
  ``int_delta^inf de / (c1 e^alpha + c2 e^beta)``.

What T_max bounds (readings item 6): the time to reach the ball |e_i| <= delta, assuming ideal
sliding (S = 0 exactly once reached). Inside the ball convergence is only asymptotic, and with
the smooth switching of eqs 66-67 S reaches only a neighbourhood of 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .gains import SFSMCGains

#: One line on what T_max means, printed wherever T_max is shown (readings item 6).
T_MAX_MEANING = (
    "T_max bounds the time to reach |e_i| <= delta assuming ideal sliding (S = 0 once reached); "
    "inside that ball convergence is only asymptotic, and with tanh switching S only reaches a "
    "neighbourhood of 0."
)


#: What the implicit law's T_max assumes, each checked by the runs that lean on it
#: (:func:`sfsmc.cases.verdict.assess`; readings item 37).
IMPLICIT_ASSUMPTIONS = (
    "the effort box does not bind (the law's correction is not saturated)",
    "the time-delay estimate's error stays within the robust gain w",
    "S stays in its band once reached (sliding)",
)
#: What eqs 46-48 and their readings bound: the paper's law, in continuous time.
PAPER_MEANING = (
    "eqs 46-48 and their rigorous and tight readings bound the paper's law in continuous time "
    "(readings items 4, 5, 15), not the sampled implicit law"
)


def reaching_time_paper(k1: float, k2: float, nu1: float, nu2: float, n: int) -> float:
    """Reaching time T_r of eq 47 as printed [s] (k1, k2: smallest diagonal entries)."""
    return 2.0 / (k1 * n ** ((1 - nu1) / 2) * (nu1 - 1)) + 2.0 / (k2 * (1 - nu2))


def _reaching_coefficients(
    k1: float, k2: float, nu1: float, nu2: float, n: int, l: float
) -> tuple[float, float, float, float]:
    """``V_dot <= -a V^p - b V^q`` with p < 1 < q, from eqs 55-57 and ||S||^2 = l V."""
    p, q = (1 + nu2) / 2, (1 + nu1) / 2
    a = k2 * l**p
    b = k1 * n ** ((1 - nu1) / 2) * l**q
    return a, b, p, q


def reaching_time_rigorous(k1: float, k2: float, nu1: float, nu2: float, n: int, l: float) -> float:
    """Reaching time with the V-to-||S|| factor l restored (readings item 4) [s].

    ``l = gamma1 + gamma2`` for the paper's constant M0 (||S||^2 = l V with V = S^T M0 S / 2);
    the inertia-shaped variant uses ``l = 2 / max lambda_max(M_hat)`` (readings item 14).
    For l = 1 this is eq 47.
    """
    a, b, p, q = _reaching_coefficients(k1, k2, nu1, nu2, n, l)
    return 1.0 / (b * (q - 1)) + 1.0 / (a * (1 - p))


def reaching_time_tight(k1: float, k2: float, nu1: float, nu2: float, n: int, l: float) -> float:
    """Least upper bound of the reaching time of the comparison system (readings item 15) [s]."""
    a, b, p, q = _reaching_coefficients(k1, k2, nu1, nu2, n, l)
    return float(worst_case_time(a, b, p, q))


def worst_case_time(a: float, b: float, p: float, q: float) -> float:
    """``sup_x0 T(x0)`` for ``x_dot = -a x^p - b x^q`` (0 < p < 1 < q, x > 0) [s].

    Equals ``int_0^inf dx / (a x^p + b x^q)``, whose closed form is
    ``Gamma(m_p) Gamma(m_q) / (q - p) * a^(-m_q) * b^(-m_p)``, m_p = (1-p)/(q-p),
    m_q = (q-1)/(q-p).
    """
    m_p, m_q = (1 - p) / (q - p), (q - 1) / (q - p)
    return math.gamma(m_p) * math.gamma(m_q) / (q - p) * a ** (-m_q) * b ** (-m_p)


#: Gauss-Legendre nodes and weights on [0, 1], per panel of :func:`power_sum_tail`.
_NODES, _WEIGHTS = (lambda x, w: ((x + 1) / 2, w / 2))(*np.polynomial.legendre.leggauss(20))
#: The part of the tail :func:`power_sum_tail` may leave out, relative to the tail.
TAIL_TOLERANCE = 1e-16


def power_sum_tail(a: float, b: float, p: float, q: float, x0: float) -> float:
    """``int_x0^inf dx / (a x^p + b x^q)`` for a, b, x0 > 0 and q > 1 [s when x is |S| or |e|].

    In u = ln(x / x0) the integrand x / (a x^p + b x^q) is smooth and, once b x^q dominates,
    decays as exp(-(q - 1) u), so panels of width 1 in u with 20 Gauss-Legendre nodes each
    integrate it to rounding; they stop at the U beyond which the rest, at most
    (x0 e^U)^(1-q) / (b (q - 1)), is below :data:`TAIL_TOLERANCE` of a lower bound of the tail
    (the integrand decreases, so the tail exceeds x0 / (a (2 x0)^p + b (2 x0)^q)). It replaces
    scipy's ``quad``, whose import (a second) the main job paid for one number
    (``tests/control/test_fixed_time.py`` holds it to ``quad``).
    """
    if not (a > 0 and b > 0 and x0 > 0 and q > 1):
        raise ValueError(f"power_sum_tail needs a, b, x0 > 0 and q > 1 ({a}, {b}, {x0}, {q})")
    lower = x0 / (a * (2 * x0) ** p + b * (2 * x0) ** q)
    # (x0 e^U)^(1-q) / (b (q-1)) = tol * lower  <=>  U = ln(...) / (1 - q) - ln x0
    end = math.log(TAIL_TOLERANCE * lower * b * (q - 1)) / (1 - q) - math.log(x0)
    panels = min(max(1, math.ceil(end)), 10**6)  # q near 1: long, but still milliseconds
    log_x = math.log(x0) + (np.arange(panels)[:, None] + _NODES[None, :]).ravel()
    # x / (a x^p + b x^q) with the powers as exponentials: far out the second one overflows to
    # inf and the integrand to 0, where x^q itself would give inf / inf
    with np.errstate(over="ignore"):
        integrand = 1.0 / (a * np.exp((p - 1) * log_x) + b * np.exp((q - 1) * log_x))
    return float(np.tile(_WEIGHTS, panels) @ integrand)


def _crossing(f, value: float, low: float) -> float:
    """The x >= low where the increasing f(x) reaches value (bisection, to rounding)."""
    high = max(2.0 * low, 1.0)
    while f(high) < value:
        high *= 2.0
    for _ in range(200):
        middle = 0.5 * (low + high)
        if middle in (low, high):
            break
        low, high = (middle, high) if f(middle) < value else (low, middle)
    return high


def sliding_time_paper(c1: float, c2: float, alpha: float, beta: float) -> float:
    """Sliding time T_s of eq 48 as printed [s] (c1, c2: smallest diagonal entries)."""
    return 2.0 / (c1 * (1 - alpha)) + 2.0 / (c2 * (beta - 1))


def sliding_time_lemma1(c1: float, c2: float, alpha: float, beta: float) -> float:
    """Lemma 1 applied directly to eq 59: half of eq 48 (readings item 5) [s]."""
    return 1.0 / (c1 * (1 - alpha)) + 1.0 / (c2 * (beta - 1))


def sliding_time_tight(c1: float, c2: float, alpha: float, beta: float, delta: float) -> float:
    """Exact worst-case time for eq 59 to bring |e| from anywhere down to delta [s]."""
    return power_sum_tail(c1, c2, alpha, beta, delta)


@dataclass(frozen=True)
class SettlingBounds:
    """T_r, T_s and T_max by each reading [s]; see the module docstring."""

    T_r: float
    T_s: float
    T_max: float
    T_r_rigorous: float
    T_max_rigorous: float
    T_s_lemma1: float
    T_r_tight: float
    T_s_tight: float
    T_max_tight: float
    l: float

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def settling_bounds(gains: SFSMCGains, n: int, l: float) -> SettlingBounds:
    """All fixed-time bounds for ``gains`` on an ``n``-joint robot with V-to-||S|| factor ``l``.

    Per-joint gains enter eqs 47-48 by their smallest entry (lambda_min); the tight sliding
    time is the worst joint's.
    """
    gains.check_joints(n)
    k1, k2 = gains.smallest("k1"), gains.smallest("k2")
    c1, c2 = gains.smallest("c1"), gains.smallest("c2")
    alpha, beta = gains.alpha, gains.beta
    t_r = reaching_time_paper(k1, k2, gains.nu1, gains.nu2, n)
    t_s = sliding_time_paper(c1, c2, alpha, beta)
    t_r_rigorous = reaching_time_rigorous(k1, k2, gains.nu1, gains.nu2, n, l)
    t_r_tight = reaching_time_tight(k1, k2, gains.nu1, gains.nu2, n, l)
    c1_all, c2_all = gains.vector("c1", n), gains.vector("c2", n)
    t_s_tight = max(
        sliding_time_tight(a, b, alpha, beta, gains.delta)
        for a, b in zip(c1_all, c2_all, strict=True)
    )
    return SettlingBounds(
        T_r=t_r,
        T_s=t_s,
        T_max=t_r + t_s,
        T_r_rigorous=t_r_rigorous,
        T_max_rigorous=t_r_rigorous + t_s,
        T_s_lemma1=sliding_time_lemma1(c1, c2, alpha, beta),
        T_r_tight=t_r_tight,
        T_s_tight=t_s_tight,
        T_max_tight=t_r_tight + t_s_tight,
        l=l,
    )


# -- the implicit law as shipped (readings items 25-28, 36) -------------------------------------
@dataclass(frozen=True)
class ImplicitBounds:
    """The settling bound of the implicit law as shipped (:mod:`sfsmc.control.controllers.sfsmc`)
    [s], from every state the robot allows or from one run's own start (readings items 28, 37).

    Attributes:
        T_r: Reaching time of the flow, the worst joint's: the scalar system
            |S_i|' = -k1 |S_i|^nu1 - k2 |S_i|^nu2 (k the law's gains as accelerations: K / m0 in
            the paper's form) from |S_i(0)| (from anywhere: its least upper bound); with an
            element-wise F each S_i is a scalar system, so no n or V-to-||S|| factor enters.
        T_r_sampled: The sampled law's reaching bound, ``reaching_samples`` dt: what T_max adds.
        T_s: Sliding time of the worst joint: with the velocity cap P_i, the error is traversed
            at the speed P_i down to e_P,i (where C1 f + C2 sig^beta = P_i), then eq 59's
            sliding from e_P,i (not from infinity) to delta.
        T_max: T_r_sampled + T_s.
        I_S: sup of int |S| dt over the reaching phase [rad] (bounds the drift of e then).
        reaching_samples: Samples to S = 0 (unit switching) from the largest |S(0)| the
            velocity limits allow (``s_initial``) down to the band h w = 1e-2 rad/s:
            ceil(T_r / h) + 1 + ceil(ln(F(S(0)) h / 1e-2)) (the implicit sequence lags the flow
            by at most a log term: practically fixed-time, readings item 28).
        capped: The velocity cap is on.
        e_initial: The |e_i(0)| the traversal starts from, per joint [rad or scaled units].
        s_initial: The |S_i(0)| the reaching starts from, per joint [rad/s].
    """

    T_r: float
    T_s: float
    T_max: float
    I_S: float
    reaching_samples: int
    capped: bool
    T_r_sampled: float = math.nan
    e_initial: tuple[float, ...] = ()
    s_initial: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def capped_sliding_time(
    c1: float,
    c2: float,
    alpha: float,
    beta: float,
    delta: float,
    cap: float,
    farthest: float,
    t_r: float,
    i_s: float,
) -> float:
    """Worst time for one joint on S = 0 to bring |e| down to delta with the velocity cap [s].

    On S = 0, e_dot = -sat_P(C1 f(e) + C2 sig^beta(e)). The error at the end of the reaching
    phase is at most ``farthest`` + P T_r + I_S (it starts within the joint range and drifts
    by |S| + P during reaching); it is traversed at the speed P down to e_P, where the e-part
    equals P (delta if it does there already), then eq 59 brings it from e_P to delta. Without
    a cap (P = inf) this is the exact worst-case time of eq 59 from anywhere (readings item 15).
    """
    if not math.isfinite(cap):
        return sliding_time_tight(c1, c2, alpha, beta, delta)

    def part(e: float) -> float:  # C1 f(e) + C2 sig^beta(e) on the outer branch, e >= delta
        return c1 * e**alpha + c2 * e**beta

    e_p = delta if part(delta) >= cap else _crossing(part, cap, delta)
    traverse = max(0.0, farthest + cap * t_r + i_s - e_p) / cap
    rest = 0.0
    if e_p > delta:  # int_delta^e_p de / part(e), as the difference of two tails
        rest = power_sum_tail(c1, c2, alpha, beta, delta) - power_sum_tail(c1, c2, alpha, beta, e_p)
    return traverse + rest


#: Without a velocity limit the reaching bound in samples is stated from this |S(0)| [rad/s];
#: it always ends in this band [rad/s].
SAMPLES_FROM = 100.0
SAMPLES_BAND = 1e-2


def reaching_time_from(k1: float, k2: float, nu1: float, nu2: float, s0: float) -> float:
    """int_0^s0 ds / (k1 s^nu1 + k2 s^nu2): the flow's time from |S| = s0 to 0 [s]; the least
    upper bound over every start for s0 = inf (:func:`worst_case_time`)."""
    whole = worst_case_time(k2, k1, nu2, nu1)
    if math.isinf(s0):
        return whole
    if s0 <= 0:
        return 0.0
    # the supremum less the tail beyond s0 (one quadrature over [0, s0] misses the mass near 0
    # for a large s0)
    return float(whole - power_sum_tail(k2, k1, nu2, nu1, s0))


def implicit_bounds(
    gains: SFSMCGains,
    n: int,
    *,
    inertia_scale: float,
    cap: tuple[float, ...] | None,
    ranges: Sequence[float],
    dt: float,
    s_initial: Sequence[float] | None = None,
    deltas: Sequence[float] | None = None,
) -> ImplicitBounds:
    """T_max of the implicit law as shipped (:class:`ImplicitBounds`).

    Args:
        gains: Every gain set; K1, K2 in [N m] for the paper's form, [rad/s^2] for the
            inertia-shaped one.
        n: Joints.
        inertia_scale: m0 for the paper's form (the law's accelerations are its torques over
            m0), 1 for the inertia-shaped form.
        cap: P_i [rad/s] per joint (inf where none), or None without the cap.
        ranges: E_i, the largest |e_i(0)| per joint [rad]: the full joint range for a bounded
            joint (a start and a reference both within limits wider than a turn are up to the
            whole range apart), pi for a continuous one (the law wraps its error), or one
            run's own |e_i(0)|.
        dt: Sampling period [s].
        s_initial: |S_i(0)| per joint [rad/s] the reaching starts from (the largest the
            velocity limits allow, or one run's own); None: :data:`SAMPLES_FROM` for the sampled
            bound and the flow's supremum over every start for T_r.
        deltas: Each joint's ball radius [rad or m] (a prismatic joint's scales with its
            stroke); None: the gains' delta for every joint.
    """
    gains.check_joints(n)
    k1 = gains.vector("k1", n) / inertia_scale
    k2 = gains.vector("k2", n) / inertia_scale
    start = np.full(n, math.inf) if s_initial is None else np.asarray(s_initial, dtype=float)
    reach = [
        reaching_time_from(a, b, gains.nu1, gains.nu2, s0)
        for a, b, s0 in zip(k1, k2, start, strict=True)
    ]
    t_r = float(max(reach))
    worst = int(np.argmax(reach))
    # int_0^inf s ds / (k1 s^nu1 + k2 s^nu2): the same closed form, exponents less one
    i_s = (
        float(worst_case_time(k2[worst], k1[worst], gains.nu2 - 1.0, gains.nu1 - 1.0))
        if gains.nu1 > 2.0
        else math.inf
    )
    samples = 0
    for j in range(n):  # the worst joint in samples, from its own |S(0)|
        s0 = SAMPLES_FROM if not math.isfinite(start[j]) else start[j]
        f0 = float(k1[j] * s0**gains.nu1 + k2[j] * s0**gains.nu2)
        log_term = math.ceil(math.log(f0 * dt / SAMPLES_BAND)) if f0 * dt > SAMPLES_BAND else 0
        samples = max(samples, math.ceil(reach[j] / dt) + 1 + log_term)
    t_r_sampled = samples * dt
    c1, c2 = gains.vector("c1", n), gains.vector("c2", n)
    sliding = [
        capped_sliding_time(
            c1[i],
            c2[i],
            gains.alpha,
            gains.beta,
            gains.delta if deltas is None else deltas[i],
            math.inf if cap is None else cap[i],
            ranges[i],
            t_r_sampled,
            i_s,
        )
        for i in range(n)
    ]
    t_s = float(max(sliding))
    return ImplicitBounds(
        T_r=t_r,
        T_s=t_s,
        T_max=t_r_sampled + t_s,
        I_S=i_s,
        reaching_samples=samples,
        capped=cap is not None,
        T_r_sampled=t_r_sampled,
        e_initial=tuple(float(x) for x in ranges),
        s_initial=tuple(float(x) for x in start),
    )
