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
    std: float,
    resolution: float,
    mode: int,
    previous: np.ndarray,
    filtered: np.ndarray,
    alpha: float,
    dt: float,
    q_out: np.ndarray,
    v_out: np.ndarray,
) -> None:
    """q_out = rint((q + std w) / r) r; then, by ``mode``, the velocity estimate in v_out.

    ``POSITION_ONLY``: v_out untouched. ``DIFFERENCE``: v_out = (q_out - previous) / dt.
    ``FILTERED``: that difference d through filtered += alpha (d - filtered), v_out = filtered.
    Both update ``previous`` to q_out (and ``filtered``) in place. std = 0 or r = 0 skip the
    noise or the rounding (``noise`` is then not read).
    """
    for i in range(q_true.shape[0]):
        x = q_true[i]
        if std > 0.0:
            x = x + std * noise[i]
        if resolution > 0.0:
            x = np.rint(x / resolution) * resolution
        q_out[i] = x
        if mode != POSITION_ONLY:
            difference = (x - previous[i]) / dt
            previous[i] = x
            if mode == FILTERED:
                filtered[i] = filtered[i] + alpha * (difference - filtered[i])
                v_out[i] = filtered[i]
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
    z: np.ndarray,
    predicted: np.ndarray,
    lipschitz: np.ndarray,
    scale: np.ndarray,
    gains: np.ndarray,
    row_gains: np.ndarray,
    h: float,
    psi: np.ndarray,
    output: np.ndarray,
    estimates: np.ndarray,
    excess: np.ndarray,
) -> None:
    """One implicit Euler step of every element (module docstring of sfsmc.differentiator).

    f: measurements (N,); z: implicit states (k+1, N), updated in place; predicted: sum_j h^j
    z_j (N,), updated to the next step's; lipschitz: L (N,); scale: 1 / (L h^(k+1)) (N,);
    gains: lt_0..lt_k; row_gains: lt_i h^(k+1-i), i < k; psi: (I - h N)^-1; output: W psi
    (estimates of the new state from u = z - injection); estimates (k+1, N) and excess (N,):
    written (excess = |b| / (L h^(k+1)) - lt_k, <= 0 on the sliding set).
    """
    k = gains.shape[0] - 1
    lt_k = gains[k]
    u = np.empty(k + 1)
    for e in range(f.shape[0]):
        b = f[e] - predicted[e]
        beta = abs(b) * scale[e]
        c = beta - lt_k
        y = _root(c, gains, k) if c > 0.0 else 0.0
        sign_l = math.copysign(lipschitz[e], b)
        power = 1.0
        for i in range(k - 1, -1, -1):  # u = z + sign(b) L h^(k+1-i) lt_i y^(k-i)
            power *= y
            u[i] = z[i, e] + sign_l * (row_gains[i] * power)
        u[k] = z[k, e] + sign_l * (h * min(beta, lt_k))
        total, h_r = 0.0, 1.0
        for r in range(k + 1):  # z+ = psi u, estimates = W psi u, next prediction sum h^r z_r+
            s, w = 0.0, 0.0
            for j in range(r, k + 1):
                s += psi[r, j] * u[j]
                w += output[r, j] * u[j]
            z[r, e] = s
            estimates[r, e] = w
            total += h_r * s
            h_r *= h
        predicted[e] = total
        excess[e] = c
