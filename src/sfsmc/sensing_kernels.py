"""Compiled arithmetic of the sensing chain: one measurement sample and one differentiator step.

As :mod:`sfsmc.kernels` does for the control law and the integrator, these numba kernels
(``cache=True``) do the element-wise work of a sample in one call instead of a dozen numpy
dispatches on 7-element arrays. They take flat float64 arrays (one run, or a batch row after
row) and write to arrays owned by the caller. The formulas are those of :mod:`sfsmc.sensing`
and :mod:`sfsmc.differentiator`, whose tests check them (bit for bit where numpy computes the
same expression: the quantized position, the backward difference, the filter).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Velocity modes of :func:`measure_sample`.
POSITION_ONLY, DIFFERENCE, FILTERED = 0, 1, 2


@njit(cache=True)
def measure_sample(
    q_true: np.ndarray,
    noise: np.ndarray,
    settings: np.ndarray,
    mode: int,
    state: np.ndarray,
    q_out: np.ndarray,
    v_out: np.ndarray,
) -> None:
    """q_out = rint((q + std w) / r) r; then, by ``mode``, the velocity estimate in v_out.

    settings = (std, r, alpha, dt); state (2, N) = (previous q_meas, filter output), updated
    in place. ``POSITION_ONLY``: v_out and state untouched. ``DIFFERENCE``: v_out = (q_out -
    previous) / dt. ``FILTERED``: that difference d through filtered += alpha (d - filtered),
    v_out = filtered. std = 0 or r = 0 skip the noise (``noise`` is then not read) or the
    rounding.
    """
    std, resolution, alpha, dt = settings[0], settings[1], settings[2], settings[3]
    for i in range(q_true.shape[0]):
        x = q_true[i]
        if std > 0.0:
            x = x + std * noise[i]
        if resolution > 0.0:
            x = np.rint(x / resolution) * resolution
        q_out[i] = x
        if mode != POSITION_ONLY:
            difference = (x - state[0, i]) / dt
            state[0, i] = x
            if mode == FILTERED:
                state[1, i] = state[1, i] + alpha * (difference - state[1, i])
                v_out[i] = state[1, i]
            else:
                v_out[i] = difference


@njit(cache=True, inline="always")
def _root(c: float, gains: np.ndarray, k: int) -> float:
    """The positive root y of y^(k+1) + g_0 y^k + ... + g_(k-1) y = c > 0 (k >= 1).

    The polynomial is increasing and convex on y >= 0 (positive coefficients), so Newton's
    method started above the root, at min(c^(1/(k+1)), c / g_(k-1)) (each term alone reaches
    c), decreases monotonically to it; it stops when a step falls below 1e-15 y.
    """
    y = min(c ** (1.0 / (k + 1)), c / gains[k - 1])
    for _ in range(200):
        p, dp = 1.0, 0.0  # Horner: p = y^k + g_0 y^(k-1) + ... + g_(k-1), R = p y
        for i in range(k):
            dp = dp * y + p
            p = p * y + gains[i]
        step = (p * y - c) / (p + y * dp)
        y -= step
        if step <= 1e-15 * y:
            break
    return y


@njit(cache=True)
def differentiator_step(
    f: np.ndarray,
    state: np.ndarray,
    per_element: np.ndarray,
    coefficients: np.ndarray,
    h: float,
    matrices: np.ndarray,
    estimates: np.ndarray,
) -> None:
    """One implicit Euler step of every element (module docstring of sfsmc.differentiator).

    Arguments packed so that the call stays cheap (numba's dispatch cost grows with them):
    f: measurements (N,); state (k+3, N), updated in place: the implicit states z_0..z_k, then
    the prediction sum_j h^j z_j of the next step, then excess = |b| / (L h^(k+1)) - lt_k of
    this one (<= 0 on the sliding set); per_element (2, N): L and 1 / (L h^(k+1));
    coefficients (2k+1,): lt_0..lt_k, then lt_i h^(k+1-i) for i < k; matrices (2, k+1, k+1):
    psi = (I - h N)^-1 and W psi (the estimates of the new state from u = z - injection);
    estimates (k+1, N): written.
    """
    k = (coefficients.shape[0] - 1) // 2
    gains = coefficients[: k + 1]
    lt_k = gains[k]
    u = np.empty(k + 1)
    for e in range(f.shape[0]):
        b = f[e] - state[k + 1, e]
        beta = abs(b) * per_element[1, e]
        c = beta - lt_k
        y = _root(c, gains, k) if c > 0.0 else 0.0
        sign_l = math.copysign(per_element[0, e], b)
        power = 1.0
        for i in range(k - 1, -1, -1):  # u = z + sign(b) L h^(k+1-i) lt_i y^(k-i)
            power *= y
            u[i] = state[i, e] + sign_l * (coefficients[k + 1 + i] * power)
        u[k] = state[k, e] + sign_l * (h * min(beta, lt_k))
        total, h_r = 0.0, 1.0
        for r in range(k + 1):  # z+ = psi u, estimates = W psi u, next prediction sum h^r z_r+
            s, w = 0.0, 0.0
            for j in range(r, k + 1):
                s += matrices[0, r, j] * u[j]
                w += matrices[1, r, j] * u[j]
            state[r, e] = s
            estimates[r, e] = w
            total += h_r * s
            h_r *= h
        state[k + 1, e] = total
        state[k + 2, e] = c
