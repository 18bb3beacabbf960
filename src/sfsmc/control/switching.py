"""Element-wise functions of the SFSMC sliding surface and control law.

Equation numbers are those of Zhang, Wang, Hou and Li, *Fixed-Time Sliding Mode Control for
Uncertain Robot Manipulators*. Every function takes a scalar or an array of any shape and works
element-wise, so the paper's vector forms come for free: :func:`sig` on a vector is ``Sig``
(eq. 6), :func:`f` on a vector is ``F`` (eq. 34) and :func:`h` on a vector is the diagonal of
``B`` (eq. 35). Diagonal matrices (``D^r``, ``B``) are returned as their diagonal, because the
controller only ever multiplies them into a vector, which is an element-wise product.

The functions are called once per control step on vectors of 2-7 entries, so they avoid Python
loops; branches use ``np.where`` with the untaken branch fed a harmless value, so that no
overflow, ``0 ** negative`` or ``inf * 0`` warning is ever emitted.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import GainError

__all__ = [
    "D_diag",
    "SwitchingConstants",
    "f",
    "f_and_h",
    "h",
    "psi",
    "sig",
    "switching_constants",
    "unit_direction",
]

#: A float64 array, or a NumPy float64 scalar when the input was a scalar.
FloatArray = NDArray[np.float64] | np.float64

_INV_E = math.exp(-1.0)


def sig(x: ArrayLike, r: ArrayLike) -> FloatArray:
    """Signed power ``sig^r(x) = |x|^r sign(x)`` (eq. 8), element-wise.

    Applied to a vector this is ``Sig^r`` (eq. 6). For any ``r >= 0`` the result is exactly 0 at
    ``x = 0`` and finite everywhere (``r = 0`` gives ``sign(x)``, ``r = 1`` gives ``x``).

    Raises:
        GainError: if ``r < 0`` (``sig^r`` would be infinite at 0).
    """
    if not np.all(np.asarray(r) >= 0):  # r may be one power per element (Sig^Gamma, eq 75)
        raise GainError(f"r = {r} breaks r >= 0 (sig^r of eq. 8 is infinite at 0 otherwise)")
    x = np.asarray(x, dtype=float)
    # |0|^r = 0 for r > 0 and 1 for r = 0; either way sign(0) = 0 makes the product 0.
    return (np.abs(x) ** r * np.sign(x))[()]


def D_diag(x: ArrayLike, r: float) -> FloatArray:
    """Diagonal of ``D^r(x) = diag(|x_i|^r)`` (eq. 7), returned as a vector of ``|x_i|^r``.

    The controller uses ``D^(beta-1)(e) e_dot``; multiply this vector element-wise by ``e_dot``
    rather than building the matrix. The paper only needs ``r = beta - 1 > 0``; ``r = 0`` gives
    ones (``0^0 = 1``). ``r < 0`` is refused because ``|0|^r`` is infinite.

    Raises:
        GainError: if ``r < 0``.
    """
    if not r >= 0:
        raise GainError(f"r = {r} breaks r >= 0 (D^r of eq. 7 is infinite at 0 otherwise)")
    return (np.abs(np.asarray(x, dtype=float)) ** r)[()]


@dataclass(frozen=True, slots=True)
class SwitchingConstants:
    """Parameters and derived constants of the switching function ``f`` (eqs. 30-33).

    Attributes:
        delta: half-width of the inner region ``|x| < delta``, ``0 < delta < 1/e``.
        alpha: outer power, ``f(x) = sig^alpha(x)`` for ``|x| >= delta``, ``0 < alpha < 1``.
        r: inner power, ``r > 1``.
        K_a, K_b: inner coefficients that make ``f`` and ``h = f'`` continuous at ``|x| = delta``.
        k_f, k_h: bounds ``|f(x)| <= k_f |x|`` and ``|h(x)| <= k_h`` for all ``x`` (eq. 33).
    """

    delta: float
    alpha: float
    r: float
    K_a: float
    K_b: float
    k_f: float
    k_h: float


def _is_paper_case(delta: float, alpha: float, r: float) -> bool:
    # Eqs. 31 and 33 are the closed forms for alpha = 1 - delta and r = alpha + 1 only.
    return math.isclose(alpha, 1.0 - delta, rel_tol=1e-12) and math.isclose(
        r, alpha + 1.0, rel_tol=1e-12
    )


def _solve_K(delta: float, alpha: float, r: float) -> tuple[float, float]:
    # Continuity at x = delta of f (first row) and of h = f' (second row), eqs. 30 and 32.
    # The determinant is delta^(r+delta) (delta ln delta + 1 - r) < 0 for r > 1, so the
    # system is never singular.
    ln_d = math.log(delta)
    a = np.array(
        [
            [delta**r, delta ** (delta + 1.0)],
            [r * delta ** (r - 1.0), (delta * ln_d + 1.0) * delta**delta],
        ]
    )
    b = np.array([delta**alpha, alpha * delta ** (alpha - 1.0)])
    K_a, K_b = np.linalg.solve(a, b)
    return float(K_a), float(K_b)


def _sup_inner(g: Callable[[NDArray[np.float64]], NDArray[np.float64]], delta: float) -> float:
    """Maximum of ``g`` over ``[0, delta]`` (the ``x >= 0`` half of an even function)."""
    from scipy.optimize import minimize_scalar  # only needed when building constants

    # With K_a > 0 the maximum of |f|/|x| and |h| sits very close to 0 (the x^(r-1) term has
    # an infinite slope there), so the grid is geometric, plus 0 itself; then a local search.
    xs = np.concatenate(([0.0], np.geomspace(1e-12 * delta, delta, 4001)))
    gs = g(xs)
    i = int(np.argmax(gs))
    best = float(gs[i])
    if 0 < i < xs.size - 1:
        res = minimize_scalar(
            lambda t: -float(g(np.array([t]))[0]),
            bounds=(xs[i - 1], xs[i + 1]),
            method="bounded",
            options={"xatol": 1e-15},
        )
        best = max(best, -float(res.fun))
    return best


def switching_constants(
    delta: float,
    alpha: float | None = None,
    r: float | None = None,
    *,
    bounds: Literal["paper", "tight"] = "paper",
) -> SwitchingConstants:
    """Constants of the switching function ``f`` of eq. 30 and of their bounds (eqs. 31, 33).

    Args:
        delta: ``0 < delta < 1/e`` (eq. 30).
        alpha: defaults to ``1 - delta`` (eq. 30); any ``0 < alpha < 1`` is accepted.
        r: defaults to ``alpha + 1`` (eq. 30); any ``r > 1`` is accepted.
        bounds: ``"paper"`` takes ``k_f``, ``k_h`` from eq. 33 when it applies;
            ``"tight"`` always computes the least bounds numerically.

    ``K_a``, ``K_b`` come from eq. 31 when ``alpha = 1 - delta`` and ``r = alpha + 1`` (the
    paper's case). Otherwise, a departure from the paper, they solve the two continuity
    conditions at ``|x| = delta``::

        K_a delta^r       + K_b delta^(delta+1)                 = delta^alpha
        K_a r delta^(r-1) + K_b (delta ln delta + 1) delta^delta = alpha delta^(alpha-1)

    of which eq. 31 is the solution in the paper's case.

    Eq. 33 gives valid but loose bounds (``k_f = K_a + K_b``; for ``delta = 0.3`` both are
    10-45 % above the least bounds, which lie close to ``K_b``, attained near ``x = 0``).
    Outside the paper's case, or with ``bounds="tight"``, ``k_f`` and ``k_h`` are the maxima of
    ``|f(x)|/|x|`` and ``|h(x)|`` found numerically on ``|x| < delta``; on ``|x| >= delta`` both
    decrease, so that branch contributes its value at ``delta``, which the inner search includes.

    Raises:
        GainError: if a parameter breaks its rule; the message names it.
    """
    delta = float(delta)
    if not 0.0 < delta < _INV_E:
        raise GainError(f"delta = {delta} breaks 0 < delta < 1/e (eq. 30)")
    alpha = 1.0 - delta if alpha is None else float(alpha)
    if not 0.0 < alpha < 1.0:
        raise GainError(f"alpha = {alpha} breaks 0 < alpha < 1 (eq. 30)")
    r = alpha + 1.0 if r is None else float(r)
    if not r > 1.0:
        raise GainError(f"r = {r} breaks r > 1 (eq. 30; h(0) needs r - 1 > 0)")
    if bounds not in ("paper", "tight"):
        raise GainError(f"bounds = {bounds!r} is neither 'paper' nor 'tight'")

    ln_d = math.log(delta)
    paper = _is_paper_case(delta, alpha, r)
    if paper:
        den = alpha - delta * ln_d
        K_a = (-1.0 - ln_d) / den  # eq. 31
        K_b = delta ** (2.0 * alpha - 2.0) / den
    else:
        K_a, K_b = _solve_K(delta, alpha, r)

    if paper and bounds == "paper":
        den = alpha - delta * ln_d
        k_f = (delta ** (2.0 * alpha - 2.0) - 1.0 - ln_d) / den  # eq. 33
        k_h = (
            delta**alpha * (delta ** (alpha - 2.0) - r)
            - (r + delta ** (alpha - 1.0)) * delta**alpha * ln_d
        ) / den
    else:
        # On 0 <= x <= delta: |f(x)|/|x| = |K_a x^(r-1) + K_b delta^x| (the limit K_b at 0).
        k_f = _sup_inner(lambda x: np.abs(K_a * x ** (r - 1.0) + K_b * delta**x), delta)
        k_h = _sup_inner(
            lambda x: np.abs(K_a * r * x ** (r - 1.0) + K_b * (x * ln_d + 1.0) * delta**x),
            delta,
        )
    return SwitchingConstants(delta, alpha, r, K_a, K_b, k_f, k_h)


def _split(x: ArrayLike, delta: float):
    # Safe stand-ins for each branch: the inner formula sees |x| <= delta (no overflow of
    # |x|^r), the outer one sees |x| >= delta (no 0 ** (alpha - 1)).
    x = np.asarray(x, dtype=float)
    a = np.abs(x)
    return x, a < delta, np.minimum(a, delta), np.maximum(a, delta)


def f(x: ArrayLike, c: SwitchingConstants) -> FloatArray:
    """Switching function of eq. 30, element-wise; on a vector it is ``F(e)`` (eq. 34).

    ``f(x) = K_a sig^r(x) + K_b delta^|x| x`` for ``|x| < delta`` and ``sig^alpha(x)``
    otherwise. It is odd, C^1, and ``f(0) = 0``.
    """
    x, inner, a_in, a_out = _split(x, c.delta)
    # K_a sig^r(x) = K_a |x|^(r-1) x, and |x|^(r-1) is finite at 0 because r > 1;
    # copysign(a_in, x) is x clipped to [-delta, delta], so the product cannot overflow.
    f_in = (c.K_a * a_in ** (c.r - 1.0) + c.K_b * c.delta**a_in) * np.copysign(a_in, x)
    f_out = a_out**c.alpha * np.sign(x)
    return np.where(inner, f_in, f_out)[()]


def h(x: ArrayLike, c: SwitchingConstants) -> FloatArray:
    """Derivative ``h = f'`` of eq. 32, element-wise; on a vector it is the diagonal of ``B(e)``
    (eq. 35), to be multiplied element-wise by ``e_dot``.

    ``h(x) = K_a r |x|^(r-1) + K_b (|x| ln delta + 1) delta^|x|`` for ``|x| < delta`` and
    ``alpha |x|^(alpha-1)`` otherwise. It is even and, since ``r - 1 > 0``, ``h(0) = K_b``.
    """
    _, inner, a_in, a_out = _split(x, c.delta)
    h_in = (
        c.K_a * c.r * a_in ** (c.r - 1.0) + c.K_b * (a_in * math.log(c.delta) + 1.0) * c.delta**a_in
    )
    h_out = c.alpha * a_out ** (c.alpha - 1.0)
    return np.where(inner, h_in, h_out)[()]


def f_and_h(x: np.ndarray, c: SwitchingConstants) -> tuple[np.ndarray, np.ndarray]:
    """``(f(x), h(x))`` in one pass (eqs 30, 32): the controller needs both every step."""
    x, inner, a_in, a_out = _split(x, c.delta)
    pow_in = a_in ** (c.r - 1.0)
    exp_in = c.delta**a_in
    pow_out = a_out ** (c.alpha - 1.0)
    f_in = (c.K_a * pow_in + c.K_b * exp_in) * np.copysign(a_in, x)
    h_in = c.K_a * c.r * pow_in + c.K_b * (a_in * math.log(c.delta) + 1.0) * exp_in
    return (
        np.where(inner, f_in, pow_out * a_out * np.sign(x)),
        np.where(inner, h_in, c.alpha * pow_out),
    )


def psi(rho_w: ArrayLike, s: ArrayLike) -> FloatArray:
    """Smooth switching ``psi = (exp(rho_w s) - 1) / (exp(rho_w s) + 1)`` (eq. 67), element-wise.

    Evaluated as the identical ``tanh(rho_w s / 2)``, which never overflows and tends to +-1 for
    large ``|s|``. Used in place of ``b(S)`` in eq. 66; unlike ``b`` it is element-wise, not a
    direction.

    Raises:
        GainError: if ``rho_w <= 0`` (eq. 67 asks for a positive constant).
    """
    rho_w = np.asarray(rho_w, dtype=float)
    if not np.all(rho_w > 0):
        raise GainError(f"rho_w = {rho_w} breaks rho_w > 0 (eq. 67)")
    return np.tanh(0.5 * rho_w * np.asarray(s, dtype=float))[()]


def unit_direction(s: ArrayLike) -> NDArray[np.float64]:
    """Direction ``b(S) = S / ||S||`` of eq. 43 (Euclidean norm), and 0 when ``S = 0``.

    ``s`` is one vector (n,) or a stack of them (..., n): the direction is taken along the last
    axis, row by row. Each vector is scaled by its largest entry before the norm is taken, so
    huge or subnormal entries neither overflow nor underflow to a zero norm; a vector with a
    non-finite entry has no direction and gives NaN (so the caller's checks catch it).

    Raises:
        ValueError: if ``s`` is a scalar.
    """
    s = np.asarray(s, dtype=float)
    if s.ndim == 0:
        raise ValueError("unit_direction needs a vector (n,) or a stack of vectors (..., n)")
    scale = np.max(np.abs(s), axis=-1, keepdims=True, initial=0.0)
    finite = np.isfinite(scale)
    safe = np.where((scale > 0) & finite, scale, 1.0)
    t = np.where(finite, s, 0.0) / safe
    norm = np.sqrt(np.sum(t * t, axis=-1, keepdims=True))
    out = t / np.where(norm > 0, norm, 1.0)
    out = np.where(scale == 0, 0.0, out)  # eq. 43
    return np.where(finite, out, np.nan)
