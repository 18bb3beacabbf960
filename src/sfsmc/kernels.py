"""Compiled arithmetic of the closed loop: the SFSMC law's element-wise terms and the RK4 step.

A control step makes a few Pinocchio calls (ABA per RK4 stage, RNEA, the Coriolis matrix) on
vectors of 2-7 entries; around them, numpy would spend more time dispatching its ~100 small
operations than Pinocchio spends on the dynamics. These kernels, compiled once by numba
(``cache=True``: the machine code is kept beside the module), do each stretch of arithmetic
between two Pinocchio calls in one call. They take flat float64 arrays of ``rows * n`` entries
(one state, or a batch of states row after row) and per-joint parameters of length n, so one
run and a batch call the same code; results go to ``out`` arrays owned by the caller.

The formulas are the paper's: f and h of eqs 30 and 32 (the inner branch for |x| < delta),
the surface of eq 36 and the e-part of its derivative (eq 37 with the factor beta, readings
item 3), the reaching law of eq 41, the robust gain of eq 44 and the switching of eqs 42-43 or
66-67 (tanh, readings item 7). ``tests/test_kernels.py`` checks every kernel against the numpy
functions of :mod:`sfsmc.switching` and against :func:`sfsmc.loop.rk4_step`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Switching codes of :func:`sfsmc_torque`.
UNIT, TANH = 0, 1


@njit(cache=True, inline="always")
def _sig(x: float, r: float) -> float:
    """sig^r(x) = |x|^r sign(x) (eq 8)."""
    if x > 0.0:
        return x**r
    if x < 0.0:
        return -((-x) ** r)
    return 0.0


@njit(cache=True)
def surface(
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    v_d: np.ndarray,
    c1: np.ndarray,
    c2: np.ndarray,
    switching: np.ndarray,
    beta: float,
    beta_factor: float,
    S: np.ndarray,
    rate: np.ndarray,
) -> None:
    """S of eq 36 and (C1 B(e) + beta C2 D^(beta-1)(e)) e_dot of eq 37, element-wise.

    e = q - q_d and e_dot = v - v_d (eq 9), with q_d, v_d of length n for every row;
    ``switching`` = (K_a, K_b, delta, alpha, r) of eqs 30-31 (:class:`SwitchingConstants`).
    """
    n = c1.shape[0]
    K_a, K_b, delta, alpha, r = switching[0], switching[1], switching[2], switching[3], switching[4]
    log_delta = math.log(delta)
    for i in range(q.shape[0]):
        j = i % n
        x = q[i] - q_d[j]
        x_dot = v[i] - v_d[j]
        a = abs(x)
        if a < delta:  # eq 30, inner branch, and its derivative h of eq 32
            power = a ** (r - 1.0)
            exp = delta**a
            f = (K_a * power + K_b * exp) * x
            h = K_a * r * power + K_b * (a * log_delta + 1.0) * exp
        else:
            power = a ** (alpha - 1.0)
            f = power * x
            h = alpha * power
        d_beta = a ** (beta - 1.0)
        S[i] = x_dot + c1[j] * f + c2[j] * d_beta * x
        rate[i] = (c1[j] * h + beta_factor * c2[j] * d_beta) * x_dot


@njit(cache=True)
def sfsmc_torque(
    S: np.ndarray,
    eta: np.ndarray,
    v: np.ndarray,
    k1: np.ndarray,
    k2: np.ndarray,
    rho_w: np.ndarray,
    nu1: float,
    nu2: float,
    a0: float,
    a1: float,
    sigma: float,
    switching: int,
    tau: np.ndarray,
) -> None:
    """tau = -eta + tau0 + tau1 of eq 40, one row (state) at a time.

    tau0 = -K1 Sig^nu1(S) - K2 Sig^nu2(S) (eq 41); w = (a0 + a1 ||v||^2 + sigma ||tau0 -
    eta||) / (1 - sigma) (eq 44); tau1 = -b(S) w (eqs 42-43, ``switching = UNIT``) or
    -tanh(rho_w S / 2) w (eqs 66-67, ``TANH``).
    """
    n = k1.shape[0]
    for row in range(S.shape[0] // n):
        base = row * n
        speed2, gap2, scale = 0.0, 0.0, 0.0
        for j in range(n):
            i = base + j
            s = S[i]
            tau0 = -k1[j] * _sig(s, nu1) - k2[j] * _sig(s, nu2)
            tau[i] = tau0 - eta[i]  # -eta + tau0, tau1 added below
            speed2 += v[i] * v[i]
            gap2 += (tau0 - eta[i]) ** 2
            scale = max(scale, abs(s))
        w = (a0 + a1 * speed2 + sigma * math.sqrt(gap2)) / (1.0 - sigma)
        if switching == TANH:
            for j in range(n):
                tau[base + j] -= math.tanh(0.5 * rho_w[j] * S[base + j]) * w
        elif scale > 0.0 and math.isfinite(scale):  # b(S) = S / ||S||, scaled against overflow
            norm2 = 0.0
            for j in range(n):
                norm2 += (S[base + j] / scale) ** 2
            norm = math.sqrt(norm2)
            for j in range(n):
                tau[base + j] -= (S[base + j] / scale) / norm * w
        elif not math.isfinite(scale):
            for j in range(n):
                tau[base + j] = math.nan


@njit(cache=True)
def rk4_stage(
    q: np.ndarray, v: np.ndarray, kq: np.ndarray, kv: np.ndarray, c: float, q_out, v_out
) -> None:
    """The state of an RK4 stage: q + c kq, v + c kv."""
    for i in range(q.shape[0]):
        q_out[i] = q[i] + c * kq[i]
        v_out[i] = v[i] + c * kv[i]


@njit(cache=True)
def rk4_combine(
    q: np.ndarray,
    v: np.ndarray,
    v2: np.ndarray,
    v3: np.ndarray,
    v4: np.ndarray,
    a1: np.ndarray,
    a2: np.ndarray,
    a3: np.ndarray,
    a4: np.ndarray,
    h: float,
) -> None:
    """The RK4 update in place: q += h/6 (v + 2 v2 + 2 v3 + v4), v += h/6 (a1 + 2 a2 + ...)."""
    sixth = h / 6.0
    for i in range(q.shape[0]):
        q[i] += sixth * (v[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
        v[i] += sixth * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])


@njit(cache=True)
def diverged_rows(
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    error_limit: np.ndarray,
    speed_limit: float,
    out: np.ndarray,
) -> bool:
    """Flag each row whose q or v is not finite, |v_i| > speed_limit or |q_i - q_d,i| >
    error_limit_i; any flagged? (q_d, error_limit: length n, for every row.)"""
    n = q_d.shape[0]
    found = False
    for row in range(q.shape[0] // n):
        bad = False
        for j in range(n):
            i = row * n + j
            if (
                not (math.isfinite(q[i]) and math.isfinite(v[i]))
                or abs(v[i]) > speed_limit
                or abs(q[i] - q_d[j]) > error_limit[j]
            ):
                bad = True
        out[row] = bad
        found = found or bad
    return found
