"""Levant's arbitrary-order robust exact differentiator, implicitly discretized.

The differentiator of order k (Levant, "Higher-order sliding modes, differentiation and
output-feedback control", Int. J. Control 76(9-10), 2003) estimates f, f', ..., f^(k) of a
signal f whose (k+1)-th derivative is bounded, |f^(k+1)| <= L: L bounds the derivative one
above the highest one estimated (k = 1, the super-twisting differentiator, needs a bound on
f''; k = 2 needs a bound on f'''). In its non-recursive form (Levant 2005) it reads

    z_i' = z_(i+1) - lt_i L^((i+1)/(k+1)) |z_0 - f|^((k-i)/(k+1)) sign(z_0 - f),  i = 0..k,

with z_(k+1) = 0 and gains lt_i obtained from Levant's recursive gains lambda_j (lt_0 =
lambda_k, lt_i = lambda_(k-i) lt_(i-1)^((k-i)/(k-i+1))). The recursive gains are Levant 2003's
(lambda_0..lambda_5 = 1.1, 1.5, 3, 5, 8, 12, his fifth-order example); others can be passed.

Discretization (why not explicit Euler)
--------------------------------------
Explicit Euler chatters: each step moves z_k by lt_k L h, so with the large L a robot's
sampled motion needs (see :func:`lipschitz_constant`) the estimates jump by far more than the
signal changes. We use the implicit Euler discretization of the non-recursive form
(Carvajal-Rubio, Loukianov, Sanchez-Torres, Defoort, "Implicit and explicit discrete-time
realizations of homogeneous differentiators", IJRNC 2021; Mojallizadeh, Brogliato, Acary,
"Discrete-time differentiators: design and comparative analysis", 2021, whose toolbox
implements it), with the sign taken set-valued at 0 (Acary, Brogliato, Polyakov). One step
from sample m-1 to sample m (step h, measurement f_m) is

    z_i+ = z_i + h z_(i+1)+ - h lt_i L^((i+1)/(k+1)) |s|^((k-i)/(k+1)) v,    s = z_0+ - f_m,

with v in Sign(s). Unrolled, s solves one scalar equation: with b = f_m - sum_j h^j z_j and
y = |s|^(1/(k+1)) / (L^(1/(k+1)) h), either |b| <= lt_k L h^(k+1) and s = 0 (the sliding
set: v = -b / (lt_k L h^(k+1))), or y > 0 is the unique positive root of

    y^(k+1) + lt_0 y^k + ... + lt_(k-1) y = |b| / (L h^(k+1)) - lt_k,

a polynomial with positive coefficients, so increasing: no step-size restriction, no
chattering, for any L and h. Newton's method from above finds the root to 1e-15 (the
polynomial is convex, so it converges monotonically); the step is one compiled kernel,
:func:`differentiator_step`.

Output map. On the sliding set the implicit states are backward differences, z_j = nabla^j f / h^j,
so using z_j as the estimates would bias them by O(h) (unboundedly, as f^(j+1) grows). As Seeber
("Proper implicit discretization of arbitrary-order robust exact differentiators", 2024) proposes,
the outputs are linear combinations of the states: here the derivatives at the current sample of the
Newton backward polynomial through the last k+1 samples, x_i = sum_(j>=i) (i!/j!) c(j, i) h^(j-i)
z_j with c the unsigned Stirling numbers of the first kind. Noise-free and once sliding, the
differentiator is then exactly the k-th order backward-difference formula: exact on polynomials of
degree k, error O(L h^(k+1-i)) on derivative i otherwise, and it never leaves the sliding set again
when |f^(k+1)| <= L (the residual b is then nabla^(k+1) f_m, |b| <= L h^(k+1) < lt_k L h^(k+1)).
With bounded noise eps above L h^(k+1), the nonlinear injection acts and the error of derivative i
scales as L^(i/(k+1)) eps^((k+1-i)/(k+1)) (Levant's accuracy;
tests/simulation/test_differentiator.py fits both exponents). This reconstruction of the proper
output map is ours (the paper's text was not available to us); its exactness and scaling are what
the tests check.

The gain L
----------
:func:`lipschitz_constant` turns a bound on |q_ddot| into the L an order-k differentiator needs
for a signal sampled every h. ``"auto"`` takes the accelerations the run needs
(:func:`sfsmc.cases.plan.needed_acceleration`: the reference's and the reaching law's), not the
worst case of effort over inertia, which sets L 2e6 to 2.4e7 on UR5 and Panda and passes the
encoder's noise through as the largest velocity error of the estimators (readings item 35).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from ..exceptions import BoundsError, ScenarioError
from ..specs import fmt

if TYPE_CHECKING:
    pass

__all__ = [
    "LEVANT_2003_LAMBDAS",
    "Differentiator",
    "lipschitz_constant",
    "nonrecursive_gains",
    "output_map",
]

#: Levant's recursive gains lambda_0..lambda_5 (2003, the fifth-order example: lambda_5 = 12,
#: lambda_4 = 8, lambda_3 = 5, lambda_2 = 3, lambda_1 = 1.5, lambda_0 = 1.1), valid up to
#: order 5. The order-k differentiator uses lambda_k, ..., lambda_0.
LEVANT_2003_LAMBDAS = (1.1, 1.5, 3.0, 5.0, 8.0, 12.0)


# --- gains and matrices ------------------------------------------------------------------------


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
    f: np.ndarray, state: np.ndarray, constants: np.ndarray, estimates: np.ndarray
) -> None:
    """One implicit Euler step of every element (module docstring of
    sfsmc.simulation.differentiator).

    Arguments packed so that the call stays cheap (numba's dispatch cost grows with them, by
    about 0.15 us an array): f: measurements (N,); state (k+3, N), updated in place: the
    implicit states z_0..z_k, then the prediction sum_j h^j z_j of the next step, then excess
    = |b| / (L h^(k+1)) - lt_k of this one (<= 0 on the sliding set); constants (made by
    ``Differentiator._set_step``): one flat array of what a step h keeps, per element (2, N) L
    and 1 / (L h^(k+1)), the coefficients (2k+1,) lt_0..lt_k then lt_i h^(k+1-i) for i < k, h,
    and the matrices (2, k+1, k+1) psi = (I - h N)^-1 and W psi (the estimates of the new
    state from u = z - injection); estimates (k+1, N): written.
    """
    k = state.shape[0] - 3
    size = f.shape[0]
    per_element = constants[: 2 * size].reshape((2, size))
    coefficients = constants[2 * size : 2 * size + 2 * k + 1]
    h = constants[2 * size + 2 * k + 1]
    matrices = constants[2 * size + 2 * k + 2 :].reshape((2, k + 1, k + 1))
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


def nonrecursive_gains(order: int, lambdas: Sequence[float] = LEVANT_2003_LAMBDAS) -> np.ndarray:
    """Gains lt_0..lt_k of the non-recursive form from Levant's recursive lambda_0..lambda_k.

    Substituting each recursive stage into the next (Levant 2005): lt_0 = lambda_k and
    lt_i = lambda_(k-i) lt_(i-1)^((k-i)/(k-i+1)), so lt_k = lambda_0. For k = 2 and the 2003
    gains: (3, 1.5 sqrt(3), 1.1).
    """
    k = _check_order(order, lambdas)
    gains = np.empty(k + 1)
    gains[0] = lambdas[k]
    for i in range(1, k + 1):
        gains[i] = lambdas[k - i] * gains[i - 1] ** ((k - i) / (k - i + 1))
    return gains


def output_map(order: int, h: float) -> np.ndarray:
    """W with x = W z: derivatives at the current sample from the implicit states [1/s^i].

    W_ij = (i!/j!) c(j, i) h^(j-i) for j >= i, c(j, i) the unsigned Stirling numbers of the
    first kind (the coefficients of s (s+1) ... (s+j-1)): the i-th derivative at s = 0 of the
    Newton backward polynomial sum_j binom(s+j-1, j) nabla^j f, with nabla^j f = h^j z_j.
    Upper triangular with a unit diagonal (so invertible); W -> I as h -> 0.
    """
    k = int(order)
    out = np.zeros((k + 1, k + 1))
    for j in range(k + 1):
        rising = np.array([1.0])  # coefficients of s (s+1) ... (s+j-1), increasing powers
        for m in range(j):
            rising = np.convolve(rising, [float(m), 1.0])
        for i in range(j + 1):
            out[i, j] = math.factorial(i) / math.factorial(j) * rising[i] * h ** (j - i)
    return out


def _check_order(order: object, lambdas: Sequence[float]) -> int:
    top = len(lambdas) - 1
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or not 1 <= order <= top:
        raise ScenarioError(
            f"differentiator order = {order!r} must be an integer from 1 to {top} "
            f"(the number of gains lambda given, minus one)"
        )
    if any(not (math.isfinite(v) and v > 0) for v in lambdas):
        raise ScenarioError(f"differentiator lambdas = {list(lambdas)} must be finite and > 0")
    return int(order)


# --- the differentiator ------------------------------------------------------------------------


class Differentiator:
    """Order-k robust exact differentiators, one per element of an array of shape ``shape``.

    Args:
        order: k >= 1, the number of derivatives estimated (at most ``len(lambdas) - 1``).
        lipschitz: L > 0, the bound on |f^(k+1)| [unit/s^(k+1)]; a scalar or an array that
            broadcasts to ``shape`` (one L per element, e.g. per joint).
        shape: Shape of the signal (``()`` for a scalar, ``(n,)``, ``(B, n)``, ...).
        lambdas: Levant's recursive gains lambda_0, lambda_1, ... (default 2003's).

    :meth:`update` advances every element one sample and returns the estimates, shape
    ``(k + 1, *shape)``: row i is the i-th derivative [unit/s^i]. The state starts at rest at
    0; :meth:`reset` sets it. Deterministic: the same inputs give the same outputs bit for bit.
    """

    def __init__(
        self,
        order: int,
        lipschitz: float | np.ndarray,
        shape: int | tuple[int, ...] = (),
        *,
        lambdas: Sequence[float] = LEVANT_2003_LAMBDAS,
    ) -> None:
        self.order = _check_order(order, lambdas)
        self.gains = nonrecursive_gains(self.order, lambdas)
        self.gains.setflags(write=False)
        self.shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.lipschitz = self._checked_lipschitz(lipschitz)
        self._size = int(np.prod(self.shape, dtype=int))
        self._lipschitz = self.lipschitz.reshape(self._size).copy()
        self._fresh = True
        self._h: float | None = None
        self.reset(np.zeros(self.shape))

    # -- state --------------------------------------------------------------------------------
    def reset(
        self, value: float | np.ndarray, derivatives: Sequence[float | np.ndarray] = ()
    ) -> None:
        """Set the estimates to ``value`` and its first derivatives (the rest to 0).

        ``derivatives`` holds at most k arrays (f', f'', ...), each broadcast to ``shape``.
        The state is converted to the implicit coordinates at the next :meth:`update` (the
        conversion depends on h), so a polynomial of degree <= k with these derivatives is
        differentiated exactly from the first sample on.
        """
        if len(derivatives) > self.order:
            raise ScenarioError(
                f"reset got {len(derivatives)} derivatives; the differentiator has order "
                f"{self.order}"
            )
        estimates = np.zeros((self.order + 1, self._size))
        for i, item in enumerate((value, *derivatives)):
            estimates[i] = np.broadcast_to(np.asarray(item, dtype=float), self.shape).reshape(-1)
        self._estimates = estimates
        self._fresh = True  # the implicit state is set from the estimates at the next update

    @property
    def estimates(self) -> np.ndarray:
        """The current estimates, shape ``(k + 1, *shape)`` (a copy)."""
        return self._estimates.reshape(self.order + 1, *self.shape).copy()

    @property
    def sliding(self) -> np.ndarray:
        """Elements whose last step ended on the sliding set (z_0 = f up to rounding)."""
        if self._fresh:
            return np.zeros(self.shape, dtype=bool)
        return (self._state[self.order + 2] <= 0.0).reshape(self.shape)

    def set_lipschitz(self, lipschitz: float | np.ndarray) -> None:
        """Change L from the next step on, the state kept (a variable gain, Levant and Livne,
        "Globally convergent differentiators with variable gains", IJC 91(9), 2018: the
        differentiator stays exact while |f^(k+1)(t)| <= L(t)); the implicit step takes any
        L, so a drop is one sample's change of the injection, not a transient of the state.
        """
        bound = self._checked_lipschitz(lipschitz)
        self.lipschitz = bound
        self._lipschitz = bound.reshape(self._size).copy()
        if not self._fresh:  # only the first 2N step constants depend on L
            self._constants[: 2 * self._size] = self.lipschitz_constants(self._lipschitz, self._h)

    def lipschitz_constants(self, lipschitz: np.ndarray, h: float) -> np.ndarray:
        """The part of :func:`differentiator_step`'s constants that L sets, for a step ``h``:
        L and 1 / (L h^(k+1)) of each element, (2N,) (the rest of the layout is
        :meth:`_set_step`'s)."""
        lipschitz = np.asarray(lipschitz, dtype=float).reshape(self._size)
        return np.concatenate([lipschitz, 1.0 / (lipschitz * h ** (self.order + 1))])

    def _checked_lipschitz(self, lipschitz: float | np.ndarray) -> np.ndarray:
        try:
            bound = np.broadcast_to(np.asarray(lipschitz, dtype=float), self.shape)
        except (TypeError, ValueError):
            raise ScenarioError(
                f"differentiator lipschitz = {fmt(lipschitz)} must be a number or an array that "
                f"broadcasts to shape {self.shape}"
            ) from None
        if not np.all(np.isfinite(bound) & (bound > 0)):
            raise ScenarioError(
                f"differentiator lipschitz = {fmt(lipschitz)} must be finite and > 0"
            )
        bound = np.array(bound)
        bound.setflags(write=False)
        return bound

    # -- stepping -----------------------------------------------------------------------------
    def _set_step(self, h: float) -> None:
        if isinstance(h, bool) or not isinstance(h, int | float) or not 0 < h < math.inf:
            raise ScenarioError(f"differentiator step h = {h!r} must be a finite number > 0 [s]")
        h = float(h)
        k = self.order
        if not self._fresh:  # keep the estimates across a change of h
            self._estimates = self._output @ self._state[: k + 1]
        powers = h ** np.arange(k + 1, dtype=float)
        psi = np.triu(np.outer(1.0 / powers, powers))  # (I - h N)^-1: h^(j-i), j >= i
        self._output = output_map(k, h)
        matrices = np.stack([psi, self._output @ psi])
        row_gains = self.gains[:k] * h ** (k + 1 - np.arange(k))  # lt_i h^(k+1-i)
        by_element = self.lipschitz_constants(self._lipschitz, h)
        self._constants = np.concatenate([by_element, self.gains, row_gains, [h], matrices.ravel()])
        z = np.linalg.solve(self._output, self._estimates)
        self._state = np.concatenate([z, (powers @ z)[None], np.ones((1, self._size))])
        self._h = h
        self._fresh = False

    def step_arrays(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """The implicit state (k + 3, N) and the step constants of :func:`differentiator_step`
        for a step ``h`` [s] (copies), for a caller that runs the step itself from here on
        (:meth:`sfsmc.simulation.sensing.Sensor.bind_run`)."""
        if h != self._h or self._fresh:
            self._set_step(h)
        return self._state.copy(), self._constants.copy()

    def update(self, measurement: float | np.ndarray, h: float) -> np.ndarray:
        """Advance one sample of step ``h`` [s] with the new ``measurement``; the estimates.

        Returns a new array of shape ``(k + 1, *shape)``: row i estimates the i-th derivative
        at the measurement's time.
        """
        if h != self._h or self._fresh:
            self._set_step(h)
        f = measurement if type(measurement) is np.ndarray else np.asarray(measurement, float)
        if f.shape != self.shape or f.dtype != np.float64:
            f = np.asarray(f, dtype=float)
            if f.shape != self.shape:
                raise ScenarioError(
                    f"differentiator measurement has shape {f.shape}, expected {self.shape}"
                )
        estimates = np.empty((self.order + 1, self._size))
        differentiator_step(
            f.reshape(self._size) if len(self.shape) != 1 else f,
            self._state,
            self._constants,
            estimates,
        )
        self._estimates = estimates
        if len(self.shape) == 1:
            return estimates
        return estimates.reshape(self.order + 1, *self.shape)

    def __repr__(self) -> str:
        return f"Differentiator(order={self.order}, shape={self.shape})"


# --- the gain L from the robot's model -----------------------------------------------------------


def lipschitz_constant(acceleration: float | np.ndarray, order: int, h: float) -> np.ndarray:
    """L an order-k differentiator needs for a signal with |f''| <= ``acceleration``, sampled
    every ``h`` [s]: 2^(k-1) A h^(1-k) [unit/s^(k+1)].

    Reasoning. Under a zero-order-hold torque, q_ddot jumps at every sample (the torque does),
    so no bound on q''' (needed for k >= 2) exists in continuous time; what the sampled
    differentiator sees is the (k+1)-th backward difference of the samples. A signal with
    |f^(k+1)| <= L has |nabla^(k+1) f| <= L h^(k+1); one with |f''| <= A has |nabla^2 f| <= A h^2,
    hence |nabla^(k+1) f| <= 2^(k-1) A h^2 (each further difference at most doubles it). The
    two agree for L = 2^(k-1) A h^(1-k): with it the noise-free differentiator stays on its
    sliding set (|b| <= L h^(k+1) < lt_k L h^(k+1), see the module docstring). For k = 1 this is
    L = A, the super-twisting differentiator's bound on f''.
    """
    k = int(order)
    if k < 1:
        raise ScenarioError(f"differentiator order = {order!r} must be >= 1")
    if not (math.isfinite(h) and h > 0):
        raise ScenarioError(f"sampling period h = {h!r} must be > 0 [s]")
    bound = np.asarray(acceleration, dtype=float)
    if not np.all(np.isfinite(bound) & (bound > 0)):
        raise BoundsError(f"acceleration bound = {bound.tolist()} must be finite and > 0")
    return 2.0 ** (k - 1) * bound * h ** (1 - k)
