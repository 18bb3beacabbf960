"""Certified enclosures of the inertia bounds (eqs 25-28) and of the model-error bound.

:mod:`sfsmc.model.bounds` samples lambda_min(M(q)) and lambda_max(M(q)), so its gamma1, gamma2 and
sigma can only be optimistic. Here branch and bound on the joint box gives intervals that provably
contain ``min_q lambda_min(M(q))`` and ``max_q lambda_max(M(q))`` (issue 13, part 2), and, for the
inertia-shaped form (readings item 14), ``max_q ||I - M_hat(q) M(q)^-1||_2``, ``max_q
lambda_max(M_hat(q))`` and the range of the eigenvalues of M(q)^-1 M_hat(q) (part 3).

Method. M(q) is an exact trigonometric polynomial on the box
(:mod:`sfsmc.model.inertia_polynomial`), so on a sub-box with centre c every q has ``M(q) = M(c) +
sum_k G_k t_k + Delta`` with t = q - c and ``|Delta| <= R2`` entry-wise, hence ``||Delta||_2 <=
||R2||_2`` (the spectral norm is monotone on non-negative matrices). Lower bounds of lambda_min on a
box (lambda_max is the same for -M), the best of:

* Weyl on the linearisation: lambda_min(M(q)) >= lambda_min(M(c) + sum_k G_k t_k) - ||R2||_2,
  and lambda_min of an affine matrix function is concave in t, so the minimum over the box is at
  one of its 2^d vertices. Second order in the box size.
* Zeroth order: lambda_min(M(c)) - ||R0||_2 (better on large boxes).
* Eigenbasis comparison (:func:`_eigenbasis_lower`): in the eigenbasis of M(c) the smallest
  eigenvalue's direction is coupled to the others only by bounded off-diagonal entries, which
  enter squared over the spectral gap; this is what makes a small, well separated lambda_min
  (a wrist inertia) boundable at all, since Weyl's ||R2|| is set by the large entries.

For the eigenvalues mu of M^-1 M_hat, the shifted polynomial F = M_hat - s0 M (s0 a sampled mu)
is bounded like M: ``M_hat - s M = F + (s0 - s) M >= 0`` for s = s0 + lambda_lo(F)/l, l a bound
of the spectrum of M on the box, which is tight where M_hat is nearly a multiple of M. For
sigma = ||(M - M_hat) M^-1||_2 the least of three bounds (:class:`_ModelError`). When M_hat =
alpha M identically (:func:`proportional_factor`, the default uniform mass scale on a robot
without rotor inertias) sigma = |1 - alpha| and mu = alpha exactly, with no search.

Branch and bound per quantity: a priority queue of boxes keyed by their bound; the worst boxes
are split in half along the coordinate along which M varies most (first-order change plus a
curvature estimate), boxes that cannot beat the best value attained (at box centres, at the
worst vertex, after a local polish from the best of 256 Sobol points and the hints) are pruned,
and the searches take equal shares of the time budget until every enclosure is at most
``tolerance`` wide (relative to its attained end) or the budget is spent. The width reached and
the fraction of the box still open are reported.

Rigour. Exact inequalities throughout except floating point: not interval arithmetic, but a
stated margin is subtracted from every bound (``BoxExpansion.margin``: a-priori rounding bounds
of the sums, ``ROUNDING_ULPS (terms + 4 d + 16 n) u`` times the absolute sizes, which also covers
LAPACK's eigenvalue errors, about n u ||M||), and the enclosures are widened by the polynomial's
``fit_margin`` (its measured deviation from CRBA at random points and an assumed CRBA rounding of
64 n u max|M_ij| at the grid nodes, times the grid's Lebesgue constant). For sigma and mu the
margins are scaled by the condition number of M(c). The base joints are held fixed, which is
exact (and checked at random points) for the inertia matrix of a fixed-base robot.

Cost. Fine on one to three moving joints (paper_2dof: 0.1 % in a fraction of a second). On a
6-7 joint arm over full joint ranges the bounds only become informative on boxes a few tenths of
a radian wide in every coordinate, about 10^6 of them, so in a budget of a minute lambda_min's
lower bound stays below zero (see benchmarks/certified_bounds.py); the sampled estimate of
:mod:`sfsmc.model.bounds` remains the practical number there and this module says how far it is
proven. sigma and mu need a positive lower bound of lambda_min(M) on every box they use, so
outside the proportional case they are as hard as lambda_min, and sigma's bounds carry
condition-number factors that make it the slowest.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import optimize
from scipy.stats import qmc

from ..exceptions import BoundsError
from .inertia_polynomial import (
    UNIT_ROUNDOFF,
    BoxExpansion,
    InertiaPolynomial,
    robot_inertia_polynomial,
)
from .robot import Robot

DEFAULT_BUDGET = 10.0  # [s]
DEFAULT_TOLERANCE = 1e-3  # relative width of every enclosure
#: Up to this many free coordinates the linearisation is minimised over the 2^d vertices.
VERTEX_LIMIT = 8
#: Children bounded per step of one search: as many as keep about this many doubles of
#: coefficient-sized work arrays, within [16, 256].
STEP_DOUBLES = 1 << 23
#: Sobol points and local polishes that seed each search's incumbent.
SEED_POINTS, POLISH_STARTS = 256, 3


# -- small linear algebra ------------------------------------------------------------------------
def _norm_nonnegative(r: np.ndarray) -> np.ndarray:
    """Spectral norm of symmetric non-negative matrices (..., n, n): their Perron root."""
    return np.maximum(np.linalg.eigvalsh(r)[..., -1], 0.0)


def _mu_min(p: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Smallest generalised eigenvalue of (p, m), m positive definite, batched."""
    chol = np.linalg.cholesky(m)
    left = np.linalg.solve(chol, p)
    return np.linalg.eigvalsh(np.linalg.solve(chol, np.swapaxes(left, -1, -2)))[..., 0]


def _safe_mu_min(p: np.ndarray, m: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """:func:`_mu_min` where lambda_min(m) = ``lam`` > 0, -inf elsewhere."""
    ok = lam > 0
    out = np.full(lam.shape, -np.inf)
    if ok.any():
        out[ok] = _mu_min(p[ok], m[ok])
    return out


def _mobius_lower(mu: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Lower bound of v'Pv / v'Mv from v'P_lin v >= mu w, |v'(P-P_lin)v| <= a w, |...M| <= b w.

    w = v' M_lin v; the ratio is at least (mu - a) / (1 + b) when mu >= a and
    (mu - a) / (1 - b) when mu < a (which needs b < 1).
    """
    top = mu - a
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(top >= 0, top / (1 + b), np.where(b < 1, top / (1 - b), -np.inf))
    return np.where(np.isfinite(mu), out, -np.inf)


def _split(variation: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The coordinate along which M varies most in each box (0 when there is none)."""
    if variation.shape[1] == 0:
        return np.zeros(len(variation), int)
    return np.argmax(variation * (half > 0), axis=1)


def _signs(d: int) -> np.ndarray:
    return np.array(list(itertools.product((-1.0, 1.0), repeat=d)), dtype=float).reshape(2**d, d)


def _vertex_matrices(e: BoxExpansion, half: np.ndarray, signs: np.ndarray, sign: float = 1.0):
    """sign * (M(c) + sum_k G_k s_k h_k) at every vertex, (B, 2^d, n, n)."""
    steps = e.gradient * half[:, :, None, None]
    return sign * (e.value[:, None] + np.einsum("vk,bkij->bvij", signs, steps))


def _eigenbasis_lower(
    e: BoxExpansion, half: np.ndarray, signs: np.ndarray, sign: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Lower bound of lambda_min(sign M(q)) on each box, in the eigenbasis of M(c).

    With M(c) = V diag(w) V^T, N(q) = V^T sign M(q) V has the same eigenvalues. Its entries are
    bounded on the box: the linear part exactly (``|V^T G_k V|``), the remainder by
    ``|V|^T R |V|``. Split the eigen-directions into the first k (singletons) and the rest (one
    block B). For unit x, with y = (|x_1|, ..., |x_k|, ||x_B||),
    ``x^T N x >= y^T W y >= lambda_min(W)`` where W has on its diagonal the lower bounds of
    N_ii (w_i minus its linear and remainder radii) and of lambda_min(N_BB) (its linearisation
    minimised over the vertices, concave, minus the block's remainder norm), and off the
    diagonal minus the bounds of |N_ij| and of ||N_iB||. k = 0 is Weyl's inequality on the
    linearisation; larger k is what makes a well separated smallest eigenvalue cheap to bound
    (its coupling to the rest enters squared over the gap). The best k is taken.

    Returns the bound (before the rounding margin), lambda_min(sign M(c)) and the index of the
    vertex where the linearisation is smallest (None without vertices).
    """
    value, gradient = sign * e.value, sign * e.gradient
    w, v = np.linalg.eigh(value)
    vt = np.swapaxes(v, 1, 2)
    rotated = vt[:, None] @ gradient @ v[:, None]  # (B, d, n, n)
    linear = np.einsum("bkij,bk->bij", np.abs(rotated), half)
    va = np.abs(v)
    r2 = np.swapaxes(va, 1, 2) @ e.radius2 @ va
    r0 = np.swapaxes(va, 1, 2) @ e.radius0 @ va
    off = np.minimum(linear + r2, r0)  # entry-wise bound of |N(q) - diag(w)|
    batch, n = w.shape
    diag = np.arange(n)
    diagonal = w - linear[:, diag, diag] - r2[:, diag, diag]
    r2_norm = _norm_nonnegative(e.radius2)
    vertices = None
    worst = None
    if len(signs[0]) <= VERTEX_LIMIT:
        steps = np.einsum("vk,bkij->bvij", signs, rotated * half[:, :, None, None])
        vertices = steps + w[:, None, :, None] * np.eye(n)
    best = np.full(batch, -np.inf)
    for k in range(n):
        if k == 0 and vertices is not None:
            lam = np.linalg.eigvalsh(vertices)[..., 0]
            worst = np.argmin(lam, axis=1)
            block = lam.min(axis=1) - r2_norm
        elif k == 0:
            block = w[:, 0] - _norm_nonnegative(linear) - r2_norm
        else:  # a block away from the smallest eigenvalue: Weyl on its whole deviation
            block = w[:, k] - _norm_nonnegative(off[:, k:, k:])
        comparison = np.zeros((batch, k + 1, k + 1))
        comparison[:, :k, :k] = -off[:, :k, :k]
        comparison[:, diag[:k], diag[:k]] = diagonal[:, :k]
        coupling = np.linalg.norm(off[:, :k, k:], axis=2)
        comparison[:, :k, k] = comparison[:, k, :k] = -coupling
        comparison[:, k, k] = block
        best = np.maximum(best, np.linalg.eigvalsh(comparison)[:, 0])
    return best, w[:, 0], worst


# -- objectives (all minimised) ------------------------------------------------------------------
@dataclass
class _Bound:
    lower: np.ndarray  # (B,) rigorous lower bound of the objective on each box
    points: np.ndarray  # (K, d) points where the objective was evaluated
    values: np.ndarray  # (K,) its values there
    split: np.ndarray  # (B,) coordinate to split next


class _Eigen:
    """lambda_min(sign * M(x)): sign = 1 for min lambda_min, -1 for -max lambda_max."""

    def __init__(self, poly: InertiaPolynomial, sign: float) -> None:
        self.poly, self.sign = poly, sign
        self.signs = _signs(poly.d)

    def values(self, x: np.ndarray) -> np.ndarray:
        return np.linalg.eigvalsh(self.sign * self.poly.matrices(x))[:, 0]

    def box_lower(self, e: BoxExpansion, centre: np.ndarray, half: np.ndarray):
        """Lower bound of lambda_min(sign M) on each box, the argmin vertex, lambda at centre.

        The best of :func:`_eigenbasis_lower` (which includes the vertex bound) and the
        zeroth-order Weyl bound lambda_min(M(c)) - ||R0||.
        """
        lower, lam_c, worst = _eigenbasis_lower(e, half, self.signs, self.sign)
        lower0 = lam_c - _norm_nonnegative(e.radius0)
        vertex = centre if worst is None else centre + self.signs[worst] * half
        return np.maximum(lower0, lower) - e.margin, vertex, lam_c

    def bound(self, centre: np.ndarray, half: np.ndarray) -> _Bound:
        e = self.poly.expand(centre, half)
        lower, vertex, lam_c = self.box_lower(e, centre, half)
        return _Bound(
            lower=lower,
            points=np.concatenate([centre, vertex]),
            values=np.concatenate([lam_c, self.values(vertex)]),
            split=_split(e.variation, half),
        )


def _norm_bound(e: BoxExpansion, half: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """Upper bound of ||F(q)||_2 on each box for a symmetric polynomial F (its expansion e)."""
    low, _, _ = _eigenbasis_lower(e, half, signs, 1.0)
    high, _, _ = _eigenbasis_lower(e, half, signs, -1.0)
    return np.maximum(-low, -high) + e.margin


def _lambda_range(e: BoxExpansion, centre: np.ndarray, half: np.ndarray, signs: np.ndarray):
    """Lower bound of lambda_min(M) and upper bound of lambda_max(M) on each box."""
    low, _, _ = _eigenbasis_lower(e, half, signs, 1.0)
    high, _, _ = _eigenbasis_lower(e, half, signs, -1.0)
    lam = np.linalg.eigvalsh(e.value)
    r0 = _norm_nonnegative(e.radius0)
    return np.maximum(low, lam[:, 0] - r0) - e.margin, np.minimum(-high, lam[:, -1] + r0) + e.margin


class _GeneralisedEigen:
    """sign * mu, mu the smallest (sign = 1) or largest (sign = -1) eigenvalue of M^-1 M_hat.

    Bounded through the shifted polynomial F = sign (M_hat - s0 M), s0 a value of mu seen at
    sample points: with L a lower bound of lambda_min(F) on the box and l_lo, l_hi bounds of
    the spectrum of M there, ``sign (M_hat - s M) = F + sign (s0 - s) M`` is positive semidefinite
    for ``sign s = sign s0 + L / l`` (l = l_lo when L < 0, l_hi when L >= 0), so that bounds
    sign mu. F is small where M_hat is close to a multiple of M, which keeps the bound tight.
    """

    def __init__(
        self, poly: InertiaPolynomial, nominal: InertiaPolynomial, shift: float, sign: float
    ) -> None:
        self.poly, self.nominal, self.sign, self.shift = poly, nominal, sign, shift
        self.shifted = nominal.combination(poly, sign, -sign * shift)
        self.signs = _signs(poly.d)

    def values(self, x: np.ndarray) -> np.ndarray:
        return _mu_min(self.sign * self.nominal.matrices(x), self.poly.matrices(x))

    def bound(self, centre: np.ndarray, half: np.ndarray) -> _Bound:
        em, ef = self.poly.expand(centre, half), self.shifted.expand(centre, half)
        lam_lo, lam_hi = _lambda_range(em, centre, half, self.signs)
        low, _, _ = _eigenbasis_lower(ef, half, self.signs, 1.0)
        low = np.maximum(low, np.linalg.eigvalsh(ef.value)[:, 0] - _norm_nonnegative(ef.radius0))
        low = low - ef.margin
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(low < 0, lam_lo, lam_hi)
            lower = np.where(scale > 0, self.sign * self.shift + low / scale, -np.inf)
        lower = lower - 1e-12 * np.abs(lower)  # the division's rounding, generously
        values = self.values(centre)
        return _Bound(
            lower=lower,
            points=centre,
            values=values,
            split=_split(em.variation + ef.variation, half),
        )


class _ModelError:
    """-||(M - M_hat)(x) M(x)^-1||_2 = -||I - M_hat M^-1||_2 (minimised: sigma maximised).

    Three upper bounds of sigma on a box, the least is kept: zeroth order,
    ``(||E_c|| + ||R0_D|| / l_c) / (1 - ||R0_M|| / l_c)`` from M^-1 = M_c^-1 (I + X)^-1; second
    order, the linearisation E_lin(t) maximised over the vertices (convex in t) plus the
    remainder; and shifted, ``|s| + ||D - s M|| / l_lo`` (E = s I + (D - s M) M^-1) with s the
    1 - mu of the sample points, exact when M_hat is a multiple of M.
    """

    def __init__(
        self, poly: InertiaPolynomial, difference: InertiaPolynomial, shift: float
    ) -> None:
        self.poly, self.difference, self.shift = poly, difference, shift
        self.shifted = difference.combination(poly, 1.0, -shift)
        self.signs = _signs(poly.d)

    def values(self, x: np.ndarray) -> np.ndarray:
        m = self.poly.matrices(x)
        error = self.difference.matrices(x) @ np.linalg.inv(m)
        return -np.linalg.norm(error, ord=2, axis=(1, 2))

    def bound(self, centre: np.ndarray, half: np.ndarray) -> _Bound:
        em, ed = self.poly.expand(centre, half), self.difference.expand(centre, half)
        es = self.shifted.expand(centre, half)
        lam_lo, _ = _lambda_range(em, centre, half, self.signs)
        lam_all = np.linalg.eigvalsh(em.value)
        lam_c = lam_all[:, 0]
        ok = (lam_c > 0) & (lam_lo > 0)
        safe_m = np.where(ok[:, None, None], em.value, np.eye(self.poly.n))
        inverse = np.linalg.inv(safe_m)
        error_c = ed.value @ inverse
        sigma_c = np.linalg.norm(error_c, ord=2, axis=(1, 2))
        r0m, r2m = _norm_nonnegative(em.radius0), _norm_nonnegative(em.radius2)
        r0d, r2d = _norm_nonnegative(ed.radius0), _norm_nonnegative(ed.radius2)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            xi = r0m / lam_c
            upper0 = np.where(xi < 1, (sigma_c + r0d / lam_c) / (1 - xi), np.inf)
            upper_shift = abs(self.shift) + _norm_bound(es, half, self.signs) / lam_lo
            if self.poly.d <= VERTEX_LIMIT:
                scaled_m = em.gradient * half[:, :, None, None]
                scaled_d = ed.gradient * half[:, :, None, None]
                steps_m = np.einsum("vk,bkij->bvij", self.signs, scaled_m)
                steps_d = np.einsum("vk,bkij->bvij", self.signs, scaled_d)
                inv = inverse[:, None]
                e_lin = (ed.value[:, None] + steps_d) @ inv - error_c[:, None] @ steps_m @ inv
                norms = np.linalg.norm(e_lin, ord=2, axis=(2, 3))
                d_c = np.linalg.norm(ed.value, ord=2, axis=(1, 2))
                remainder_inverse = r2m / lam_c**2 + r0m**2 / (lam_c**2 * lam_lo)
                upper2 = (
                    norms.max(axis=1)
                    + d_c * remainder_inverse
                    + _norm_nonnegative(ed.linear) * r0m / (lam_c * lam_lo)
                    + r2d / lam_lo
                )
            else:
                upper2 = np.full(len(centre), np.inf)
            upper = np.minimum(np.minimum(upper0, upper2), upper_shift)
            condition = lam_all[:, -1] / lam_c
            margin = (ed.margin + (upper + 1) * em.margin) / lam_lo + 64 * (
                self.poly.n * UNIT_ROUNDOFF * condition * (upper + 1)
            )
            upper = np.where(ok, upper + margin, np.inf)
        upper = np.where(np.isnan(upper), np.inf, upper)
        return _Bound(
            lower=-upper,
            points=centre,
            values=self.values(centre),
            split=_split(em.variation + ed.variation, half),
        )


# -- branch and bound ----------------------------------------------------------------------------
@dataclass
class _Search:
    """Branch and bound for the minimum of one objective over the box."""

    name: str
    objective: object
    lower_corner: np.ndarray
    upper_corner: np.ndarray
    tolerance: float
    heap: list = field(default_factory=list)
    best: float = math.inf
    best_point: np.ndarray | None = None
    boxes: int = 0
    seconds: float = 0.0
    exhausted: bool = False
    _count: itertools.count = field(default_factory=itertools.count)

    @property
    def batch(self) -> int:
        poly = self.objective.poly
        return int(np.clip(STEP_DOUBLES // (poly.terms * poly.n**2), 16, 256))

    def offer(self, points: np.ndarray, values: np.ndarray) -> None:
        finite = np.isfinite(values)
        if finite.any():
            i = int(np.argmin(np.where(finite, values, np.inf)))
            if values[i] < self.best:
                self.best, self.best_point = float(values[i]), points[i].copy()

    def start(self, hints: np.ndarray, seed: int) -> None:
        """Seed the incumbent (Sobol points, hints, a local polish) and bound the whole box."""
        lo, hi = self.lower_corner, self.upper_corner
        d = len(lo)
        candidates = [hints.reshape(len(hints), d), ((lo + hi) / 2)[None, :]]
        if d:
            unit = qmc.Sobol(d, scramble=True, seed=seed).random_base2(int(math.log2(SEED_POINTS)))
            candidates.append(lo + unit * (hi - lo))
        points = np.clip(np.concatenate(candidates), lo, hi)
        values = self.objective.values(points)
        self.offer(points, values)
        if d:
            for index in np.argsort(np.where(np.isfinite(values), values, np.inf))[:POLISH_STARTS]:
                self.polish(points[index])
        self._push(((lo + hi) / 2)[None, :], ((hi - lo) / 2)[None, :], np.array([-np.inf]))

    def polish(self, x0: np.ndarray) -> None:
        """L-BFGS-B from ``x0`` with central differences (one batched evaluation per step)."""
        lo, hi = self.lower_corner, self.upper_corner
        d, step = len(x0), 1e-6
        free = hi > lo

        def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
            shifts = np.concatenate([np.zeros((1, d)), step * np.eye(d), -step * np.eye(d)])
            points = np.clip(x + shifts, lo, hi)
            values = self.objective.values(points)
            if not np.all(np.isfinite(values)):
                return float(values[0]) if np.isfinite(values[0]) else 1e300, np.zeros(d)
            spread = points[1 : d + 1] - points[d + 1 :]
            gradient = np.where(
                free, (values[1 : d + 1] - values[d + 1 :]) / np.diag(spread).clip(1e-300), 0.0
            )
            return float(values[0]), gradient

        result = optimize.minimize(
            fun,
            x0,
            jac=True,
            method="L-BFGS-B",
            bounds=list(zip(lo, hi, strict=True)),
            options={"maxiter": 60},
        )
        point = np.clip(result.x, lo, hi)
        self.offer(point[None, :], self.objective.values(point[None, :]))

    def _push(self, centre: np.ndarray, half: np.ndarray, parent_lower: np.ndarray) -> None:
        result = self.objective.bound(centre, half)
        self.boxes += len(centre)
        self.offer(result.points, result.values)
        lower = np.maximum(result.lower, parent_lower)
        for i in range(len(centre)):
            if lower[i] <= self.best:
                heapq.heappush(
                    self.heap,
                    (float(lower[i]), next(self._count), centre[i], half[i], int(result.split[i])),
                )

    @property
    def lower(self) -> float:
        return self.heap[0][0] if self.heap else self.best

    @property
    def gap(self) -> float:
        if self.exhausted or not self.heap:
            return 0.0
        return (self.best - self.lower) / max(abs(self.best), 1e-300)

    def done(self) -> bool:
        return self.gap <= self.tolerance

    def open_volume(self) -> float:
        """Fraction of the box (by volume) in boxes whose bound is not yet within tolerance."""
        total = float(np.prod(self.upper_corner - self.lower_corner))
        if total <= 0 or not self.heap:
            return 0.0
        threshold = self.best - self.tolerance * abs(self.best)
        volume = sum(float(np.prod(2 * entry[3])) for entry in self.heap if entry[0] < threshold)
        return volume / total

    def step(self) -> None:
        """Split the ``BATCH`` boxes with the lowest bounds and bound their halves."""
        centres, halves, parents = [], [], []
        while self.heap and len(centres) < self.batch and self.heap[0][0] <= self.best:
            lower, _, centre, half, axis = heapq.heappop(self.heap)
            if len(half) == 0 or half[axis] <= 0:  # a point: nothing left to split
                heapq.heappush(self.heap, (lower, next(self._count), centre, half, axis))
                self.exhausted = True
                break
            child_half = half.copy()
            child_half[axis] /= 2
            for direction in (-1.0, 1.0):
                child = centre.copy()
                child[axis] += direction * child_half[axis]
                centres.append(child)
                halves.append(child_half)
                parents.append(lower)
        if centres:
            self._push(np.array(centres), np.array(halves), np.array(parents))


def _run(searches: list[_Search], deadline: float) -> None:
    """Step the open search that has had the least time until all are within tolerance or the
    time is up."""
    while time.perf_counter() < deadline:
        open_searches = [s for s in searches if not s.done()]
        if not open_searches:
            return
        search = min(open_searches, key=lambda s: s.seconds)  # an equal share of the time
        begin = time.perf_counter()
        search.step()
        search.seconds += time.perf_counter() - begin


def _relative_width(lo: float, hi: float, attained: float) -> float:
    """(hi - lo) relative to the end of the enclosure that is an attained value."""
    return (hi - lo) / max(abs(attained), 1e-300)


# -- results -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CertifiedInertiaBounds:
    """Enclosures of min_q lambda_min(M(q)) and max_q lambda_max(M(q)) over the joint box.

    Attributes:
        lambda_min_enclosure: [lo, hi] containing min_q lambda_min(M(q)) [kg m^2]; hi is a value
            attained at ``q_lambda_min`` (up to ``fit_margin``).
        lambda_max_enclosure: [lo, hi] containing max_q lambda_max(M(q)) [kg m^2]; lo is attained
            at ``q_lambda_max``.
        width: The larger relative width of the two, (hi - lo) over the attained end.
        converged: Both enclosures are within ``tolerance``.
        open_volume: Per enclosure, the fraction of the joint box (by volume) still in boxes
            whose bound is not within tolerance (0 once converged): how far the search got.
        boxes: Boxes bounded; seconds: wall time including the fit [s]; budget [s].
        grid_points: CRBA calls of the polynomial fit; fit_residual: its deviation from CRBA at
            the check points over max |M_ij|; fit_margin: what the enclosures were widened by for
            it [kg m^2].
        nv: Joints of the robot (n of eqs 47-48).
    """

    lambda_min_enclosure: tuple[float, float]
    lambda_max_enclosure: tuple[float, float]
    q_lambda_min: tuple[float, ...]
    q_lambda_max: tuple[float, ...]
    width: float
    converged: bool
    open_volume: tuple[float, float]
    tolerance: float
    budget: float
    boxes: int
    seconds: float
    grid_points: int
    fit_residual: float
    fit_margin: float
    nv: int

    @property
    def gamma1_certified(self) -> float:
        """1 / max lambda_max(M), conservative (eq 26) [1/(kg m^2)]."""
        return 1.0 / self.lambda_max_enclosure[1]

    @property
    def gamma2_certified(self) -> float:
        """1 / min lambda_min(M), conservative (eq 26); inf if lambda_min's bound is not > 0."""
        lo = self.lambda_min_enclosure[0]
        return 1.0 / lo if lo > 0 else math.inf

    @property
    def m0(self) -> float:
        """M0 = m0 I of eq 25 built from the certified gammas [kg m^2] (0 if gamma2 is inf)."""
        return 2.0 / (self.gamma1_certified + self.gamma2_certified)

    @property
    def sigma_certified(self) -> float:
        """Eq 28 with the certified gammas: a bound of ||I - M0 M^-1|| for that M0."""
        g1, g2 = self.gamma1_certified, self.gamma2_certified
        return 1.0 if math.isinf(g2) else (g2 - g1) / (g2 + g1)

    @property
    def l_certified(self) -> float:
        """||S||^2 = l V for V = S^T M0 S / 2 with the certified M0: l = 2 / m0 [1/(kg m^2)]."""
        return self.gamma1_certified + self.gamma2_certified

    def to_dict(self) -> dict:
        """Plain fields and the certified constants."""
        out = asdict(self)
        out.update(
            gamma1_certified=self.gamma1_certified,
            gamma2_certified=self.gamma2_certified,
            m0=self.m0,
            sigma_certified=self.sigma_certified,
            l_certified=self.l_certified,
        )
        return out


@dataclass(frozen=True)
class CertifiedModelErrorBounds:
    """Enclosures for the inertia-shaped form (readings item 14) over the joint box.

    Attributes:
        sigma_enclosure: [lo, hi] containing max_q ||I - M_hat(q) M(q)^-1||_2; lo is attained
            at ``q_sigma``.
        mu_min_enclosure, mu_max_enclosure: [lo, hi] containing the min and the max over q of
            the eigenvalues of M(q)^-1 M_hat(q) (generalised eigenvalues of (M_hat, M)).
        lambda_max_nominal_enclosure: [lo, hi] containing max_q lambda_max(M_hat(q)) [kg m^2].
        proportional: alpha when M_hat = alpha M identically (:func:`proportional_factor`):
            then sigma = |1 - alpha| and every eigenvalue is alpha, exactly, without a search.
        open_volume: Per search (sigma, mu_min, mu_max, lambda_max_nominal and the
            lambda_min(M) the widening for the fit needs), as in :class:`CertifiedInertiaBounds`.
        width, converged, tolerance, budget, boxes, seconds, fit_margin, nv: as there.
    """

    sigma_enclosure: tuple[float, float]
    mu_min_enclosure: tuple[float, float]
    mu_max_enclosure: tuple[float, float]
    lambda_max_nominal_enclosure: tuple[float, float]
    q_sigma: tuple[float, ...]
    proportional: float | None
    width: float
    converged: bool
    open_volume: dict[str, float]
    tolerance: float
    budget: float
    boxes: int
    seconds: float
    fit_margin: float
    nv: int

    @property
    def sigma_certified(self) -> float:
        return self.sigma_enclosure[1]

    @property
    def eigenvalue_enclosure(self) -> tuple[float, float]:
        """[lo, hi] containing every eigenvalue of M(q)^-1 M_hat(q) for every q in the box."""
        return (self.mu_min_enclosure[0], self.mu_max_enclosure[1])

    @property
    def eigenvalues_in_0_2(self) -> bool:
        """Certified: every eigenvalue of M^-1 M_hat lies in (0, 2) (what issue 10 needs)."""
        lo, hi = self.eigenvalue_enclosure
        return lo > 0 and hi < 2

    @property
    def l_certified(self) -> float:
        """l = 2 / max lambda_max(M_hat), conservative (the upper end of the enclosure)."""
        return 2.0 / self.lambda_max_nominal_enclosure[1]

    def to_dict(self) -> dict:
        """Plain fields and the certified constants."""
        out = asdict(self)
        out.update(
            sigma_certified=self.sigma_certified,
            eigenvalue_enclosure=list(self.eigenvalue_enclosure),
            eigenvalues_in_0_2=self.eigenvalues_in_0_2,
            l_certified=self.l_certified,
        )
        return out


# -- entry points --------------------------------------------------------------------------------
def _check_budget(budget: float, tolerance: float) -> None:
    if not (budget > 0 and math.isfinite(budget)):
        raise BoundsError(f"budget = {budget!r} must be a positive number of seconds")
    if not (0 < tolerance < 1):
        raise BoundsError(f"tolerance = {tolerance!r} must lie in (0, 1) (a relative width)")


def _hints(poly: InertiaPolynomial, points) -> np.ndarray:
    if points is None or len(points) == 0:
        return np.zeros((0, poly.d))
    return poly.to_internal(np.atleast_2d(np.asarray(points, dtype=float)))


def _search_all(searches: list[_Search], hints: np.ndarray, budget: float, seed: int) -> None:
    deadline = time.perf_counter() + budget
    for k, search in enumerate(searches):
        search.start(hints, seed + k)
    _run(searches, deadline)


def certify_inertia_bounds(
    robot: Robot,
    budget: float = DEFAULT_BUDGET,
    tolerance: float = DEFAULT_TOLERANCE,
    hints=None,
    seed: int = 0,
    polynomial: InertiaPolynomial | None = None,
) -> CertifiedInertiaBounds:
    """Certified enclosures of min lambda_min(M(q)) and max lambda_max(M(q)) (eqs 25-28).

    Args:
        robot: Its true model is used (the M of eq 26), over
            :func:`sfsmc.model.bounds.sampling_box` with base joints pinned.
        budget: Wall-time budget of the branch and bound [s] (the fit comes on top).
        tolerance: Stop when both enclosures are at most this wide, relative.
        hints: Joint positions (k, nv) to seed the incumbents, e.g. the sampled extremes'
            ``q_lambda_min`` and ``q_lambda_max`` of
            :func:`sfsmc.model.bounds.estimate_inertia_bounds`.
        seed: Of the Sobol points that seed the incumbents.
        polynomial: A fit of the robot's M to reuse (from :func:`robot_inertia_polynomial`).

    Raises:
        BoundsError: Bad budget or tolerance, or a model the representation does not fit.
    """
    _check_budget(budget, tolerance)
    start = time.perf_counter()
    poly = polynomial or robot_inertia_polynomial(robot)
    lo, hi = poly.box()
    low = _Search("lambda_min", _Eigen(poly, 1.0), lo, hi, tolerance)
    high = _Search("lambda_max", _Eigen(poly, -1.0), lo, hi, tolerance)
    _search_all([low, high], _hints(poly, hints), budget, seed)
    fit = poly.fit_margin
    lambda_min = (max(low.lower - fit, psd_floor(robot)), low.best + fit)
    lambda_max = (-high.best - fit, -high.lower + fit)
    return CertifiedInertiaBounds(
        lambda_min_enclosure=lambda_min,
        lambda_max_enclosure=lambda_max,
        q_lambda_min=tuple(float(v) for v in poly.to_joint(low.best_point)),
        q_lambda_max=tuple(float(v) for v in poly.to_joint(high.best_point)),
        width=max(
            _relative_width(*lambda_min, lambda_min[1]),
            _relative_width(*lambda_max, lambda_max[0]),
        ),
        converged=low.done() and high.done(),
        open_volume=(low.open_volume(), high.open_volume()),
        tolerance=tolerance,
        budget=budget,
        boxes=low.boxes + high.boxes,
        seconds=time.perf_counter() - start,
        grid_points=poly.grid_points,
        fit_residual=poly.residual,
        fit_margin=fit,
        nv=robot.nv,
    )


def certify_model_error_bounds(
    robot: Robot,
    budget: float = DEFAULT_BUDGET,
    tolerance: float = DEFAULT_TOLERANCE,
    hints=None,
    seed: int = 0,
) -> CertifiedModelErrorBounds:
    """Certified sigma = max ||I - M_hat M^-1||_2, eigenvalues of M^-1 M_hat, max lambda(M_hat).

    The true plant is the robot's true model and M_hat its nominal model (readings item 14); the
    box is that of :func:`certify_inertia_bounds`, arguments as there (``hints`` seed every
    search). When M_hat = alpha M identically (:func:`proportional_factor`, the default uniform
    mass scale on a robot without rotor inertias) sigma = |1 - alpha| and mu = alpha exactly and
    only max lambda_max(M_hat) is searched. Otherwise sigma, mu_min and mu_max are searched, and
    min lambda_min(M) too, which the widening for the fit needs; every one of them needs a
    positive lower bound of lambda_min(M) on its boxes, so they are as hard as that.
    """
    _check_budget(budget, tolerance)
    start = time.perf_counter()
    poly = robot_inertia_polynomial(robot)
    nominal = robot_inertia_polynomial(robot, nominal=True)
    difference = poly.difference(nominal)
    lo, hi = poly.box()
    alpha = proportional_factor(robot)
    mu_lo, mu_hi = _sampled_mu(poly, nominal, seed) if alpha is None else (alpha, alpha)
    searches = [_Search("lambda_max_nominal", _Eigen(nominal, -1.0), lo, hi, tolerance)]
    if alpha is None:
        searches += [
            _Search("lambda_min", _Eigen(poly, 1.0), lo, hi, tolerance),
            _Search(
                "sigma", _ModelError(poly, difference, 1 - (mu_lo + mu_hi) / 2), lo, hi, tolerance
            ),
            _Search("mu_min", _GeneralisedEigen(poly, nominal, mu_lo, 1.0), lo, hi, tolerance),
            _Search("mu_max", _GeneralisedEigen(poly, nominal, mu_hi, -1.0), lo, hi, tolerance),
        ]
    _search_all(searches, _hints(poly, hints), budget, seed)
    by_name = {s.name: s for s in searches}
    nominal_max = by_name["lambda_max_nominal"]
    fit_m, fit_d, fit_n = poly.fit_margin, difference.fit_margin, nominal.fit_margin
    enclosures = {"nominal": (-nominal_max.best - fit_n, -nominal_max.lower + fit_n)}
    if alpha is not None:  # M_hat = alpha M identically: E = (1 - alpha) I, mu = alpha
        enclosures.update(
            sigma=(abs(1 - alpha), abs(1 - alpha)), mu_min=(alpha, alpha), mu_max=(alpha, alpha)
        )
        q_sigma = poly.to_joint(np.zeros(poly.d) + (lo + hi) / 2)
    else:
        sigma, mu_min, mu_max = by_name["sigma"], by_name["mu_min"], by_name["mu_max"]
        lambda_min = by_name["lambda_min"]
        # widen for the fit: with M' = M + e_M, D' = D + e_D, E' - E = (e_D - E e_M) M'^-1, and
        # the generalised eigenvalues move by at most (|e_P| + |mu| |e_M|) / lambda_min(M')
        floor = lambda_min.lower - fit_m
        sigma_hi = -sigma.lower
        widen_sigma = (fit_d + (sigma_hi + 1) * fit_m) / floor if floor > 0 else math.inf
        mu_scale = max(abs(mu_min.best), abs(mu_max.best), 1.0)
        widen_mu = (fit_n + mu_scale * fit_m) / floor if floor > 0 else math.inf
        enclosures.update(
            sigma=(-sigma.best - widen_sigma, sigma_hi + widen_sigma),
            mu_min=(mu_min.lower - widen_mu, mu_min.best + widen_mu),
            mu_max=(-mu_max.best - widen_mu, -mu_max.lower + widen_mu),
        )
        q_sigma = poly.to_joint(sigma.best_point)
    attained = {"sigma": 0, "mu_min": 1, "mu_max": 0, "nominal": 0}
    return CertifiedModelErrorBounds(
        sigma_enclosure=enclosures["sigma"],
        mu_min_enclosure=enclosures["mu_min"],
        mu_max_enclosure=enclosures["mu_max"],
        lambda_max_nominal_enclosure=enclosures["nominal"],
        q_sigma=tuple(float(v) for v in q_sigma),
        proportional=alpha,
        width=max(_relative_width(*pair, pair[attained[key]]) for key, pair in enclosures.items()),
        converged=all(s.done() for s in searches),
        open_volume={s.name: s.open_volume() for s in searches},
        tolerance=tolerance,
        budget=budget,
        boxes=sum(s.boxes for s in searches),
        seconds=time.perf_counter() - start,
        fit_margin=max(fit_m, fit_n),
        nv=robot.nv,
    )


def psd_floor(robot: Robot) -> float:
    """0 if M(q) is positive semidefinite by construction, else -inf.

    M(q) = sum_b J_b(q)^T I_b J_b(q) + diag(armature): when every body's spatial inertia I_b is
    positive semidefinite and the armature non-negative, lambda_min(M(q)) >= 0 for every q, a
    floor for the enclosure before the search has proven more.
    """
    model = robot.model
    for j in range(1, model.njoints):
        inertia = model.inertias[j].matrix()
        if np.linalg.eigvalsh(inertia)[0] < -1e-12 * max(np.abs(inertia).max(), 1e-300):
            return -math.inf
    return 0.0 if np.all(np.asarray(model.armature) >= 0) else -math.inf


def _sampled_mu(poly: InertiaPolynomial, nominal: InertiaPolynomial, seed: int):
    """min and max over Sobol points of the eigenvalues of M^-1 M_hat (the shifts)."""
    lo, hi = poly.box()
    d = poly.d
    unit = qmc.Sobol(d, scramble=True, seed=seed).random_base2(8) if d else np.zeros((1, 0))
    x = lo + unit * (hi - lo)
    low = _mu_min(nominal.matrices(x), poly.matrices(x))
    high = -_mu_min(-nominal.matrices(x), poly.matrices(x))
    return float(low.min()), float(high.max())


def proportional_factor(robot: Robot, rtol: float = 1e-12) -> float | None:
    """alpha if the nominal model is the true one with every inertia scaled by alpha, else None.

    M(q) is linear in the bodies' spatial inertias and the armature, so if every body's
    spatial inertia and the armature of the nominal model are alpha times the true ones (same
    joints and placements), M_hat(q) = alpha M(q) for every q: the paper's uniform mass scale on
    a robot without rotor inertias (robot.toml ``mass_scale`` = 0.8, the default).
    """
    true, nominal = robot.model, robot.nominal_model
    if true.njoints != nominal.njoints:
        return None
    ratios = []
    for j in range(1, true.njoints):
        a, b = true.inertias[j].matrix(), nominal.inertias[j].matrix()
        if not np.allclose(
            true.jointPlacements[j].homogeneous,
            nominal.jointPlacements[j].homogeneous,
            rtol=0,
            atol=rtol,
        ):
            return None
        scale = np.abs(a).max()
        if scale == 0:
            if np.abs(b).max() > 0:
                return None
            continue
        ratio = float(np.vdot(a, b) / np.vdot(a, a))
        if np.abs(b - ratio * a).max() > rtol * scale:
            return None
        ratios.append(ratio)
    if not ratios or max(ratios) - min(ratios) > rtol * max(abs(r) for r in ratios):
        return None
    alpha = float(np.mean(ratios))
    armature_true, armature_nominal = np.asarray(true.armature), np.asarray(nominal.armature)
    if np.abs(armature_nominal - alpha * armature_true).max(initial=0.0) > rtol * max(
        np.abs(armature_true).max(initial=0.0), 1e-300
    ):
        return None
    return alpha
