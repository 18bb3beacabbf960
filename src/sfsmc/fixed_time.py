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
from dataclasses import asdict, dataclass

from scipy import integrate, special

from .gains import SFSMCGains

#: One line on what T_max means, printed wherever T_max is shown (readings item 6).
T_MAX_MEANING = (
    "T_max bounds the time to reach |e_i| <= delta assuming ideal sliding (S = 0 once reached); "
    "inside that ball convergence is only asymptotic, and with tanh switching S only reaches a "
    "neighbourhood of 0."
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
    return special.gamma(m_p) * special.gamma(m_q) / (q - p) * a ** (-m_q) * b ** (-m_p)


def sliding_time_paper(c1: float, c2: float, alpha: float, beta: float) -> float:
    """Sliding time T_s of eq 48 as printed [s] (c1, c2: smallest diagonal entries)."""
    return 2.0 / (c1 * (1 - alpha)) + 2.0 / (c2 * (beta - 1))


def sliding_time_lemma1(c1: float, c2: float, alpha: float, beta: float) -> float:
    """Lemma 1 applied directly to eq 59: half of eq 48 (readings item 5) [s]."""
    return 1.0 / (c1 * (1 - alpha)) + 1.0 / (c2 * (beta - 1))


def sliding_time_tight(c1: float, c2: float, alpha: float, beta: float, delta: float) -> float:
    """Exact worst-case time for eq 59 to bring |e| from anywhere down to delta [s]."""
    value, _ = integrate.quad(lambda e: 1.0 / (c1 * e**alpha + c2 * e**beta), delta, math.inf)
    return float(value)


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
