"""Implicit (consistent) discretization of the SFSMC reaching law and robust term, element-wise.

In continuous time the SFSMC closed loop drives each joint's sliding variable by
``S_dot = -F(S)`` with (eqs 41-44 and 66-67, here per element)::

    F(s) = K1 sig^nu1(s) + K2 sig^nu2(s) + w psi(s),   nu1 > 1 > nu2 > 0,  K1, K2, w >= 0

where psi is the set-valued sign (``unit``: psi(0) = [-1, 1], the element-wise reading of b(S)
of eq 43) or the smooth tanh(rho s / 2) of eq 67 (readings item 7). A zero-order hold of the
explicit law, ``S+ = S_hat - h F(S_hat)``, overshoots once h F'(S) > 2: the K1 term's slope
grows with |S| and the K2 term's is infinite at 0, so on a light joint sampled at 1 kHz the
explicit law chatters or diverges (issue 10). The implicit (backward Euler) law of Acary and
Brogliato (2010) and Polyakov, Efimov and Brogliato (2019) evaluates F at the *new* value::

    S+ + h F(S+)  contains  S_hat                                              (I)

Properties of (I), all element-wise and for every h > 0, every gain size (the reasons why the
implicit law is the one to sample):

* **Unique solution.** F is odd and monotone (maximal monotone for ``unit``), so
  s -> s + h F(s) is strictly increasing and onto: (I) has exactly one root S+.
* **No overshoot, no numerical chattering.** S+ has the sign of S_hat (or is 0) and
  |S+| <= |S_hat|, with equality only at 0: the sequence |S_k| (without perturbation) decreases
  monotonically and never changes sign.
* **Exact zero in finite steps for ``unit``.** S+ = 0 exactly when |S_hat| <= h w: the
  set-valued sign absorbs the step, which is what removes chattering (the explicit sign
  alternates between +-w forever).
* **Consistency.** S+ = S_hat - h F(S_hat) + h^2 F'(S_hat) F(S_hat) + O(h^3): the implicit
  step tends to the explicit one as h -> 0.

The solve is one compiled scalar function, :func:`implicit_root` (numba), which the closed loop's
law (:func:`sfsmc.control.sfsmc_step.sfsmc_implicit_torque`) calls per joint; :class:`ReachingLaw`
applies it to arrays of any shape. For |S_hat| > h w (``unit``) or S_hat != 0 (``tanh``), the
magnitude a = |S+| > 0 solves ``a + h K1 a^nu1 + h K2 a^nu2 + h w psi(a) = |S_hat|`` (the constant h
w moved to the right for ``unit``). In y = ln a the left side is a sum of exponentials; its
logarithm is convex for ``unit`` (log-sum-exp of affine functions, slope in [nu2, nu1]), so Newton's
method on ``phi(y) = ln(lhs) - ln(rhs)`` started above the root (each term alone reaching the right
side gives an upper bound) decreases monotonically to the root, quadratically near it; 4-6
iterations reach |phi| <= 2e-15, i.e. a relative residual of a few 1e-15, for |S_hat| from 1e-12 to
1e8 and any gains. For ``tanh`` the log of the tanh term is concave, so the Newton step is
safeguarded by a bracket (the largest of the four terms is at least a quarter of the right side at
the root, which gives a lower bound) with bisection when it leaves the bracket. The loop stops as
soon as every element has converged (at most :data:`MAX_ITERATIONS`).

**Effort saturation inside the law.** With the correction u = (S+ - S_hat)/h boxed in
[u_min, u_max] (the accelerations the effort limits allow this sample), the saturated law
``S+ = S_hat + h sat(-F(S+))`` is still a strictly increasing equation with one root, and that
root is the unsaturated one with its correction clipped: if u* = -F(S*) > u_max, then
s = S_hat + h u_max < S* gives -F(s) >= -F(S*) > u_max, so s solves the saturated equation
(likewise below). When the box contains 0 the root keeps the sign of S_hat and |S+| <= |S_hat|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from ..exceptions import GainError, ScenarioError

__all__ = [
    "MAX_ITERATIONS",
    "SWITCHINGS",
    "ReachingLaw",
    "explicit_step",
    "implicit_root",
    "implicit_step",
]

#: Switching of the robust term: the set-valued sign (eq 43, element-wise) or tanh (eq 67).
SWITCHINGS = ("unit", "tanh")
#: Cap on Newton/bisection iterations; the loop stops earlier once the root has converged.
MAX_ITERATIONS = 60

FloatArray = NDArray[np.float64]


@njit(cache=True)
def implicit_root(
    s_hat: float,
    h: float,
    tw: float,
    k1: float,
    nu1: float,
    k2: float,
    nu2: float,
    rho: float,
    tanh: bool,
) -> float:  # pragma: no cover - compiled
    """S+ of ``S+ + h F(S+) contains S_hat`` for one element (module docstring).

    ``tw`` is h w; ``rho`` the slope of psi for ``tanh`` (ignored for ``unit``). Newton on
    phi(y) = ln(lhs / rhs) in y = ln |S+|, started at the upper bound (one term alone reaching
    the right side); for ``unit`` phi is convex and the iteration decreases monotonically to the
    root, for ``tanh`` it is kept in a bracket with bisection (Numerical Recipes' rtsafe rule).
    Stops at |phi| <= 2e-15 (relative residual) or a step below 1e-15 of |y|.
    """
    if not math.isfinite(s_hat):
        return s_hat
    c = abs(s_hat) if tanh else abs(s_hat) - tw
    if c <= 0.0:
        return 0.0  # inside the band |S_hat| <= h w: the set-valued sign absorbs the step
    terms = 4.0 if tanh else 3.0
    c1, c2 = h * k1, h * k2
    lc = math.log(c)
    l1 = math.log(c1) if c1 > 0 else -math.inf
    l2 = math.log(c2) if c2 > 0 else -math.inf
    lm = lc - math.log(terms)
    y_hi = min(lc, (lc - l1) / nu1, (lc - l2) / nu2)
    y_lo = min(lm, (lm - l1) / nu1, (lm - l2) / nu2)
    if tanh and tw > c:
        y_hi = min(y_hi, math.log(2.0 * math.atanh(c / tw) / rho))
    if tanh and tw > c / terms:
        y_lo = min(y_lo, math.log(2.0 * math.atanh(c / (terms * tw)) / rho))
    y = y_hi
    dx = dx_old = y_hi - y_lo
    for _ in range(MAX_ITERATIONS):
        a = math.exp(y)
        t1 = c1 * math.exp(nu1 * y)
        t2 = c2 * math.exp(nu2 * y)
        total = a + t1 + t2
        slope = a + nu1 * t1 + nu2 * t2
        if tanh:
            x = 0.5 * rho * a
            th = math.tanh(x)
            total += tw * th
            slope += tw * x * (1.0 - th * th)
        phi = math.log(total) - lc
        newton = phi * total / slope
        if abs(phi) <= 2e-15 or abs(newton if not tanh else dx) <= 1e-15 * max(1.0, abs(y)):
            break
        if not tanh:  # convex: monotone Newton from above
            y -= newton
            continue
        if phi > 0:
            y_hi = y
        else:
            y_lo = y
        step = y - newton
        if y_lo <= step <= y_hi and abs(newton) <= 0.5 * abs(dx_old):
            new = step
        else:
            new = 0.5 * (y_lo + y_hi)
        dx_old, dx = dx, new - y
        y = new
    return math.copysign(math.exp(y), s_hat)


@njit(cache=True)
def _implicit_array(s_hat, h, tw, k1, nu1, k2, nu2, rho, tanh, out):  # pragma: no cover
    """:func:`implicit_root` over flat arrays; the others are read at ``i % len``."""
    for i in range(s_hat.size):
        out[i] = implicit_root(
            s_hat[i],
            h[i % h.size],
            tw[i % tw.size],
            k1[i % k1.size],
            nu1[i % nu1.size],
            k2[i % k2.size],
            nu2[i % nu2.size],
            rho[i % rho.size],
            tanh,
        )


def _gain_array(name: str, value: ArrayLike, rule: str, ok) -> FloatArray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GainError(f"{name} = {value!r} must be a number or an array of numbers") from None
    if not (np.all(np.isfinite(array)) and np.all(ok(array))):
        raise GainError(f"{name} = {value!r} breaks {rule}")
    return array


@dataclass(frozen=True, eq=False)
class ReachingLaw:
    """F(s) = K1 sig^nu1(s) + K2 sig^nu2(s) + w psi(s) (eqs 41-44, 66-67), element-wise.

    The gains are validated once here. Every gain is a number or an array broadcastable
    against the S arrays it will be applied to (one entry per joint, say).

    Attributes:
        k1, k2: Reaching gains >= 0, in the units of S per second divided by |S|^nu (with S in
            [rad/s], F is an acceleration [rad/s^2]; divide the paper's torques by the joint's
            inertia first).
        nu1, nu2: Powers, nu1 > 1 and 0 < nu2 < 1 (eq 41).
        switching: ``unit`` (set-valued sign) or ``tanh`` (psi = tanh(rho s / 2), eq 67).
        rho: Slope of psi for ``tanh`` (> 0) [1 / units of S]; ignored for ``unit``.
    """

    k1: ArrayLike
    k2: ArrayLike
    nu1: ArrayLike
    nu2: ArrayLike
    switching: str = "unit"
    rho: ArrayLike | None = None
    _arrays: dict[str, FloatArray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.switching not in SWITCHINGS:
            raise GainError(f"switching = {self.switching!r} is not one of {', '.join(SWITCHINGS)}")
        arrays = {
            "k1": _gain_array("k1", self.k1, "k1 >= 0 (eq 41)", lambda x: x >= 0),
            "k2": _gain_array("k2", self.k2, "k2 >= 0 (eq 41)", lambda x: x >= 0),
            "nu1": _gain_array("nu1", self.nu1, "nu1 > 1 (eq 41)", lambda x: x > 1),
            "nu2": _gain_array("nu2", self.nu2, "0 < nu2 < 1 (eq 41)", lambda x: (x > 0) & (x < 1)),
        }
        if self.switching == "tanh":
            if self.rho is None:
                raise GainError("rho = None: tanh switching (eq 67) needs a slope rho > 0")
            arrays["rho"] = _gain_array("rho", self.rho, "rho > 0 (eq 67)", lambda x: x > 0)
        else:
            arrays["rho"] = np.ones(())
        try:
            np.broadcast_shapes(*(x.shape for x in arrays.values()))
        except ValueError:
            shapes = {k: v.shape for k, v in arrays.items()}
            raise GainError(f"the gains' shapes {shapes} do not broadcast together") from None
        object.__setattr__(self, "_arrays", arrays)

    def F(self, s: ArrayLike, w: ArrayLike = 0.0) -> FloatArray:
        """F(s) [units of S / s], with the single-valued selection sign(0) = 0 for ``unit``."""
        p = self._arrays
        s = np.asarray(s, dtype=float)
        a = np.abs(s)
        psi = np.sign(s) if self.switching == "unit" else np.tanh(0.5 * p["rho"] * s)
        return np.sign(s) * (p["k1"] * a ** p["nu1"] + p["k2"] * a ** p["nu2"]) + w * psi

    def explicit_step(
        self,
        s_hat: ArrayLike,
        h: ArrayLike,
        w: ArrayLike = 0.0,
        u_min: ArrayLike | None = None,
        u_max: ArrayLike | None = None,
    ) -> FloatArray:
        """Explicit (forward Euler) step ``S+ = S_hat + h clip(-F(S_hat), u_min, u_max)``."""
        s_hat = np.asarray(s_hat, dtype=float)
        h, w = _check_step(h, w)
        u = -self.F(s_hat, w)
        if u_min is not None or u_max is not None:
            u = np.clip(u, *_check_box(u_min, u_max))
        return s_hat + h * u

    def implicit_step(
        self,
        s_hat: ArrayLike,
        h: ArrayLike,
        w: ArrayLike = 0.0,
        u_min: ArrayLike | None = None,
        u_max: ArrayLike | None = None,
    ) -> FloatArray:
        """The root S+ of ``S+ + h F(S+) contains S_hat`` (module docstring), element-wise.

        Args:
            s_hat: Predicted S of the next sample without the reaching term, any shape.
            h: Step [s] > 0 (a number or an array broadcastable against ``s_hat``).
            w: Robust gain >= 0 of this sample (eq 44), in the units of F.
            u_min, u_max: Optional box on the correction u = (S+ - S_hat)/h (same units as
                F), u_min <= u_max; the saturated root is returned (module docstring).

        Returns:
            S+ with the broadcast shape of the inputs. For ``unit``, exactly 0 where
            |S_hat| <= h w. Non-finite S_hat entries are returned as they are.
        """
        h, w = _check_step(h, w)
        p = self._arrays
        s_hat = np.asarray(s_hat, dtype=float)
        gains = (p["k1"], p["nu1"], p["k2"], p["nu2"], p["rho"])
        shape = np.broadcast_shapes(
            s_hat.shape, np.shape(h), np.shape(w), *(x.shape for x in gains)
        )
        flat = [
            np.ascontiguousarray(np.broadcast_to(x, shape), dtype=float).reshape(-1)
            for x in (s_hat, h, np.multiply(h, w), *gains)
        ]
        out = np.empty(shape)
        _implicit_array(*flat, self.switching == "tanh", out.reshape(-1))
        s_plus = out[()]
        if u_min is not None or u_max is not None:
            lo, hi = _check_box(u_min, u_max)
            s_plus = np.clip(s_plus, s_hat + h * lo, s_hat + h * hi)
        return s_plus


def _check_step(h: ArrayLike, w: ArrayLike):
    if isinstance(h, float | int | np.floating) and not isinstance(h, bool):
        if not (h > 0 and math.isfinite(h)):
            raise ScenarioError(f"h = {h} must be a finite step > 0 [s]")
        h = float(h)
    else:
        h = np.asarray(h, dtype=float)
        if not ((h > 0) & (h < np.inf)).all():
            raise ScenarioError(f"h = {h} must be a finite step > 0 [s]")
    if isinstance(w, float | int | np.floating) and not isinstance(w, bool):
        if not w >= 0:  # NaN fails too
            raise GainError(f"w = {w} breaks w >= 0 (eq 44)")
        w = float(w)
    else:
        w = np.asarray(w, dtype=float)
        if not (w >= 0).all():
            raise GainError(f"w = {w} breaks w >= 0 (eq 44)")
    return h, w


def _check_box(u_min: ArrayLike | None, u_max: ArrayLike | None):
    lo = -np.inf if u_min is None else np.asarray(u_min, dtype=float)
    hi = np.inf if u_max is None else np.asarray(u_max, dtype=float)
    if not np.all(lo <= hi):
        raise ScenarioError(f"u_min = {u_min} and u_max = {u_max} break u_min <= u_max")
    return lo, hi


# -- functional forms ------------------------------------------------------------------------
def implicit_step(
    s_hat: ArrayLike,
    h: ArrayLike,
    *,
    k1: ArrayLike,
    k2: ArrayLike,
    nu1: ArrayLike,
    nu2: ArrayLike,
    w: ArrayLike = 0.0,
    switching: str = "unit",
    rho: ArrayLike | None = None,
    u_min: ArrayLike | None = None,
    u_max: ArrayLike | None = None,
) -> FloatArray:
    """One implicit step of the reaching law (:meth:`ReachingLaw.implicit_step`).

    Validates the gains on every call; a loop should build one :class:`ReachingLaw` and call
    its method instead.
    """
    law = ReachingLaw(k1, k2, nu1, nu2, switching, rho)
    return law.implicit_step(s_hat, h, w, u_min, u_max)


def explicit_step(
    s_hat: ArrayLike,
    h: ArrayLike,
    *,
    k1: ArrayLike,
    k2: ArrayLike,
    nu1: ArrayLike,
    nu2: ArrayLike,
    w: ArrayLike = 0.0,
    switching: str = "unit",
    rho: ArrayLike | None = None,
    u_min: ArrayLike | None = None,
    u_max: ArrayLike | None = None,
) -> FloatArray:
    """One explicit (forward Euler) step (:meth:`ReachingLaw.explicit_step`)."""
    law = ReachingLaw(k1, k2, nu1, nu2, switching, rho)
    return law.explicit_step(s_hat, h, w, u_min, u_max)
