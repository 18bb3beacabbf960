"""Bounds the SFSMC design needs, estimated by sampling the robot's joint space.

* Inertia bounds (eqs 25-28): gamma1 = min and gamma2 = max over q of the eigenvalues of
  M^-1(q) (the reading of eq 26 in readings items 0 and 1), i.e. 1/max lambda_max(M) and
  1/min lambda_min(M); then M0 = 2/(gamma1 + gamma2) I (eq 25) and
  sigma = (gamma2 - gamma1)/(gamma2 + gamma1) (eq 28).
* Uncertainty bounds (eq 29, readings item 9): from rho = -E(tau - C qd - g + d) - dC qd - dg + d,
  ``a0 = sigma (G_M + d_M) + G_m + d_M`` and ``a1 = sigma C_M + C_m`` with G_M = max ||g||,
  G_m = max ||g - g0||, C_M = max ||C(q, u)||, C_m = max ||C(q, u) - C0(q, u)|| over q and
  unit u (eqs 2, 4), true model against nominal.

Sampling: scrambled Sobol points (scipy.stats.qmc) within the joint limits (a continuous
joint over one turn, a revolute range wider than a turn cut to one turn). A joint attached
directly to the fixed base cannot change M(q) (the whole arm turns rigidly about it), so it is
held at 0 for the inertia search, which shrinks the sampled space by one dimension. The extreme
samples are then refined locally (scipy.optimize, within the limits) and the report says how far
that moved them. Every estimate is a sampled maximum, so it can only under-estimate the true
supremum; the refinement and :func:`sfsmc.model.bounds` tests against denser searches measure by how
much.

Every estimate is computed once per (robot, samples, seed) and kept for as long as the
:class:`~sfsmc.model.robot.Robot` lives (the life of a command): a scenario with three variants, or
``bound`` and ``track`` in one process, sample once. The inertia bounds and the model-error
bounds read the same CRBA samples of the true model.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import math
import time
import weakref
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from typing import Any, TypeVar

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits

from ..exceptions import BoundsError, ScenarioError, check_interrupt
from .robot import Robot

#: Joint-space samples of the bounds that are not searched to convergence (eq 29's, C, g).
DEFAULT_SAMPLES = 4096

#: Convergence of the inertia extremes: first round's points and starts, doubled each round.
FIRST_SAMPLES = 1024
FIRST_STARTS = 8
MAX_ROUNDS = 8
#: Stop when both extremes move by less than this over a round (relative).
DEFAULT_TOLERANCE = 1e-4
#: Stop starting rounds after this much time [s] (each round costs about twice the last).
DEFAULT_BUDGET = 10.0
#: Local refinements from each end with a fixed number of samples.
FIXED_STARTS = 4

#: lambda_min(M) / lambda_max(M) below this is a singular inertia matrix (a massless chain).
SINGULAR_RATIO = 1e-10

Value = TypeVar("Value")

#: Estimates already made, per robot (weakly held: they go with the robot).
_CACHE: weakref.WeakKeyDictionary[Robot, dict[tuple[Any, ...], Any]] = weakref.WeakKeyDictionary()


def _cached(robot: Robot, key: tuple[Any, ...], compute: Callable[[], Value]) -> Value:
    """``compute()`` once per robot and key."""
    store = _CACHE.setdefault(robot, {})
    if key not in store:
        store[key] = compute()
    return store[key]


@dataclass(frozen=True)
class InertiaBounds:
    """Extremes of the inertia matrix's eigenvalues and the constants built from them.

    Attributes:
        lambda_min, lambda_max: min over q of lambda_min(M(q)), max of lambda_max(M(q)) [kg m^2].
        q_lambda_min, q_lambda_max: Joint positions where they were found.
        gamma1, gamma2: 1/lambda_max and 1/lambda_min, the bounds of eq 26 [1/(kg m^2)].
        m0: Scalar of M0 = m0 I, eq 25 [kg m^2].
        sigma: Bound on ||E|| of eq 28.
        sampled_lambda_min, sampled_lambda_max: The extremes before local refinement.
        samples, seed: How the joint space was sampled (the last round's points).
        starts: Local refinements from each end (the last round's).
        rounds: Rounds of sampling and refinement (points and starts doubled each round).
        last_change: Relative change of (lambda_min, lambda_max) over the last round (NaN
            after one round).
        converged: The last change is below the tolerance (always False for one round).
        seconds: Wall time of the estimate [s].
    """

    lambda_min: float
    lambda_max: float
    q_lambda_min: tuple[float, ...]
    q_lambda_max: tuple[float, ...]
    sampled_lambda_min: float
    sampled_lambda_max: float
    samples: int
    seed: int
    starts: int = 0
    rounds: int = 1
    last_change: tuple[float, float] = (math.nan, math.nan)
    converged: bool = False
    seconds: float = 0.0

    @property
    def gamma1(self) -> float:
        return 1.0 / self.lambda_max

    @property
    def gamma2(self) -> float:
        return 1.0 / self.lambda_min

    @property
    def m0(self) -> float:
        return 2.0 / (self.gamma1 + self.gamma2)

    @property
    def sigma(self) -> float:
        return (self.gamma2 - self.gamma1) / (self.gamma2 + self.gamma1)

    @property
    def amplification(self) -> float:
        """The factor 1/(1 - sigma) on the switching gain of eq 44."""
        return 1.0 / (1.0 - self.sigma)

    @property
    def refinement(self) -> tuple[float, float]:
        """Relative change of (lambda_min, lambda_max) made by the local refinement."""
        return (
            (self.sampled_lambda_min - self.lambda_min) / self.sampled_lambda_min,
            (self.lambda_max - self.sampled_lambda_max) / self.sampled_lambda_max,
        )

    def to_dict(self) -> dict:
        out = asdict(self)
        out.update(
            gamma1=self.gamma1,
            gamma2=self.gamma2,
            m0=self.m0,
            sigma=self.sigma,
            amplification=self.amplification,
            refinement=list(self.refinement),
        )
        return out


@dataclass(frozen=True)
class UncertaintyBounds:
    """Sampled bounds of eqs 2 and 4 and the a0, a1 of eq 29 they give (readings item 9).

    Units: G_M, G_m, d_M, a0 [N m]; C_M, C_m [N m s / rad]; a1 [N m s^2 / rad^2].
    """

    G_M: float
    G_m: float
    C_M: float
    C_m: float
    d_M: float
    sigma: float
    samples: int
    seed: int

    @property
    def a0(self) -> float:
        return self.sigma * (self.G_M + self.d_M) + self.G_m + self.d_M

    @property
    def a1(self) -> float:
        return self.sigma * self.C_M + self.C_m

    def to_dict(self) -> dict:
        out = asdict(self)
        out.update(a0=self.a0, a1=self.a1)
        return out


def sampling_box(robot: Robot, include_base_joints: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of the sampled joint space [rad or m], length nv.

    Revolute ranges wider than one turn are cut to one turn (M, C and g are 2 pi periodic);
    base joints are pinned to 0 (clipped into limits) unless ``include_base_joints``.
    """
    lower, upper = robot.lower.copy(), robot.upper.copy()
    for i, joint in enumerate(robot.joints):
        if joint.kind != "prismatic" and upper[i] - lower[i] > 2 * math.pi:
            upper[i] = lower[i] + 2 * math.pi
        if joint.attached_to_base and not include_base_joints:
            lower[i] = upper[i] = float(np.clip(0.0, robot.lower[i], robot.upper[i]))
    return lower, upper


def _sobol(lower: np.ndarray, upper: np.ndarray, samples: int, seed: int) -> np.ndarray:
    """``samples`` scrambled Sobol points in the box (fixed coordinates held)."""
    from scipy.stats import qmc  # 0.7 s to import: only the sampling needs it

    free = upper > lower
    points = np.repeat(lower[None, :], samples, axis=0)
    if free.any():
        sampler = qmc.Sobol(d=int(free.sum()), scramble=True, seed=seed)
        m = max(1, math.ceil(math.log2(samples)))
        unit = sampler.random_base2(m)[:samples]
        points[:, free] = qmc.scale(unit, lower[free], upper[free])
    return points


#: Called with (samples done, samples in this pass, what) while the bounds are sampled.
SamplingProgress = Callable[[int, int, str], None]

_PROGRESS: contextvars.ContextVar[SamplingProgress | None] = contextvars.ContextVar(
    "sfsmc_bounds_progress", default=None
)


@contextlib.contextmanager
def reporting(progress: SamplingProgress | None) -> Iterator[None]:
    """Within the block, the sampling loops report to ``progress`` (the CLI's progress bar)."""
    token = _PROGRESS.set(progress)
    try:
        yield
    finally:
        _PROGRESS.reset(token)


def _report(done: int, total: int, what: str) -> None:
    progress = _PROGRESS.get()
    if done % 256 == 0 or done == total:
        check_interrupt()  # a Ctrl-C swallowed in a finaliser stops the sampling here
        if progress is not None:
            progress(done, total, what)


def _mass_matrices(robot: Robot, qs: np.ndarray, nominal: bool = False) -> np.ndarray:
    """M(q) (symmetric) for each row of ``qs`` by CRBA, shape (len(qs), nv, nv)."""
    model, data = (
        (robot.nominal_model, robot.nominal_data) if nominal else (robot.model, robot.data)
    )
    configs = robot.configuration(qs)
    stack = np.empty((len(qs), robot.nv, robot.nv))
    what = "M_hat(q), nominal model" if nominal else "M(q), true model"
    for k in range(len(qs)):
        stack[k] = pin.crba(model, data, configs[k])
        _report(k + 1, len(qs), what)
    lower = np.tril_indices(robot.nv, -1)  # CRBA fills the upper triangle
    stack[:, lower[0], lower[1]] = stack[:, lower[1], lower[0]]
    return stack


def _eigenvalues(robot: Robot, qs: np.ndarray) -> np.ndarray:
    """Eigenvalues of M(q) for each row of ``qs``, ascending, shape (len(qs), nv)."""
    return np.linalg.eigvalsh(_mass_matrices(robot, qs))


@dataclass(frozen=True, eq=False)
class InertiaSamples:
    """One set of joint-space samples and the true and nominal M(q) there (CRBA).

    Base joints are pinned (they cannot change M(q)); the nominal stack is computed on first
    use. Shared by :func:`estimate_inertia_bounds` and :func:`estimate_model_error_bounds`.
    The robot is held weakly, so the cache that holds these samples never keeps it alive.
    """

    robot_ref: weakref.ref[Robot]
    q: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    seed: int

    @functools.cached_property
    def true(self) -> np.ndarray:
        """M(q) of the true model at every sample, (samples, nv, nv) [kg m^2]."""
        return _mass_matrices(self.robot, self.q)

    @property
    def robot(self) -> Robot:
        robot = self.robot_ref()
        if robot is None:
            raise BoundsError("the robot these samples were taken on no longer exists")
        return robot

    @functools.cached_property
    def nominal(self) -> np.ndarray:
        """M_hat(q) of the nominal model at every sample, (samples, nv, nv) [kg m^2]."""
        return _mass_matrices(self.robot, self.q, nominal=True)

    @functools.cached_property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the true M(q), ascending, (samples, nv) [kg m^2]."""
        return np.linalg.eigvalsh(self.true)


def _snapped(robot: Robot, points: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``points`` with every limited coordinate moved to its nearer limit.

    The extremes of M's eigenvalues often lie on the box's faces and corners (several joints
    at a limit), which quasi-random points never reach; a local search starting inside may
    stay in another basin. These projections, one per point, put candidates on every corner
    with the free (continuous) coordinates still spread.
    """
    limited = (upper > lower) & np.array([j.kind != "continuous" for j in robot.joints])
    middle = 0.5 * (lower + upper)
    snapped = points.copy()
    snapped[:, limited] = np.where(
        points[:, limited] < middle[limited], lower[limited], upper[limited]
    )
    return snapped


def inertia_samples(robot: Robot, samples: int = DEFAULT_SAMPLES, seed: int = 0) -> InertiaSamples:
    """The (cached) joint-space samples of the box with base joints pinned: ``samples``
    scrambled Sobol points, then each projected onto its nearest corner (:func:`_snapped`)."""
    if samples < 1:
        raise BoundsError(f"samples = {samples} must be >= 1")
    check_samples(robot, samples)

    def sample() -> InertiaSamples:
        lower, upper = sampling_box(robot, include_base_joints=False)
        points = _sobol(lower, upper, samples, seed)
        return InertiaSamples(
            weakref.ref(robot),
            np.vstack([points, _snapped(robot, points, lower, upper)]),
            lower,
            upper,
            seed,
        )

    return _cached(robot, ("samples", samples, seed), sample)


def estimate_inertia_bounds(
    robot: Robot,
    samples: int | None = None,
    seed: int = 0,
    refine: bool = True,
    starts: int | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    budget: float = DEFAULT_BUDGET,
) -> InertiaBounds:
    """lambda_min(M(q)) and lambda_max(M(q)) over the joint space, sampled and refined.

    By default (``samples`` None) the estimate converges: round r samples
    ``FIRST_SAMPLES * 2^r`` scrambled Sobol points (each round's points contain the last's) and
    refines the ``FIRST_STARTS * 2^r`` most extreme samples that lie apart from each other
    (local minima of lambda_min come in basins; refining several samples of one basin finds
    one minimum), until both extremes move by less than ``tolerance`` (relative) over a round,
    or ``budget`` seconds pass (then ``converged`` is False and the printout says so). With
    ``samples`` given, one round of that many points and ``starts`` (default 4) refinements.

    Args:
        robot: The robot; its true model is used (the paper's M of eq 26).
        samples: Quasi-random joint positions of a single round; None converges.
        seed: Seed of the scrambled Sobol sequence.
        refine: Polish the extreme samples with L-BFGS-B within the limits.
        tolerance, budget: Convergence (relative change per round) and its time limit [s].

    Raises:
        BoundsError: M(q) is singular somewhere (a chain that moves no mass or inertia).
    """
    if samples is not None:
        key = ("inertia", samples, seed, refine, starts or FIXED_STARTS)
        return _cached(
            robot,
            key,
            lambda: _inertia_bounds(
                inertia_samples(robot, samples, seed), refine, starts or FIXED_STARTS
            ),
        )
    key = ("inertia", None, seed, refine, tolerance, budget)
    return _cached(robot, key, lambda: _converge(robot, seed, refine, tolerance, budget))


def _converge(
    robot: Robot, seed: int, refine: bool, tolerance: float, budget: float
) -> InertiaBounds:
    started = time.perf_counter()
    previous: InertiaBounds | None = None
    for round_ in range(MAX_ROUNDS):
        points = inertia_samples(robot, FIRST_SAMPLES * 2**round_, seed)
        current = _inertia_bounds(points, refine, FIRST_STARTS * 2**round_)
        change = (math.nan, math.nan)
        if previous is not None:
            change = (
                abs(current.lambda_min - previous.lambda_min) / previous.lambda_min,
                abs(current.lambda_max - previous.lambda_max) / previous.lambda_max,
            )
        converged = previous is not None and max(change) < tolerance
        current = replace(
            current,
            rounds=round_ + 1,
            last_change=change,
            converged=converged,
            seconds=time.perf_counter() - started,
        )
        if converged or current.seconds > budget / 3:  # the next round costs about twice
            return current
        previous = current
    return current


def _apart(order: np.ndarray, points: InertiaSamples, count: int) -> list[int]:
    """The first ``count`` samples in ``order`` that lie apart from each other.

    Apart: more than a quarter of the box along some free coordinate (normalised). When the
    order holds fewer such samples, the remaining starts are the next in order.
    """
    span = np.where(points.upper > points.lower, points.upper - points.lower, 1.0)
    unit = (points.q - points.lower) / span
    ordered = unit[order]
    alive = np.ones(len(order), dtype=bool)  # not near any sample chosen so far
    chosen: list[int] = []
    while len(chosen) < count and alive.any():  # greedy in order, one vector test a pick
        first = int(np.argmax(alive))
        chosen.append(int(order[first]))
        alive &= np.abs(ordered - ordered[first]).max(axis=1, initial=0.0) > 0.25
    if len(chosen) == count:
        return chosen
    rest = [int(i) for i in order if int(i) not in chosen]
    return chosen + rest[: count - len(chosen)]


def _inertia_bounds(points: InertiaSamples, refine: bool, starts: int) -> InertiaBounds:
    robot, qs, lower, upper = points.robot, points.q, points.lower, points.upper
    eig = points.eigenvalues
    _check_not_singular(robot, qs, eig)
    i_min, i_max = int(np.argmin(eig[:, 0])), int(np.argmax(eig[:, -1]))
    sampled_min, sampled_max = float(eig[i_min, 0]), float(eig[i_max, -1])
    best_min, q_min = sampled_min, qs[i_min]
    best_max, q_max = sampled_max, qs[i_max]
    if refine:
        free = upper > lower
        box = list(zip(lower[free], upper[free], strict=True))
        # L-BFGS-B on a few coordinates: OpenBLAS threads only contend there (4x slower on 2
        # cores), so the refinement runs on one
        blas = threadpool_limits(limits=1, user_api="blas")
        for index in _apart(np.argsort(eig[:, 0]), points, starts):
            value, q = _polish(robot, qs[index], free, box, sign=1.0, which=0)
            if value < best_min:
                best_min, q_min = value, q
        for index in _apart(np.argsort(-eig[:, -1]), points, starts):
            value, q = _polish(robot, qs[index], free, box, sign=-1.0, which=-1)
            if -value > best_max:
                best_max, q_max = -value, q
        blas.restore_original_limits()
        if best_min <= SINGULAR_RATIO * best_max:
            _check_not_singular(robot, q_min[None, :], _eigenvalues(robot, q_min[None, :]))
    return InertiaBounds(
        lambda_min=best_min,
        lambda_max=best_max,
        q_lambda_min=tuple(float(x) for x in q_min),
        q_lambda_max=tuple(float(x) for x in q_max),
        sampled_lambda_min=sampled_min,
        sampled_lambda_max=sampled_max,
        samples=len(qs) // 2,
        seed=points.seed,
        starts=starts if refine else 0,
    )


def eigenvalue_and_gradient(robot: Robot, which: int) -> Callable[[np.ndarray], tuple]:
    """q -> (lambda_which(M(q)), its gradient in q) for the true model [kg m^2, kg m^2/rad].

    The gradient is exact where the eigenvalue is simple: with M u = lambda u, ||u|| = 1,
    d lambda / d q_j = u^T (dM/dq_j) u, and u^T d(M(q) u)/dq, with u held, is Pinocchio's RNEA
    derivative d tau / dq at zero velocity and acceleration u on the model without gravity.
    """
    model = robot.model.copy()
    model.gravity.linear = np.zeros(3)
    data, zero = model.createData(), np.zeros(robot.nv)

    def evaluate(q: np.ndarray) -> tuple[float, np.ndarray]:
        config = robot.configuration(q)
        values, vectors = np.linalg.eigh(pin.crba(model, data, config), UPLO="U")
        u = vectors[:, which]
        pin.computeRNEADerivatives(model, data, config, zero, u)
        return float(values[which]), u @ data.dtau_dq

    return evaluate


def _polish(
    robot: Robot, q0: np.ndarray, free: np.ndarray, box: list, sign: float, which: int
) -> tuple[float, np.ndarray]:
    """Minimise ``sign * lambda_which(M(q))`` over the free coordinates, from ``q0``
    (L-BFGS-B with the exact gradient of :func:`eigenvalue_and_gradient`)."""
    from scipy import optimize

    evaluate = eigenvalue_and_gradient(robot, which)
    if not free.any():
        return sign * evaluate(q0)[0], q0

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        q = q0.copy()
        q[free] = x
        value, gradient = evaluate(q)
        return sign * value, sign * gradient[free]

    result = optimize.minimize(
        objective,
        q0[free],
        jac=True,
        method="L-BFGS-B",
        bounds=box,
        options={"ftol": 1e-14, "gtol": 1e-12, "maxiter": 200},
    )
    q = q0.copy()
    q[free] = result.x
    return float(result.fun), q


def _check_not_singular(robot: Robot, qs: np.ndarray, eig: np.ndarray) -> None:
    ratio = eig[:, 0] / np.maximum(eig[:, -1], np.finfo(float).tiny)
    bad = np.flatnonzero(~(ratio > SINGULAR_RATIO))
    if bad.size == 0:
        return
    q = qs[bad[0]]
    values, vectors = np.linalg.eigh(robot.mass_matrix(q))
    joint = robot.joint_names[int(np.argmax(np.abs(vectors[:, 0])))]
    raise BoundsError(
        f"{robot.name}: the inertia matrix is singular (lambda_min = {values[0]:.3g} kg m^2 at "
        f"q = {np.round(q, 3).tolist()}): joint '{joint}' moves no mass or inertia; give its "
        "links mass, or lock it"
    )


#: The bounds' samples may take at most this much memory [bytes] (as a run, sfsmc.simulation).
SAMPLES_MEMORY_LIMIT = 4 * 2**30


def check_samples(robot: Robot, samples: int) -> None:
    """Refuse, before any sampling, a count whose arrays would not fit in memory.

    The inertia search keeps each point and its corner projection with M and M_hat there and
    their inverses: about 2 samples (nv + 6 nv^2) float64 values.

    Raises:
        ScenarioError: Naming the count, the memory it needs and the limit.
    """
    n = robot.nv
    needed = 8.0 * 2 * samples * (n + 6 * n * n)
    if needed > SAMPLES_MEMORY_LIMIT:
        raise ScenarioError(
            f"bounds.samples = {samples} (--samples) needs {needed / 2**30:.3g} GiB for the "
            f"{n}-joint arm's inertia samples, above the {SAMPLES_MEMORY_LIMIT / 2**30:.0f} GiB "
            "sfsmc allows; leave it out (the default converges) or give fewer"
        )


def estimate_uncertainty_bounds(
    robot: Robot,
    sigma: float,
    disturbance_bound: float,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
) -> UncertaintyBounds:
    """Sample G_M, G_m, C_M, C_m (eqs 2, 4) over q and unit velocities u; a0, a1 of eq 29.

    Each sample draws a joint position (scrambled Sobol, all joints) and one random unit
    velocity direction; C is linear in its velocity argument, so ||C(q, u)|| is the C_M of eq
    2 at that (q, direction). The sampled maxima are kept per (robot, samples, seed); sigma and
    d_M only enter a0 and a1.
    """
    check_samples(robot, samples)
    g_max, dg_max, c_max, dc_max = _cached(
        robot,
        ("uncertainty", samples, seed),
        lambda: _sample_gravity_and_coriolis(robot, samples, seed),
    )
    return UncertaintyBounds(
        G_M=g_max,
        G_m=dg_max,
        C_M=c_max,
        C_m=dc_max,
        d_M=float(disturbance_bound),
        sigma=float(sigma),
        samples=samples,
        seed=seed,
    )


def _sample_gravity_and_coriolis(
    robot: Robot, samples: int, seed: int
) -> tuple[float, float, float, float]:
    """max ||g||, max ||g - g0||, max ||C(q, u)||, max ||C - C0|| over the samples."""
    lower, upper = sampling_box(robot, include_base_joints=True)
    qs = _sobol(lower, upper, samples, seed + 1)
    directions = np.random.default_rng(seed).standard_normal((samples, robot.nv))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    configs = robot.configuration(qs)
    true_m, true_d = robot.model, robot.data
    nom_m, nom_d = robot.nominal_model, robot.nominal_data
    g = np.empty((samples, robot.nv))
    dg = np.empty((samples, robot.nv))
    c = np.empty((samples, robot.nv, robot.nv))
    dc = np.empty((samples, robot.nv, robot.nv))
    for k in range(samples):
        config, u = configs[k], directions[k]
        g[k] = pin.computeGeneralizedGravity(true_m, true_d, config)
        dg[k] = g[k] - pin.computeGeneralizedGravity(nom_m, nom_d, config)
        c[k] = pin.computeCoriolisMatrix(true_m, true_d, config, u)
        dc[k] = c[k] - pin.computeCoriolisMatrix(nom_m, nom_d, config, u)
        _report(k + 1, samples, "g(q), C(q, u)")
    return (
        float(np.linalg.norm(g, axis=1).max()),
        float(np.linalg.norm(dg, axis=1).max()),
        float(np.linalg.norm(c, ord=2, axis=(1, 2)).max()),
        float(np.linalg.norm(dc, ord=2, axis=(1, 2)).max()),
    )


@dataclass(frozen=True)
class ModelErrorBounds:
    """Bounds for the inertia-shaped SFSMC (readings item 14), sampled over q.

    Attributes:
        sigma: max ||E(q)|| with E = I - M_hat(q) M^-1(q) (2-norm): the model error alone.
        lambda_max_nominal: max lambda_max(M_hat(q)) [kg m^2]; l = 2 / lambda_max_nominal is
            the V-to-||S||^2 factor of the reaching bound with V = S^T M_hat S / 2.
        joint_inertia_min_nominal: min over q of 1 / (M_hat^-1(q))_ii [kg m^2]: the smallest
            inertia joint i presents to its own torque while the other joints move freely.
        joint_inertia_max_nominal: max over q of M_hat_ii(q) [kg m^2]: the largest torque a
            unit acceleration of joint i asks for (what a noisy estimate costs in torque).
        mu_min, mu_max: The extreme eigenvalues of M^-1(q) M_hat(q) over the samples: the
            implicit law's time-delay estimate contracts while they lie in (0, 2) (readings
            item 27).
    """

    sigma: float
    lambda_max_nominal: float
    joint_inertia_min_nominal: tuple[float, ...]
    joint_inertia_max_nominal: tuple[float, ...]
    mu_min: float
    mu_max: float
    q_sigma: tuple[float, ...]
    samples: int
    seed: int

    @property
    def l(self) -> float:
        return 2.0 / self.lambda_max_nominal

    def to_dict(self) -> dict:
        out = asdict(self)
        out["l"] = self.l
        return out


def _generalised_eigenvalues(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Eigenvalues of b^-1 a for stacks of symmetric a and positive definite b: those of
    L^-1 a L^-T with b = L L^T (real, as b^-1 a is self-adjoint in b's inner product)."""
    lower = np.linalg.cholesky(b)
    left = np.linalg.solve(lower, a)  # L^-1 a
    return np.linalg.eigvalsh(np.linalg.solve(lower, np.swapaxes(left, 1, 2)))


def estimate_model_error_bounds(
    robot: Robot, samples: int = DEFAULT_SAMPLES, seed: int = 0
) -> ModelErrorBounds:
    """Sample sigma = max ||I - M_hat M^-1|| and max lambda_max(M_hat) over the joint space.

    The true plant is the robot's true model; a range of true plants (certify's draws) is
    covered by calling this once per draw. The samples (and the true M(q) there) are those of
    :func:`estimate_inertia_bounds`.
    """
    return _cached(
        robot,
        ("model_error", samples, seed),
        lambda: _model_error_bounds(inertia_samples(robot, samples, seed)),
    )


def _model_error_bounds(points: InertiaSamples) -> ModelErrorBounds:
    true_stack, nominal_stack = points.true, points.nominal
    n = points.robot.nv
    error = np.eye(n) - nominal_stack @ np.linalg.inv(true_stack)
    nominal_inverse_diagonal = np.diagonal(np.linalg.inv(nominal_stack), axis1=1, axis2=2)
    norms = np.linalg.norm(error, ord=2, axis=(1, 2))
    worst = int(np.argmax(norms))
    mu = _generalised_eigenvalues(nominal_stack, true_stack)
    return ModelErrorBounds(
        sigma=float(norms[worst]),
        lambda_max_nominal=float(np.linalg.eigvalsh(nominal_stack)[:, -1].max()),
        joint_inertia_min_nominal=tuple(
            float(x) for x in (1.0 / nominal_inverse_diagonal).min(axis=0)
        ),
        joint_inertia_max_nominal=tuple(
            float(x) for x in np.diagonal(nominal_stack, axis1=1, axis2=2).max(axis=0)
        ),
        mu_min=float(mu.min()),
        mu_max=float(mu.max()),
        q_sigma=tuple(float(x) for x in points.q[worst]),
        samples=len(points.q) // 2,
        seed=points.seed,
    )
