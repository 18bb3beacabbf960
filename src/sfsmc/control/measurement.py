"""The measurement chain as the implicit law models it: a delay and a velocity estimator.

The implicit law (:mod:`sfsmc.control.controllers.sfsmc`) predicts, every sample, the S it
will measure next, and takes the mismatch as the lumped uncertainty (the time-delay estimate,
readings item 27); with a measurement delay it also predicts today's S from the delayed one (a
Smith predictor). Both predictions need to know how the measured S lags the true one. Per
joint, on the fast time scale of a few samples, S moves with the velocity (the e-part of eq 36
is slow), and each velocity estimator of :mod:`sfsmc.simulation.sensing` is, under the
zero-order hold, a linear filter of the true velocity::

    S_measured = z^-d G(z) S,        G = B(z^-1) / A(z^-1),   B(1) = A(1) = 1

* ``exact``: G = 1;
* ``difference``: (q_k - q_(k-1)) / h = (v_k + v_(k-1)) / 2 exactly, as the acceleration is
  constant over a sample: G = (1 + z^-1) / 2, half a sample of lag;
* ``filtered``: that difference through y += alpha (x - y): G = alpha (1 + z^-1) / 2 /
  (1 - (1 - alpha) z^-1);
* ``differentiator`` (Levant's, order k, on its sliding set,
  :mod:`sfsmc.simulation.differentiator`):
  the derivative at the newest sample of the backward polynomial through the last k + 1
  positions, v_hat = (1/h) sum_j w_j q_(k-j); with q = h (1 + z^-1) / (2 (1 - z^-1)) v,
  G = W(z^-1) (1 + z^-1) / (2 (1 - z^-1)), a polynomial as W(1) = 0;
* ``observer``: the model-based observer integrates the commanded acceleration, so on the
  nominal model it lags nothing: G = 1 (its error under model mismatch is the sampled-loop
  analysis', :mod:`sfsmc.control.sampled_loop`).

The law's next expected measurement is then E_(k+1) = m_k + [z^-d G (h u)]_k and its estimate
of today's S is s_now = m_k + [z^-1 Q/A (h u)]_k + lag d_hat, with
Q = (A - z^-d B) / (1 - z^-1) (a polynomial, as A(1) = B(1)) and lag = Q(1) / A(1) samples, the
chain's delay at zero frequency. For G = 1 this is exactly the Smith predictor of readings item
27 (s_now = m_k + sum_(j=1..d) h u_(k-j) + d d_hat); readings item 35 derives the rest and
measures what it changes.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as P

from ..exceptions import GainError

#: The velocity estimators the chain knows (the keys of ``[sensing] velocity``).
ESTIMATORS = ("exact", "difference", "filtered", "differentiator", "observer")


@dataclass(frozen=True)
class MeasurementChain:
    """m = z^-delay B(z^-1)/A(z^-1) S: how the law's measurement of S lags the true S.

    Attributes:
        estimator: Which velocity estimator (:data:`ESTIMATORS`).
        delay: Samples between a state and its measurement (``[sensing] delay``).
        numerator, denominator: B and A of G, coefficients of z^0, z^-1, ...; A[0] = 1 and
            B(1) = A(1) (G passes a constant velocity unchanged).
        ramp_bias: How far the estimate lags S when the acceleration the nominal model misses
            ramps [samples of the estimate's slope]: the observer's steady velocity error,
            -c_v dm/dt with dm/dt the ramp (:func:`observer_ramp_bias`), in units of the
            time-delay estimate's change per sample (h^2 dm/dt): -c_v / h^2; 0 for the
            estimators whose G is their whole answer (readings item 38). One per joint where
            the observer's rates differ between the joints.
    """

    estimator: str = "exact"
    delay: int = 0
    numerator: tuple[float, ...] = (1.0,)
    denominator: tuple[float, ...] = (1.0,)
    ramp_bias: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise GainError(f"estimator = {self.estimator!r} is not one of {', '.join(ESTIMATORS)}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) or self.delay < 0:
            raise GainError(f"delay = {self.delay!r} must be an integer number of samples >= 0")
        b, a = np.asarray(self.numerator, float), np.asarray(self.denominator, float)
        if a.size == 0 or a[0] != 1.0 or b.size == 0 or not np.all(np.isfinite(np.r_[a, b])):
            raise GainError(f"measurement chain {self.estimator}: A[0] must be 1, B and A finite")
        if not math.isclose(b.sum(), a.sum(), rel_tol=1e-9, abs_tol=1e-12):
            raise GainError(
                f"measurement chain {self.estimator}: G(1) = {b.sum() / a.sum():.6g} must be 1"
            )

    @property
    def expected_numerator(self) -> np.ndarray:
        """z^-d B: the expected measurement's filter of the corrections h u (numerator)."""
        return np.concatenate([np.zeros(self.delay), np.asarray(self.numerator, float)])

    @property
    def predictor_numerator(self) -> np.ndarray:
        """Q = (A - z^-d B) / (1 - z^-1): today's S from the measured one (module docstring);
        empty for no lag at all."""
        b, a = self.expected_numerator, np.asarray(self.denominator, float)
        size = max(a.size, b.size)
        difference = np.zeros(size)
        difference[: a.size] += a
        difference[: b.size] -= b
        if np.allclose(difference, 0.0, atol=1e-15):
            return np.zeros(0)
        quotient, remainder = P.polydiv(difference, [1.0, -1.0])
        if not np.allclose(remainder, 0.0, atol=1e-12):
            raise GainError(f"measurement chain {self.estimator}: A - z^-d B has no zero at 1")
        return np.trim_zeros(np.asarray(quotient, float), "b")

    @functools.cached_property  # the polynomials' sums: read per sample by loops and tests
    def lag(self) -> float:
        """Q(1)/A(1): the chain's delay at zero frequency [samples] (d for G = 1)."""
        q = self.predictor_numerator
        return float(q.sum() / np.sum(self.denominator)) if q.size else 0.0

    @property
    def age(self) -> float:
        """The estimate's age at zero frequency [samples]: d_hat = m - E, read at sample k,
        measured the lumped uncertainty of the sample the chain's lag and one more before the
        one the correction meets (d + 1 for G = 1)."""
        return self.lag + 1.0

    @property
    def slope_predictor(self) -> float:
        """The weight of the estimate's slope in today's S: the predictor sums the lumped
        uncertainty of the samples z^-1 Q/A reaches over, each ``age - j`` samples of slope
        younger than the estimate, age lag - F'(1) with F = z^-1 Q/A (as a polynomial in
        z^-1; d (d + 1) / 2 for G = 1), plus the estimator's :attr:`ramp_bias` (the first
        joint's, where they differ: :meth:`slope_predictors`)."""
        bias = self.ramp_bias[0] if isinstance(self.ramp_bias, tuple) else self.ramp_bias
        return self._slope_weight + bias

    def for_estimator(self, estimator: EstimatorModel, dt: float) -> MeasurementChain:
        """This chain as the one joint whose estimator is ``estimator`` sees it: its own ramp
        bias where the joints' differ, else this chain."""
        if estimator.kind != "observer" or not isinstance(self.ramp_bias, tuple):
            return self
        return dataclasses.replace(self, ramp_bias=observer_ramp_bias(estimator.gains, dt))

    def slope_predictors(self, n: int) -> np.ndarray:
        """:attr:`slope_predictor` of each of ``n`` joints (they differ in the ramp bias of
        an observer whose rates differ)."""
        return self._slope_weight + np.broadcast_to(np.asarray(self.ramp_bias, float), (n,))

    @functools.cached_property
    def _slope_weight(self) -> float:
        q = self.predictor_numerator
        if not q.size:
            return 0.0
        a = np.asarray(self.denominator, float)
        a1, q1 = float(a.sum()), float(q.sum())
        da = float(np.arange(a.size) @ a)
        dq = float(np.arange(q.size) @ q)
        first_moment = q1 / a1 + (dq * a1 - q1 * da) / a1**2  # F'(1)
        return self.age * self.lag - first_moment

    def history_length(self) -> int:
        """Past corrections h u the law keeps: as many as z^-d B and Q reach back."""
        return max(self.expected_numerator.size, self.predictor_numerator.size, 1)

    def packed(self) -> np.ndarray:
        """The kernel's array: nb, na, nq, lag, then z^-d B, A and Q
        (:func:`sfsmc.control.sfsmc_step.sfsmc_implicit_torque`)."""
        b, a, q = (
            self.expected_numerator,
            np.asarray(self.denominator, float),
            self.predictor_numerator,
        )
        return np.concatenate([[b.size, a.size, q.size, self.lag], b, a, q])

    def to_dict(self) -> dict:
        return {
            "estimator": self.estimator,
            "delay": self.delay,
            "numerator": list(self.numerator),
            "denominator": list(self.denominator),
            "lag_samples": self.lag,
            "ramp_bias": list(self.ramp_bias)
            if isinstance(self.ramp_bias, tuple)
            else self.ramp_bias,
        }

    @classmethod
    def from_dict(cls, values: dict) -> MeasurementChain:
        return cls(
            estimator=values["estimator"],
            delay=int(values["delay"]),
            numerator=tuple(float(x) for x in values["numerator"]),
            denominator=tuple(float(x) for x in values["denominator"]),
            ramp_bias=_bias(values.get("ramp_bias", 0.0)),
        )


@dataclass(frozen=True)
class EstimatorModel:
    """How the velocity the law sees is made from the positions (:mod:`sfsmc.simulation.sensing`).

    Attributes:
        kind: ``exact``, ``difference``, ``filtered``, ``differentiator`` or ``observer``.
        alpha: ``filtered``: the filter's y += alpha (x - y).
        order: ``differentiator``: k, its output on the sliding set being the derivative of the
            backward polynomial through k + 1 positions.
        gains: ``observer``: (l_q, l_v, l_d) of its correction, and (l_1, l_2) of its
            resonant mode's when it has one (:func:`observer_gains`).
        resonance: ``observer``: the resonant mode's frequency omega [rad/s]; 0 = none.
    """

    kind: str = "exact"
    alpha: float = 0.0
    order: int = 2
    gains: tuple[float, ...] = (0.0, 0.0, 0.0)
    resonance: float = 0.0


#: The observer's tracking index rate h^3 / std beyond which its poles move out again.
TRACKING_INDEX_MAX = 10.0


def resonance_coefficients(omega: float, dt: float) -> tuple[float, ...]:
    """(c, s, k_q1, k_q2, k_v1, k_v2) of a resonant mode at ``omega`` [rad/s] over a sample
    ``dt`` [s]: with r1' = omega r2, r2' = -omega r1 the mode rotates, r1+ = c r1 + s r2,
    r2+ = -s r1 + c r2 (c = cos omega h, s = sin omega h), and as an acceleration of the joint
    it moves v by k_v1 r1 + k_v2 r2 = (s r1 + (1 - c) r2) / omega and q by k_q1 r1 + k_q2 r2 =
    ((1 - c) r1 + (omega h - s) r2) / omega^2 over the sample (the exact integrals). All zero
    for omega = 0 (no mode)."""
    if omega <= 0:
        return (0.0,) * 6
    h = float(dt)
    c, s = math.cos(omega * h), math.sin(omega * h)
    return (c, s, (1 - c) / omega**2, (omega * h - s) / omega**2, s / omega, (1 - c) / omega)


def observer_transition(dt: float, resonance: float = 0.0) -> np.ndarray:
    """The joint observer's state transition F over one sample (3 x 3, or 5 x 5 with a
    resonant mode at ``resonance`` [rad/s]): states q, v, d (, r1, r2), the commanded
    acceleration entering as B = (h^2/2, h, 0, ...) (:func:`observer_gains`)."""
    h = float(dt)
    F = np.array([[1.0, h, h * h / 2], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
    if resonance <= 0:
        return F
    c, s, k_q1, k_q2, k_v1, k_v2 = resonance_coefficients(resonance, h)
    full = np.zeros((5, 5))
    full[:3, :3] = F
    full[0, 3:], full[1, 3:] = (k_q1, k_q2), (k_v1, k_v2)
    full[3:, 3:] = [[c, s], [-s, c]]
    return full


@functools.lru_cache(maxsize=256)  # a Riccati solve, asked again per joint and per analysis
def observer_gains(
    dt: float,
    measurement_std: float,
    acceleration_rate: float,
    resonance: float = 0.0,
    resonance_rate: float = 0.0,
) -> tuple[float, ...]:
    """Steady-state Kalman gains (l_q, l_v, l_d) of the joint observer of
    :class:`sfsmc.simulation.sensing.JointObserver`, and (l_1, l_2) of its resonant mode when
    ``resonance`` > 0.

    The observer's model of one joint is q+ = q + h v + h^2/2 (a + d), v+ = v + h (a + d),
    d+ = d + w, with a the commanded acceleration (known), d the acceleration the nominal model
    misses (unknown, a random walk) and w white of standard deviation ``acceleration_rate`` h
    [rad/s^2 per sample]; it measures q with white noise of ``measurement_std`` [rad] (the
    encoder's noise and its quantization step / sqrt(12)). The gains scale the innovation
    r = q_meas - q_predicted as q += l_q r, v += (l_v / h) r, d += (l_d / h^2) r.

    With a resonant mode (an internal model of a disturbance's tone at ``resonance`` [rad/s],
    :func:`resonance_coefficients`) the missed acceleration is d + r1, the mode's two states
    (r1, r2) rotating at omega and drifting by white noise of ``resonance_rate`` h [rad/s^2 per
    sample] each, corrected by (l_1 / h^2) r and (l_2 / h^2) r.

    The filter depends on the tracking index rate h^3 / std alone; up to
    :data:`TRACKING_INDEX_MAX` its poles move inwards (0.79 at 0.1, 0.35 at 10), beyond it one
    moves back out towards the unit circle (0.85 at 100: the random walk reaches q through a
    zero at z = -1, so the noise-free limit is not deadbeat), so the measurement noise is
    floored at rate h^3 / TRACKING_INDEX_MAX (clean measurements: the fastest observer).
    """
    from scipy.linalg import solve_discrete_are

    h = float(dt)
    F = observer_transition(h, resonance)
    m = F.shape[0]
    H = np.zeros((1, m))
    H[0, 0] = 1.0
    Q = np.diag([0.0, 0.0, (acceleration_rate * h) ** 2, *[(resonance_rate * h) ** 2] * (m - 3)])
    std = max(measurement_std, acceleration_rate * h**3 / TRACKING_INDEX_MAX)
    R = np.array([[std**2]])
    P = solve_discrete_are(F.T, H.T, Q + 1e-30 * np.eye(m), R)
    K = (P @ H.T / (H @ P @ H.T + R)).ravel()
    return float(K[0]), float(K[1] * h), *(float(k * h * h) for k in K[2:])


def observer_correction(gains: Sequence[float], dt: float) -> np.ndarray:
    """The observer's correction per unit innovation, state by state, from its scaled gains
    (:func:`observer_gains`): (l_q, l_v / h, l_d / h^2) and a mode's (l_1 / h^2, l_2 / h^2)."""
    h = float(dt)
    gains = [float(g) for g in gains]
    return np.array([gains[0], gains[1] / h, *(g / (h * h) for g in gains[2:])])


def _bias(value) -> float | tuple[float, ...]:
    if isinstance(value, list | tuple):
        return tuple(float(x) for x in value)
    return float(value)


def observer_ramp_bias(gains: Sequence[float], dt: float, resonance: float = 0.0) -> float:
    """The observer's velocity error under a ramp of the acceleration its model misses, in
    samples of the time-delay estimate's slope (:attr:`MeasurementChain.ramp_bias`).

    The observer (:func:`observer_gains`) models that acceleration as a random walk: a constant
    one it follows exactly (G = 1), a ramp of rate J it follows with a constant error
    v_hat - v = c_v J. The law's estimate d_hat is h times that acceleration (its correction
    cancels it, so the observer misses what the estimate removes) and changes by h^2 J per
    sample: the velocity lags by -c_v / h^2 of that change. The steady error of the filter
    under a constant J: eps = (I - K H) (F eps + b J), b the true state's increment the model
    lacks over a sample (q: h^3/6, v: h^2/2, d: h; a resonant mode, ``resonance`` [rad/s],
    none).
    """
    h = float(dt)
    F = observer_transition(h, resonance)
    m = F.shape[0]
    K = observer_correction(list(gains)[:m], h)
    H = np.zeros(m)
    H[0] = 1.0
    correct = np.eye(m) - np.outer(K, H)
    # estimate error eps = estimate - truth; the truth moves by F x + b J, the model by F x
    b = -np.array([h**3 / 6, h * h / 2, h, *[0.0] * (m - 3)])
    try:
        eps = np.linalg.solve(np.eye(m) - correct @ F, correct @ b)
    except np.linalg.LinAlgError:
        return 0.0
    return float(-eps[1] / (h * h))


@dataclass(frozen=True)
class MeasurementSetup:
    """A ``[sensing]`` setup as the design sees it: plain numbers, from which the law's chain
    (:meth:`chain`) and the analysis' model of the estimator (:meth:`estimator`) are made.

    Attributes:
        velocity: The estimator (:data:`ESTIMATORS`).
        delay: Measurement delay [samples].
        filter_cutoff: ``filtered``: f_c [Hz].
        differentiator_order: ``differentiator``: k (default :data:`DEFAULT_ORDER`).
        position_std: Standard deviation of the measured position's error [rad or m]: the
            noise and the quantization step / sqrt(12).
        observer_rate: ``observer``: the standard deviation of the change per second of the
            acceleration its model misses [rad/s^3] (:func:`observer_gains`), one for every
            joint or one per joint.
        observer_resonance: ``observer``: the frequency of its resonant mode [Hz] (an internal
            model of a disturbance's tone), None: none.
        observer_resonance_rate: ``observer``: how fast that mode may drift [rad/s^3], one
            for every joint or one per joint.
        differentiator_gain: ``differentiator``: its gain L, one or per joint [rad/s^2 for
            order 1], once resolved (None: not known to the design).
    """

    velocity: str = "exact"
    delay: int = 0
    filter_cutoff: float | None = None
    differentiator_order: int | None = None
    position_std: float = 0.0
    observer_rate: float | str | tuple[float, ...] | None = None
    differentiator_gain: float | tuple[float, ...] | None = None
    observer_resonance: float | None = None
    observer_resonance_rate: float | tuple[float, ...] | None = None

    @property
    def is_exact(self) -> bool:
        return self.velocity == "exact" and self.delay == 0

    def chain(self, dt: float) -> MeasurementChain:
        chain = measurement_chain(
            self.velocity,
            self.delay,
            dt=dt,
            filter_cutoff=self.filter_cutoff,
            differentiator_order=self.differentiator_order,
        )
        if self.velocity == "observer":
            estimators = self.joint_estimators(dt)
            bias = tuple(observer_ramp_bias(e.gains, dt, e.resonance) for e in estimators)
            bias = bias[0] if len(set(bias)) == 1 else bias
            chain = dataclasses.replace(chain, ramp_bias=bias)
        return chain

    def _per_joint(self) -> int | None:
        """How many joints an observer's per-joint rates give (None: one for every joint)."""
        for name in ("observer_rate", "observer_resonance_rate"):
            value = getattr(self, name)
            if isinstance(value, tuple):
                return len(value)
        return None

    def joint_estimators(self, dt: float) -> tuple[EstimatorModel, ...]:
        """One estimator for every joint, or one per joint where an observer's rates are
        given per joint."""
        n = self._per_joint()
        return (self.estimator(dt),) if n is None else self.estimators(dt, n)

    def estimators(self, dt: float, n: int) -> tuple[EstimatorModel, ...]:
        """The estimator of each of ``n`` joints (they differ only in an observer's per-joint
        rates)."""
        for name in ("observer_rate", "observer_resonance_rate"):
            value = getattr(self, name)
            if isinstance(value, tuple) and len(value) != n:
                raise GainError(f"sensing.{name} has {len(value)} values, expected 1 or n = {n}")
        return tuple(self.estimator(dt, joint) for joint in range(n))

    def estimator(self, dt: float, joint: int = 0) -> EstimatorModel:
        """Joint ``joint``'s estimator (the same for every joint but an observer's rate)."""
        if self.velocity == "filtered":
            return EstimatorModel("filtered", alpha=filter_alpha(self.filter_cutoff, dt))
        if self.velocity == "differentiator":
            order = (
                DEFAULT_ORDER if self.differentiator_order is None else self.differentiator_order
            )
            return EstimatorModel("differentiator", order=order)
        if self.velocity == "observer":
            rate = self.observer_rate
            if rate is None or rate == "auto":  # "auto" unresolved: the default
                rate = DEFAULT_OBSERVER_RATE
            elif isinstance(rate, tuple):
                rate = rate[joint]
            omega = 2 * math.pi * (self.observer_resonance or 0.0)
            drift = self.observer_resonance_rate or 0.0
            drift = drift[joint] if isinstance(drift, tuple) else drift
            if omega <= 0 or drift <= 0:
                omega, drift = 0.0, 0.0
            gains = observer_gains(dt, self.position_std, rate, omega, drift)
            return EstimatorModel("observer", gains=gains, resonance=omega)
        return EstimatorModel(self.velocity)

    def describe(self) -> str:
        parts = [f"velocity = {self.velocity}"]
        if self.velocity == "filtered":
            parts.append(f"filter_cutoff = {self.filter_cutoff:g} Hz")
        parts.append(f"delay = {self.delay}")
        return ", ".join(parts)


#: Levant's differentiator's order when none is given: 1, the smallest velocity error under
#: noise for the gain the run needs (readings item 35).
DEFAULT_ORDER = 1
#: The observer's model-miss rate when none is given [rad/s^3] (:func:`observer_gains`).
DEFAULT_OBSERVER_RATE = 1e4


def filter_alpha(cutoff: float | None, dt: float) -> float:
    """alpha = 1 - exp(-2 pi f_c dt) of the ``filtered`` estimator's y += alpha (x - y)."""
    if cutoff is None or not cutoff > 0:
        raise GainError(f"velocity filtered: filter_cutoff = {cutoff!r} must be > 0 [Hz]")
    return 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)


def backward_derivative_weights(order: int) -> np.ndarray:
    """w of v_hat = (1/h) sum_j w_j q_(k-j): the derivative at the newest node of the
    polynomial through q_k, ..., q_(k-order) (the differentiator's output on its sliding set).
    Order 1: (1, -1); order 2: (3/2, -2, 1/2)."""
    nodes = -np.arange(order + 1, dtype=float)  # sample times / h: 0, -1, ..., -order
    weights = np.zeros(order + 1)
    for j in range(order + 1):
        others = np.delete(nodes, j)
        # d/dt of the Lagrange basis l_j at t = 0: sum_m prod_(i != m) (0 - x_i) / prod (x_j - x_i)
        denominator = np.prod(nodes[j] - others)
        numerator = sum(np.prod(np.delete(-others, m)) for m in range(others.size))
        weights[j] = numerator / denominator
    return weights


def measurement_chain(
    velocity: str = "exact",
    delay: int = 0,
    *,
    dt: float = 1e-3,
    filter_cutoff: float | None = None,
    differentiator_order: int | None = None,
) -> MeasurementChain:
    """The chain of a ``[sensing]`` setup (module docstring): its estimator's G and its delay.

    Args:
        velocity: The estimator (:data:`ESTIMATORS`).
        delay: Measurement delay [samples].
        dt: Sampling period [s] (the ``filtered`` estimator's alpha depends on it).
        filter_cutoff: f_c of ``filtered`` [Hz]: alpha = 1 - exp(-2 pi f_c dt).
        differentiator_order: k of ``differentiator`` (default :data:`DEFAULT_ORDER`).
    """
    if velocity in ("exact", "observer"):
        return MeasurementChain(velocity, delay)
    if velocity == "difference":
        return MeasurementChain(velocity, delay, (0.5, 0.5))
    if velocity == "filtered":
        if filter_cutoff is None or not filter_cutoff > 0:
            raise GainError(
                f"filtered velocity: filter_cutoff = {filter_cutoff!r} must be > 0 [Hz]"
            )
        alpha = 1.0 - math.exp(-2.0 * math.pi * filter_cutoff * dt)
        return MeasurementChain(velocity, delay, (alpha / 2, alpha / 2), (1.0, alpha - 1.0))
    if velocity == "differentiator":
        order = DEFAULT_ORDER if differentiator_order is None else differentiator_order
        w = backward_derivative_weights(order)
        quotient, _ = P.polydiv(w, [1.0, -1.0])  # W / (1 - z^-1), exact as W(1) = 0
        g = P.polymul(quotient, [0.5, 0.5])
        return MeasurementChain(velocity, delay, tuple(float(x) for x in g))
    raise GainError(f"velocity = {velocity!r} is not one of {', '.join(ESTIMATORS)}")
