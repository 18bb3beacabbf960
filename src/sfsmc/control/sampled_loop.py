"""The implicit law's sampled loop under real measurements, linearised per joint: is it stable?

A real robot hands the controller its state late (``[sensing] delay``) and its velocity as an
estimate. The implicit law (:mod:`sfsmc.control.controllers.sfsmc`) closes a loop at the
sampling rate through its one-sample estimate of the lumped uncertainty (readings item 27), its
prediction of today's S (:mod:`sfsmc.control.measurement`) and its reaching step; whether that
loop contracts depends on the delay, the estimator, the estimate's filter and how far the
plant's inertia is from the model's. This module builds the loop's linearisation for one joint
and measures its spectral radius (readings item 35 derives it).

**The model.** On the time scale of a few samples S moves with the velocity (the e-part of eq 36
is slow), and the plant, commanded the acceleration a_r + u through the nominal model, answers
S_dot = lambda u + delta with lambda an eigenvalue of Lambda = M^-1 M_hat (or m0 M^-1 for the
paper's form); for the stability of the loop delta is an input and drops out. Under the zero-order
hold, per sample of h seconds (x = h u)::

    v+ = v + lambda x,    q+ = q + h v + (h/2) lambda x

The measurement is each estimator of :mod:`sfsmc.simulation.sensing` exactly as it runs (the
difference of q, its filter, Levant's differentiator on its sliding set, the observer's three
states), followed by the delay line; the law is the kernel's arithmetic exactly
(:func:`sfsmc.control.sfsmc_step.sfsmc_implicit_torque`): the estimate d_hat = m - E, its
low-pass, the expected measurement and the predictor through the chain's filters, and the
reaching step S+ = rho s_now. The implicit root is not linear, but it always lands between 0 and
s_now (:mod:`sfsmc.control.discretization`): rho = S+ / s_now lies in (0, 1), close to 1 for
|S| of a few 1e-2 rad/s and above, and falls to 0 in a band around S = 0 (the K2 term's infinite
slope). The loop is checked for every rho the law takes while |S| >= :data:`S_CHATTER` (an
instability at smaller rho can only sustain an oscillation of |S| below that band) and every
lambda in the bounds' range: a describing-function test, not a proof; the tests hold it against
simulation on both sides of the boundary.

Because Lambda has real positive eigenvalues and the law is the same on every joint, the
linearised n-joint loop is the scalar one for each eigenvalue of Lambda: one joint's analysis
over [lambda_min, lambda_max] covers the arm (with the sector's rho shared by the joints).
Under a noisy encoder the estimate's filter differs between the joints (:func:`noise_filters`);
the arm's loop then no longer splits exactly, and each distinct filter's loop is checked over
the whole range (:func:`choose_loop`): the coupling of unlike joints through Lambda's
off-diagonal part is left out.

:func:`noise_gain` is the same linearisation driven by the encoder's noise: the H2 norm from a
white position error to the commanded correction, which sizes those filters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import GainError
from .discretization import implicit_root
from .measurement import (
    EstimatorModel,
    MeasurementChain,
    MeasurementSetup,
    backward_derivative_weights,
    observer_correction,
    observer_transition,
)

#: |S| below which a limit cycle is accepted as chattering, not instability [rad/s] (the K2
#: term's own chatter bound of :mod:`sfsmc.control.design`).
S_CHATTER = 1e-2
#: The loop must stay stable for Lambda up to this factor beyond the bounds' range.
GAIN_MARGIN = 1.25
#: rho is sampled at this many points of its range, lambda at this many of its.
RHO_POINTS, LAMBDA_POINTS = 9, 5
#: The margin is searched up to this factor beyond the bounds' range (inf past it).
SEARCH = 8.0


@dataclass(frozen=True)
class LawModel:
    """The implicit law's settings the loop depends on (:class:`SFSMC`'s).

    Attributes:
        tde: Order of the time-delay estimate (0, 1, 2).
        tde_gain: Its low-pass gain dt / (dt + tde_filter) (1: none).
        step: The largest share of S one reaching step removes, in (0, 1].
        slope_gain: The low-pass gain dt / (dt + slope_filter) of the estimate's slope, by
            which it is extrapolated over its age (0: none).
    """

    tde: int = 1
    tde_gain: float = 1.0
    step: float = 1.0
    slope_gain: float = 0.0


class _Layout:
    """Named blocks of a state vector."""

    def __init__(self, blocks: Sequence[tuple[str, int]]):
        self.slices, start = {}, 0
        for name, size in blocks:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start

    def split(self, x: np.ndarray) -> dict[str, np.ndarray]:
        return {name: x[s].copy() for name, s in self.slices.items()}

    def join(self, parts: dict[str, np.ndarray]) -> np.ndarray:
        x = np.zeros(self.size)
        for name, s in self.slices.items():
            x[s] = parts[name]
        return x


def _push(history: np.ndarray, value: float) -> np.ndarray:
    """History newest first, ``value`` pushed in front."""
    return np.concatenate([[value], history[:-1]]) if history.size else history


def _matrix_at(
    chain: MeasurementChain,
    estimator: EstimatorModel,
    law: LawModel,
    lam: float,
    rho: float,
    dt: float,
    lag: float = 0.0,
) -> np.ndarray:
    """The linearised loop's transition matrix for one joint (module docstring)."""
    return _system_at(chain, estimator, law, lam, rho, dt, lag)[0]


def _system_at(
    chain: MeasurementChain,
    estimator: EstimatorModel,
    law: LawModel,
    lam: float,
    rho: float,
    dt: float,
    lag: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The linearised loop for one joint as a system (A, B, C, D) from a position noise w at
    the estimator's input (the encoder reads q + w) to the correction x = h u the law
    commands: state+ = A state + B w, x = C state + D w. Built by stepping the loop once from
    each unit state and from a unit noise.

    Args:
        chain: The chain the law models (its delay and the filters of its predictions).
        estimator: The estimator that runs (for the analysis of a law told something else, as
            the tests do).
        law: The law's estimate, filter and step.
        lam: The eigenvalue of Lambda (the plant's answer to a commanded acceleration).
        rho: S+ / s_now of the reaching step, in [0, 1).
        dt: The sampling period h [s].
    """
    h = float(dt)
    b, a, q_coef = (
        chain.expected_numerator,
        np.asarray(chain.denominator),
        chain.predictor_numerator,
    )
    kept = chain.history_length()
    na = a.size
    order = estimator.order if estimator.kind == "differentiator" else 1
    weights = backward_derivative_weights(order) if estimator.kind == "differentiator" else None
    if estimator.kind == "observer":
        transition = observer_transition(h, estimator.resonance)  # 3 or 5 states, as its gains
        correction_gains = observer_correction(estimator.gains, h)
    layout = _Layout(
        [
            ("plant", 2),  # q, v
            ("positions", max(order, 1)),  # past measured positions, newest first
            ("filter", 1 if estimator.kind == "filtered" else 0),  # its output
            # q_hat, v_hat, d_hat (and a resonant mode's r1, r2)
            ("observer", len(estimator.gains) if estimator.kind == "observer" else 0),
            ("applied", 1),  # x of the last sample (the observer's known input)
            ("actuator", 1 if lag > 0 else 0),  # the correction the lagged actuator applies now
            ("line", chain.delay),  # the delay line of measured velocities, newest first
            ("law", 3),  # E (expected measurement), D (the estimate's state), its slope
            ("corrections", kept),
            ("expected", na),
            ("predicted", na),
        ]
    )

    def step(state: np.ndarray, noise: float = 0.0) -> tuple[np.ndarray, float]:
        s = layout.split(state)
        q, v = s["plant"]
        read = q + noise  # what the encoder gives; the plant moves with q
        past = s["positions"]
        # the estimator at this sample, on the position and velocity of now
        if estimator.kind == "exact":
            measured = v
        elif estimator.kind == "difference":
            measured = (read - past[0]) / h
        elif estimator.kind == "filtered":
            raw = (read - past[0]) / h
            s["filter"][0] = s["filter"][0] + estimator.alpha * (raw - s["filter"][0])
            measured = s["filter"][0]
        elif estimator.kind == "differentiator":
            window = np.concatenate([[read], past[:order]])
            measured = float(weights @ window) / h
        elif estimator.kind == "observer":
            # observer_step's equations (sfsmc.simulation.observer), the mode's too
            x = s["observer"]
            predicted = transition @ x + np.r_[0.5 * h * h, h, np.zeros(x.size - 2)] * (
                s["applied"][0] / h
            )
            innovation = read - predicted[0]
            s["observer"] = predicted + correction_gains * innovation
            measured = s["observer"][1]
        else:
            raise GainError(f"estimator {estimator.kind!r} has no loop model")
        s["positions"] = _push(past, read)
        if chain.delay:
            seen = s["line"][-1]
            s["line"] = _push(s["line"], measured)
        else:
            seen = measured
        # the law (sfsmc_implicit_torque), one joint
        expected, d_state, slope = s["law"]
        slope = slope if law.slope_gain else 0.0  # without one, not a state (no eigenvalue 1)
        estimate = 0.0
        if law.tde:
            d_hat = seen - expected
            d_hat = d_state + law.tde_gain * (d_hat - d_state)
            estimate = d_hat if law.tde == 1 else 2.0 * d_hat - d_state
            if law.slope_gain:
                slope = slope + law.slope_gain * ((d_hat - d_state) - slope)
                estimate = d_hat + chain.age * slope
            d_state = d_hat
        if law.tde and law.slope_gain:
            s_now = seen + (s["predicted"][0] + chain.lag * d_state if q_coef.size else 0.0)
            s_now += chain.slope_predictor * slope
        else:
            s_now = seen + (s["predicted"][0] + chain.lag * estimate if q_coef.size else 0.0)
        correction = (rho - 1.0) * s_now - estimate  # h u = S+ - s_now - d_hat
        corrections = _push(s["corrections"], correction)
        y_expected = float(b @ corrections[: b.size]) - float(a[1:] @ s["expected"][: na - 1])
        y_predicted = (
            float(q_coef @ corrections[: q_coef.size]) - float(a[1:] @ s["predicted"][: na - 1])
            if q_coef.size
            else 0.0
        )
        s["law"] = np.array([seen + y_expected, d_state, slope])
        s["corrections"] = corrections
        s["expected"] = _push(s["expected"], y_expected) if na > 1 else np.array([y_expected])
        s["predicted"] = _push(s["predicted"], y_predicted) if na > 1 else np.array([y_predicted])
        # the plant under the held correction, through a first-order actuator of time constant
        # T if there is one: applied(t) = x + (z - x) exp(-t / T) from z, the last applied
        if lag > 0:
            z = s["actuator"][0]
            decay = math.exp(-h / lag)
            c = lag / h * (1.0 - decay)  # the applied correction's mean: x + (z - x) c
            mean = correction + (z - correction) * c
            shift = correction * h / 2 + (z - correction) * lag * (1.0 - c)
            s["plant"] = np.array([q + h * v + lam * shift, v + lam * mean])
            s["actuator"] = np.array([correction + (z - correction) * decay])
        else:
            s["plant"] = np.array([q + h * v + 0.5 * h * lam * correction, v + lam * correction])
        s["applied"] = np.array([correction])
        return layout.join(s), correction

    columns = [step(e) for e in np.eye(layout.size)]
    matrix = np.column_stack([c[0] for c in columns])
    output = np.array([c[1] for c in columns])
    noise_in, noise_out = step(np.zeros(layout.size), 1.0)
    # Shifting every position (q, the past ones, q_hat) by one constant changes nothing the law
    # sees: an eigenvalue 1 that is not the loop's. Change basis to that shift and drop it.
    shift = np.zeros(layout.size)
    shift[layout.slices["plant"].start] = 1.0  # q
    shift[layout.slices["positions"]] = 1.0
    if estimator.kind == "observer":
        shift[layout.slices["observer"].start] = 1.0  # q_hat
    first = layout.slices["plant"].start
    basis = np.eye(layout.size)
    basis[:, first] = shift
    reduced = np.linalg.solve(basis, matrix @ basis)
    keep = np.arange(layout.size) != first
    noise_reduced = np.linalg.solve(basis, noise_in)
    return (
        reduced[np.ix_(keep, keep)],
        noise_reduced[keep],
        (output @ basis)[keep],  # the shift is invisible to the law: its column is 0
        float(noise_out),
    )


@dataclass(frozen=True)
class LoopMatrices:
    """The loop's matrix is bilinear in (lambda, rho): A = A0 + rho A_rho + lambda A_lambda +
    lambda rho A_both (rho enters the correction, lambda multiplies it in the plant); four
    matrices built once give it at any (lambda, rho) for the cost of a sum."""

    base: np.ndarray
    rho: np.ndarray
    lam: np.ndarray
    both: np.ndarray

    def at(self, lam: float, rho: float) -> np.ndarray:
        return self.base + rho * self.rho + lam * (self.lam + rho * self.both)


def loop_matrices(
    chain: MeasurementChain, estimator: EstimatorModel, law: LawModel, dt: float, lag: float = 0.0
) -> LoopMatrices:
    """:class:`LoopMatrices` of one joint's linearised loop (module docstring); ``lag``: the
    time constant of a first-order actuator between the command and the plant [s]."""
    a00 = _matrix_at(chain, estimator, law, 0.0, 0.0, dt, lag)
    a01 = _matrix_at(chain, estimator, law, 0.0, 1.0, dt, lag)
    a10 = _matrix_at(chain, estimator, law, 1.0, 0.0, dt, lag)
    a11 = _matrix_at(chain, estimator, law, 1.0, 1.0, dt, lag)
    return LoopMatrices(a00, a01 - a00, a10 - a00, a11 - a10 - a01 + a00)


def loop_matrix(
    chain: MeasurementChain,
    estimator: EstimatorModel,
    law: LawModel,
    lam: float,
    rho: float,
    dt: float,
    lag: float = 0.0,
) -> np.ndarray:
    """The linearised loop's transition matrix for one joint at (lambda, rho) (module
    docstring): the state's next value is ``matrix @ state``."""
    return _matrix_at(chain, estimator, law, lam, rho, dt, lag)


def spectral_radius(matrix: np.ndarray) -> float:
    """max |eigenvalue| of a transition matrix."""
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def reaching_ratio_range(
    k1: Sequence[float],
    k2: Sequence[float],
    nu1: float,
    nu2: float,
    rho_w: Sequence[float],
    tanh: bool,
    dt: float,
    s_high: Sequence[float],
    *,
    w: float | None = None,
    scale: float = 1.0,
) -> tuple[float, float]:
    """(min, max) over the joints of rho = S+ / s_now, the reaching step's ratio (the implicit
    root of the law's own reaching law, :func:`implicit_root`, gains as the kernel scales them).

    The max is over |s_now| in [S_CHATTER, s_high] with no robust gain. The min is 0 where the
    step can be deadbeat beyond the chattering band: the set-valued sign (S+ = 0 for
    |s_now| <= h w) and a robust gain measured from the estimate's residual (``w`` None), which
    grows with any oscillation and widens that band; with eq 44's gain ``w`` (fixed by the
    bounds) and tanh switching, the min over |s_now| >= S_CHATTER.
    """

    def ratios(j: int, gain: float) -> list[float]:
        grid = np.geomspace(S_CHATTER, max(s_high[j], 2 * S_CHATTER), 64)
        return [
            implicit_root(s, dt, dt * gain, k1[j] / scale, nu1, k2[j] / scale, nu2, rho_w[j], tanh)
            / s
            for s in grid
        ]

    high = max(max(ratios(j, 0.0)) for j in range(len(k1)))
    deadbeat = w is None or not tanh
    low = 0.0 if deadbeat else min(min(ratios(j, w)) for j in range(len(k1)))
    return low, min(max(high, low), 1.0)


@dataclass(frozen=True)
class LoopAnalysis:
    """The sampled loop's stability over the bounds' lambda range and the law's rho range.

    Attributes:
        radius: The largest spectral radius found (< 1: the linearised loop contracts).
        worst: (lambda, rho) where it is found.
        lambda_range: [lambda_min, lambda_max] of Lambda from the bounds.
        rho_range: [rho_min, rho_max] of the reaching step (:func:`reaching_ratio_range`).
        lambda_stable: The largest interval around lambda_range the loop stays stable on.
        margin: min(lambda_stable[1] / lambda_max, lambda_min / lambda_stable[0]): how far Lambda
            may move beyond the bounds before the loop goes unstable (inf: stable :data:`SEARCH`
            times beyond).
        law: The settings analysed.
        estimator: The estimator analysed.
        chain: The chain the law models.
    """

    radius: float
    worst: tuple[float, float]
    lambda_range: tuple[float, float]
    rho_range: tuple[float, float]
    lambda_stable: tuple[float, float]
    margin: float
    law: LawModel
    estimator: EstimatorModel
    chain: MeasurementChain = field(repr=False)

    @property
    def stable(self) -> bool:
        return self.radius < 1.0

    @property
    def accepted(self) -> bool:
        """Stable over the ranges, with at least :data:`GAIN_MARGIN` of margin."""
        return self.stable and self.margin >= GAIN_MARGIN

    def to_dict(self) -> dict:
        return {
            "radius": self.radius,
            "worst_lambda_rho": list(self.worst),
            "lambda_range": list(self.lambda_range),
            "rho_range": list(self.rho_range),
            "lambda_stable": list(self.lambda_stable),
            "margin": self.margin,
            "required_margin": GAIN_MARGIN,
            "accepted": self.accepted,
            "tde": self.law.tde,
            "tde_gain": self.law.tde_gain,
            "step": self.law.step,
            "slope_gain": self.law.slope_gain,
            "estimator": self.estimator.kind,
            "chain": self.chain.to_dict(),
        }


def _worst(
    matrices: LoopMatrices, lambdas: np.ndarray, rhos: np.ndarray
) -> tuple[float, tuple[float, float]]:
    radius, where = -1.0, (math.nan, math.nan)
    for lam in lambdas:
        for rho in rhos:
            r = spectral_radius(matrices.at(lam, rho))
            if r > radius:
                radius, where = r, (float(lam), float(rho))
    return radius, where


def analyse(
    chain: MeasurementChain,
    estimator: EstimatorModel,
    law: LawModel,
    lambda_range: tuple[float, float],
    rho_range: tuple[float, float],
    dt: float,
    lag: float = 0.0,
) -> LoopAnalysis:
    """The loop's worst spectral radius over the ranges, and its margin in lambda; ``lag``:
    a first-order actuator's time constant [s] (``[plant] actuator_lag``)."""
    lo, hi = float(lambda_range[0]), float(lambda_range[1])
    if not (0 < lo <= hi and math.isfinite(hi)):
        raise GainError(f"lambda range [{lo}, {hi}] must be finite and > 0")
    rhos = np.linspace(rho_range[0], rho_range[1], RHO_POINTS)
    lambdas = np.linspace(lo, hi, LAMBDA_POINTS) if hi > lo else np.array([lo])
    matrices = loop_matrices(chain, estimator, law, dt, lag)
    radius, worst = _worst(matrices, lambdas, rhos)

    def stable_at(lam: float) -> bool:
        return _worst(matrices, np.array([lam]), rhos)[0] < 1.0

    def edge(inside: float, outside: float) -> float:
        """The last stable lambda from ``inside`` towards ``outside`` (bisection in log)."""
        if stable_at(outside):
            return outside
        for _ in range(16):
            middle = math.sqrt(inside * outside)
            inside, outside = (middle, outside) if stable_at(middle) else (inside, middle)
        return inside

    if radius < 1.0:
        top, bottom = edge(hi, hi * SEARCH), edge(lo, lo / SEARCH)
        up = math.inf if top >= hi * SEARCH else top / hi
        down = math.inf if bottom <= lo / SEARCH else lo / bottom
        margin = min(up, down)
    else:
        top = bottom = math.nan
        margin = 0.0
    return LoopAnalysis(
        radius=radius,
        worst=worst,
        lambda_range=(lo, hi),
        rho_range=(float(rho_range[0]), float(rho_range[1])),
        lambda_stable=(bottom, top),
        margin=margin,
        law=law,
        estimator=estimator,
        chain=chain,
    )


def noise_gain(
    chain: MeasurementChain,
    estimator: EstimatorModel,
    law: LawModel,
    lambda_range: tuple[float, float],
    rho_range: tuple[float, float],
    dt: float,
    lag: float = 0.0,
) -> float:
    """The standard deviation of the correction x = h u [rad/s] per unit standard deviation of
    white position noise at the encoder [rad], the worst of the ranges' ends (inf where the
    loop is unstable): the H2 norm of the linearised loop (:func:`_system_at`) from the noise
    to the command, from the discrete Lyapunov equation P = A P A^T + B B^T.

    The torque noise of joint i is about M_hat_ii x / h times the encoder's noise. Only the
    noise through the velocity estimate is modelled (the e-part of eq 36 is slow): an exact
    velocity has none.
    """
    from scipy.linalg import solve_discrete_lyapunov

    worst = 0.0
    for lam in {float(lambda_range[0]), float(lambda_range[1])}:
        for rho in {float(rho_range[0]), float(rho_range[1])}:
            a, b, c, d = _system_at(chain, estimator, law, lam, rho, dt, lag)
            if a.size == 0:
                worst = max(worst, abs(d))
                continue
            if spectral_radius(a) >= 1.0:
                return math.inf
            p = solve_discrete_lyapunov(a, np.outer(b, b))
            worst = max(worst, math.sqrt(max(float(c @ p @ c) + d * d, 0.0)))
    return worst


#: Time constants [s] the design tries for the estimate's low-pass, beyond the preferred one.
FILTERS = (0.002, 0.005, 0.01, 0.02, 0.05)
#: Time constants [s] of the low-pass on the estimate's slope the design tries, shortest first
#: (readings item 38): the slope's own lag T leaves S off by about age h T times the
#: disturbance's curvature, the noise it passes grows as T shrinks.
SLOPE_FILTERS = (0.01, 0.02, 0.05)
#: Under position noise the slope's filter is the shortest that raises the loop's noise gain
#: (:func:`noise_gain`, the raw estimate's) by at most this share.
SLOPE_NOISE_SHARE = 0.05


def slope_filter_for(
    setup: MeasurementSetup,
    dt: float,
    lambda_range: tuple[float, float],
    rho_range: tuple[float, float],
    *,
    tde: int = 1,
    lag: float = 0.0,
) -> float:
    """The low-pass time constant [s] of the estimate's slope by which the implicit law
    extrapolates its estimate over its age (readings item 38); 0 (none) for exact
    measurements or another order than tde = 1.

    Behind real measurements the estimate d_hat is the lumped uncertainty of ``age`` = lag + 1
    samples ago; held, a disturbance of rate delta' leaves S about h^2 delta' (age / (1 - rho)
    + lag age / 2) off the surface (a light wrist under eq 72: 4000 rad/s^2 at 1 rad/s). The
    slope removes that, at the cost of the noise it passes: without position noise the
    shortest of :data:`SLOPE_FILTERS`, with it the shortest that raises the noise gain of the
    raw estimate's loop (at the top of the rho range, as :func:`noise_filters`) by at most
    :data:`SLOPE_NOISE_SHARE`.
    """
    if setup.is_exact or tde != 1:
        return 0.0
    if setup.position_std <= 0:
        return SLOPE_FILTERS[0]
    top = (rho_range[1], rho_range[1])
    estimators, base = set(setup.joint_estimators(dt)), setup.chain(dt)

    def shortest(estimator: EstimatorModel) -> float:
        chain = base.for_estimator(estimator, dt)
        raw = law_model(tde, 0.0, 1.0, dt)
        plain = noise_gain(chain, estimator, raw, lambda_range, top, dt, lag)
        for f in SLOPE_FILTERS:
            slope = law_model(tde, 0.0, 1.0, dt, f)
            if (
                noise_gain(chain, estimator, slope, lambda_range, top, dt, lag)
                <= (1.0 + SLOPE_NOISE_SHARE) * plain
            ):
                return f
        return SLOPE_FILTERS[-1]

    # one filter for every joint: the longest any joint's estimator needs
    return max(shortest(e) for e in sorted(estimators, key=lambda e: e.gains))


#: Reaching steps the design tries, largest first.
STEPS = (1.0, 0.5, 0.25)
#: Under noisy or quantized positions each joint's estimate filter is the shortest whose torque
#: noise (its standard deviation, :func:`noise_gain`) stays within this share of the joint's
#: effort limit: 3 sigma of noise then uses under 40 % of the box (UR5's shoulder: 5 ms; a 1e-4
#: kg m^2 wrist: none).
NOISE_SHARE = 0.125
#: The filter [s] of a noisy joint without an effort limit (no budget to measure against).
NOISY_TDE_FILTER = 0.02


def format_filters(filters: Sequence[float]) -> str:
    """``5 ms`` when every joint has one filter, ``[5, 5, 0.0] ms`` per joint otherwise."""
    values = [f * 1e3 for f in filters]
    if len(set(values)) == 1:
        return f"{values[0]:g} ms"
    return "[" + ", ".join(f"{v:g}" for v in values) + "] ms"


@dataclass(frozen=True)
class LoopChoice:
    """What the design chose for the sampled loop, and why.

    Attributes:
        analysis: The loop analysed with the chosen settings (the joints' worst filter).
        tde_filter: The estimate's low-pass time constant per joint [s].
        step: The reaching step's largest share of S.
        reason: One line: what was chosen and why.
        tried: How many settings were analysed.
        slope_filter: The estimate's slope filter [s] (0: the estimate held, not extrapolated).
    """

    analysis: LoopAnalysis
    tde_filter: tuple[float, ...]
    step: float
    reason: str
    tried: int
    slope_filter: float = 0.0

    def to_dict(self) -> dict:
        return {
            **self.analysis.to_dict(),
            "tde_filter": list(self.tde_filter),
            "slope_filter": self.slope_filter,
            "reason": self.reason,
            "tried": self.tried,
        }


def _distinct(
    filters: Sequence[float], estimators: Sequence[EstimatorModel]
) -> list[tuple[float, EstimatorModel]]:
    """The distinct (filter, estimator) pairs of the joints, in a fixed order (one joint's
    loop each: a joint differs from another only in these)."""
    if len(filters) == 1 and len(estimators) > 1:
        filters = tuple(filters) * len(estimators)
    if len(estimators) == 1 and len(filters) > 1:
        estimators = tuple(estimators) * len(filters)
    pairs = dict.fromkeys(zip(filters, estimators, strict=True))
    return sorted(pairs, key=lambda pair: (pair[0], pair[1].gains))


def law_model(
    tde: int, tde_filter: float, step: float, dt: float, slope_filter: float = 0.0
) -> LawModel:
    """The law's loop settings: the estimate's order, its filter [s] as a gain, the step, the
    slope's filter [s] as a gain (0: no extrapolation)."""
    return LawModel(
        tde=tde,
        tde_gain=1.0 if tde_filter == 0 else dt / (dt + tde_filter),
        step=step,
        slope_gain=0.0 if slope_filter == 0 else dt / (dt + slope_filter),
    )


def noise_filters(
    setup: MeasurementSetup,
    dt: float,
    lambda_range: tuple[float, float],
    rho_range: tuple[float, float],
    joint_inertia: Sequence[float],
    effort: Sequence[float],
    *,
    tde: int = 1,
    floor: float = 0.0,
    lag: float = 0.0,
) -> tuple[float, ...]:
    """Each joint's estimate filter under the setup's position noise [s]: the shortest of
    ``floor`` and :data:`FILTERS` above it whose torque noise, M_hat_ii,max sigma_q g / h with
    g the loop's :func:`noise_gain`, is at most :data:`NOISE_SHARE` of the joint's effort limit
    (the slowest when none is; :data:`NOISY_TDE_FILTER` without a limit); ``floor`` for
    every joint without noise. For Levant's differentiator also 3 sigma of the acceleration
    noise the estimate puts on the joint, sigma_q g / h, within its gain L (it follows
    accelerations up to L only, and a joint moved faster loses its sliding mode: UR5's wrist_3
    at 0 ms had 255 rad/s^2 of noise against L = 72 and diverged); without a resolved L,
    :data:`NOISY_TDE_FILTER` on every joint. The one 20 ms filter this replaced left xArm7's
    1e-4 kg m^2 wrist, whose L (5000 rad/s^2, the disturbance it must follow) allows none,
    0.3 rad off its reference.

    g is taken at the top of the reaching step's rho range, where the loop spends its time
    while tracking (at rho = 0, deadbeat, it is 4 to 20 times larger; the budget is calibrated
    against simulation in the tests). The filter is a trade: a light wrist (1e-4 kg m^2) needs
    the raw estimate to cancel a disturbance of 4000 rad/s^2, a heavy shoulder saturates on
    the noise without a filter (readings item 35).

    Args:
        joint_inertia: max over q of M_hat_ii(q) per joint [kg m^2 or kg].
        effort: The effort limits [N m or N] (inf: none).
        floor: The shortest filter the estimator allows [s] (a filtered velocity's lag).
    """
    n = len(joint_inertia)
    if setup.position_std <= 0:
        return (float(floor),) * n
    gain = setup.differentiator_gain if setup.velocity == "differentiator" else None
    if setup.velocity == "differentiator" and gain is None:
        # Levant's differentiator follows accelerations up to its gain L only; the raw estimate's
        # torque noise moves a light joint faster than that (UR5's wrist_3 at 0 ms: 255 rad/s^2
        # of noise against L = 72) and it loses its sliding mode: the run diverged. Without L,
        # one filter long enough for every joint
        return (max(float(floor), NOISY_TDE_FILTER),) * n
    lipschitz = np.broadcast_to(np.asarray(gain if gain is not None else np.inf, float), (n,))
    chain, estimators = setup.chain(dt), setup.estimators(dt, n)
    top = (rho_range[1], rho_range[1])
    candidates = [float(floor)] + [f for f in FILTERS if f > floor]
    gains: dict[tuple[float, EstimatorModel], float] = {}

    def torque_std(f: float, inertia: float, estimator: EstimatorModel) -> float:
        if (f, estimator) not in gains:
            law = law_model(tde, f, 1.0, dt)
            gains[f, estimator] = noise_gain(chain, estimator, law, lambda_range, top, dt, lag)
        return inertia * setup.position_std * gains[f, estimator] / dt

    def fits(f: float, inertia: float, limit: float, estimator: EstimatorModel, L: float) -> bool:
        torque = torque_std(f, inertia, estimator)
        # Levant's differentiator: the acceleration noise the estimate puts on the joint
        # (torque noise over its inertia, sigma_q g / h) within a third of its gain L, so
        # that 3 sigma of it stays on the differentiator's sliding set
        return torque <= NOISE_SHARE * limit and 3.0 * torque / inertia <= L

    chosen = []
    for inertia, limit, estimator, L in zip(
        joint_inertia, effort, estimators, lipschitz, strict=True
    ):
        if not math.isfinite(limit):
            chosen.append(max(float(floor), NOISY_TDE_FILTER))
            continue
        fitting = (f for f in candidates if fits(f, inertia, limit, estimator, L))
        chosen.append(next(fitting, candidates[-1]))
    return tuple(chosen)


def choose_loop(
    setup: MeasurementSetup,
    dt: float,
    lambda_range: tuple[float, float],
    rho_range: tuple[float, float],
    *,
    tde: int = 1,
    preferred_filter: float | Sequence[float] = 0.0,
    tde_filter: float | Sequence[float] | None = None,
    step: float | None = None,
    lag: float = 0.0,
    joints: int | None = None,
    slope_filter: float = 0.0,
) -> LoopChoice | None:
    """The first filters, in order of preference, under which a loop is
    :attr:`LoopAnalysis.accepted`: the preferred (or pinned) estimate filters, then every
    joint's filter raised to at least each of :data:`FILTERS` in turn; None when none is. With
    them, exact positions take the first accepted reaching step of :data:`STEPS` (the full
    one if it is); under position noise (or quantization), the accepted step with the
    smallest :func:`noise_gain`, the largest on a tie. A smaller step passes less of the
    encoder's noise into the command (its correction takes at most that share of S a sample),
    and on the light wrists less of a fast disturbance the estimate follows a sample late:
    measured, it lowers the default cases' tracking error, chattering and velocity error on
    UR5, Panda, Z1 and xArm7 behind 0 to 2 samples, with T_max unchanged (readings item 35).

    The linearised loop is one joint's (module docstring); with filters that differ between the
    joints, every distinct filter's loop must be accepted over the whole lambda range, and the
    worst is reported: the coupling of joints with different filters through Lambda is left
    out (readings item 35).

    Args:
        setup: The measurement setup (its chain and estimator).
        lambda_range: Lambda's eigenvalue range from the bounds.
        rho_range: The reaching step's rho range from the gains at the full step
            (:func:`reaching_ratio_range`); a step s raises its lower end to 1 - s.
        tde: The estimate's order.
        preferred_filter: Where the filter search starts [s], one or per joint
            (:func:`noise_filters`).
        tde_filter, step: Pinned by the user ([controller]): not searched.
        lag: A first-order actuator's time constant [s] the plant puts behind the command.
        joints: The number of joints (for scalar filters; default: the filters' length or 1).
    """

    def per_joint(value: float | Sequence[float]) -> tuple[float, ...]:
        if isinstance(value, int | float):
            return (float(value),) * (joints or 1)
        return tuple(float(v) for v in value)

    estimators = setup.joint_estimators(dt)  # one, or per joint (broadcast by _distinct)
    chain = setup.chain(dt)
    chains = {e: chain.for_estimator(e, dt) for e in estimators}  # each joint's ramp bias

    if tde_filter is not None:
        filter_sets = [per_joint(tde_filter)]
    else:
        preferred = per_joint(preferred_filter)
        filter_sets = [preferred]
        for f in FILTERS:
            raised = tuple(max(p, f) for p in preferred)
            if raised != filter_sets[-1]:
                filter_sets.append(raised)
    steps = [step] if step is not None else list(STEPS)
    slopes = [slope_filter, 0.0] if slope_filter > 0 and tde == 1 else [0.0]
    noisy = setup.position_std > 0.0
    tried = 0
    first: LoopAnalysis | None = None
    for filters in filter_sets:
        pairs = _distinct(filters, estimators)
        accepted = []  # (noise gain, step, slope, worst analysis), in order of preference
        for s in steps:
            rhos = (max(rho_range[0], 1.0 - s), rho_range[1])
            for slope in slopes:
                laws = [law_model(tde, f, s, dt, slope) for f, _ in pairs]
                analyses = [
                    analyse(chains[e], e, law, lambda_range, rhos, dt, lag)
                    for (_, e), law in zip(pairs, laws, strict=True)
                ]
                tried += 1
                worst = max(analyses, key=lambda a: (not a.accepted, a.radius))
                first = first or worst
                if all(a.accepted for a in analyses):
                    gain = 0.0
                    if noisy:
                        gain = max(
                            noise_gain(chains[e], e, law, lambda_range, rhos, dt, lag)
                            for (_, e), law in zip(pairs, laws, strict=True)
                        )
                    accepted.append((gain, s, slope, worst))
                    break  # this step's first accepted slope
            if accepted and not noisy:
                break  # exact positions: the first accepted setting, the largest step
        if not accepted:
            continue
        gain, s, slope, worst = min(accepted, key=lambda a: a[0]) if noisy else accepted[0]
        if tried == 1:
            why = "as designed"
        elif noisy and gain < accepted[0][0]:  # a smaller step than the first accepted
            gains = ", ".join(f"{a[1]:g}: {a[0]:.3g}" for a in accepted)
            why = (
                f"the accepted reaching step with the smallest noise gain, rad/s of correction "
                f"per rad of encoder noise ({gains})"
            )
        else:
            why = (
                f"the first of {tried} settings tried whose loop contracts with margin "
                f">= {GAIN_MARGIN:g} (the default's: radius {first.radius:.4f}, margin "
                f"{first.margin:.3g})"
            )
        if tde_filter is None and len(set(filters)) > 1:
            why += (
                f"; filters per joint from the position noise, torque noise <= "
                f"{NOISE_SHARE:g} of each effort limit"
            )
            if setup.velocity == "differentiator":
                why += " and 3 sigma of acceleration noise <= the differentiator's L"
        return LoopChoice(worst, filters, s, why, tried, slope)
    return None
