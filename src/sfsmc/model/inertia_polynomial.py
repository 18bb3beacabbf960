"""M(q) as an exact trigonometric polynomial, and rigorous bounds of it on boxes of q.

Structure: across a revolute (or continuous) joint the spatial transform is affine in
(cos q, sin q), across a prismatic joint affine in q. Every entry of the inertia matrix (eq 1)
is a sum of terms J_i^T I_b J_j in which a joint's transform appears at most twice, so each
entry is a trigonometric polynomial of degree <= 2 in every angle (basis 1, cos q, sin q,
cos 2q, sin 2q) and a polynomial of degree <= 2 in every prismatic coordinate (basis 1, s, s^2,
with s = (q - centre) / half-width the coordinate scaled to [-1, 1] on the box). Joints attached
to the fixed base do not enter (:func:`sfsmc.model.bounds.sampling_box` pins them). Armature adds a
constant to the diagonal.

The coefficients are recovered exactly (up to rounding) from CRBA on a tensor grid of 5
equispaced angles per angle and s = -1, 0, 1 per prismatic coordinate, by inverting the 1-D
interpolation matrices along each axis, and the result is checked against CRBA at random joint
positions (base joints included, so their claimed invariance is checked too): a model that the
representation does not reproduce to ``CHECK_RELATIVE`` of max |M_ij| is refused with a
:class:`BoundsError` that names the joint.

:meth:`InertiaPolynomial.expand` bounds the polynomial on a batch of boxes: the value and
gradient at each centre and non-negative matrices R0 and R2 with, entry-wise for every q in the
box, ``|M(q) - M(c)| <= R0`` and ``|M(q) - M(c) - sum_k G_k (q_k - c_k)| <= R2`` (first- and
second-order remainders). They come from per-coordinate bounds of each basis function, which are
exact inequalities (Taylor with the Lagrange remainder, and the sum formulas for cos and sin;
no search for extrema is needed), combined over the tensor products term by term.

Floating point: this is not interval arithmetic. :attr:`BoxExpansion.margin` is an a-priori
rounding bound, ``ROUNDING_ULPS (terms + 4 d + 16 n) u`` times the absolute sizes involved
(u = 2^-53), which covers the sums of ``terms`` products and the LAPACK eigenvalue errors with a
wide factor; :attr:`InertiaPolynomial.fit_margin` covers the difference between this polynomial
and the exact M(q): the larger of the residual measured at the check points and CRBA's rounding
at the grid nodes (taken as ``64 n u max|M|``, assumed, not proven) amplified by the grid's
Lebesgue constant. Both are stated in [kg m^2] as spectral-norm bounds.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..exceptions import BoundsError
from .robot import Robot

#: The representation must reproduce CRBA to this fraction of max |M_ij|.
CHECK_RELATIVE = 1e-10
#: A coefficient block below this fraction of max |C| is dropped (and bounded in the radius).
DROP_RELATIVE = 1e-13
#: More grid points than this (5^angles 3^prismatic) is refused: the tensor would not fit.
MAX_GRID_POINTS = 200_000
#: Safety factor on the a-priori rounding bound (see the module docstring).
ROUNDING_ULPS = 8.0
UNIT_ROUNDOFF = 2.0**-53
#: Lebesgue constants (upper bounds) of the 1-D interpolation: 5 equispaced angles (numerically
#: 1.98885) and the nodes -1, 0, 1 on [-1, 1] (exactly 1.25).
LEBESGUE = {"angle": 2.0, "linear": 1.25}
#: Assumed CRBA rounding at a node, in units of n u max|M_ij| (not proven; see the docstring).
CRBA_ULPS = 64.0

ANGLE_NODES = 2.0 * np.pi * np.arange(5) / 5.0
LINEAR_NODES = np.array([-1.0, 0.0, 1.0])


def _basis_values(kind: str, x: np.ndarray) -> np.ndarray:
    """Basis functions of one coordinate at internal coordinates ``x``, shape (*x.shape, m)."""
    if kind == "angle":
        return np.stack([np.ones_like(x), np.cos(x), np.sin(x), np.cos(2 * x), np.sin(2 * x)], -1)
    return np.stack([np.ones_like(x), x, x * x], -1)


def _one_minus_cos(x: np.ndarray) -> np.ndarray:
    """max over |t| <= x of 1 - cos t, accurate for small x."""
    return 2.0 * np.sin(np.minimum(x, np.pi) / 2.0) ** 2


def _x_minus_sin(x: np.ndarray) -> np.ndarray:
    """An upper bound of x - sin x for x >= 0 (x^3/6 is one for every x; tighter above 0.5)."""
    return np.where(x < 0.5, x**3 / 6.0, x - np.sin(x))


def _basis_bounds(
    kind: str, c: np.ndarray, h: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-basis-function bounds on [c - h, c + h], each of shape (B, m).

    Returns a = f(c), b = f'(c), eps >= max |f(c + t) - f(c)|, and
    rho >= max |f(c + t) - f(c) - f'(c) t| over |t| <= h.

    For f = cos(m x): f(c + t) - f(c) = cos(mc)(cos(mt) - 1) - sin(mc) sin(mt), and the
    remainder is cos(mc)(cos(mt) - 1) - sin(mc)(sin(mt) - mt); |cos(mt) - 1|, |sin(mt)| and
    |sin(mt) - mt| grow with |t| up to the caps used, so the bounds hold for every t in the
    interval (sin(m x) likewise with the roles of cos(mc) and sin(mc) swapped).
    """
    if kind == "linear":
        zero, one = np.zeros_like(c), np.ones_like(c)
        a = np.stack([one, c, c * c], -1)
        b = np.stack([zero, one, 2 * c], -1)
        eps = np.stack([zero, h, 2 * np.abs(c) * h + h * h], -1)
        rho = np.stack([zero, zero, h * h], -1)
        return a, b, eps, rho
    columns = [(np.ones_like(c), np.zeros_like(c), np.zeros_like(c), np.zeros_like(c))]
    for m in (1.0, 2.0):
        cm, sm = np.cos(m * c), np.sin(m * c)
        x = m * h
        omc, xms, sin_cap = _one_minus_cos(x), _x_minus_sin(x), np.sin(np.minimum(x, np.pi / 2))
        for value, other, slope in ((cm, sm, -m * sm), (sm, cm, m * cm)):
            eps = np.minimum(np.abs(value) * omc + np.abs(other) * sin_cap, 1.0 + np.abs(value))
            rho = np.minimum(np.abs(value) * omc + np.abs(other) * xms, eps + np.abs(slope) * h)
            columns.append((value, slope, eps, rho))
    return tuple(np.stack([col[i] for col in columns], -1) for i in range(4))


def _step(tensors: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Contract the leading axis: tensors (B, K, m, R) with vectors (B, K, m) -> (B, K, R)."""
    return np.matmul(vectors[:, :, None, :], tensors)[:, :, 0, :]


def _contract(tensor: np.ndarray, base: Sequence[np.ndarray], slot=None):
    """T(base) and, if ``slot`` is given, T with axis i's vector replaced by ``slot[i]``.

    ``tensor`` is (m_1, ..., m_g, P) and every vector (B, m_i). Returns (B, P) and, with a
    slot, (B, g, P), contracting one axis at a time (the partial sums are carried along).
    """
    g = tensor.ndim - 1
    flat = tensor.reshape(tensor.shape[0], -1)
    batch = len(base[0])
    first = base[0][:, None, :] if slot is None else np.stack([base[0], slot[0]], axis=1)
    state = (first.reshape(-1, first.shape[-1]) @ flat).reshape(batch, first.shape[1], -1)
    for i in range(1, g):
        m = tensor.shape[i]
        state = state.reshape(batch, state.shape[1], m, -1)
        vectors = np.broadcast_to(base[i][:, None, :], (batch, state.shape[1], m))
        contracted = _step(state, vectors)
        if slot is not None:
            contracted = np.concatenate([contracted, _step(state[:, :1], slot[i][:, None, :])], 1)
        state = contracted
    if slot is None:
        return state[:, 0], None
    return state[:, 0], state[:, 1:]


def _contract_dual(
    tensor: np.ndarray,
    base: Sequence[np.ndarray],
    eps: Sequence[np.ndarray],
    rho: Sequence[np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """T(A), T(A + eps), sum_i T(eps in slot i), sum_i T(rho in slot i), each (B, P).

    The slot sums are carried as the first-order parts of dual numbers, so the cost does not
    grow with the number of axes.
    """
    g = tensor.ndim - 1
    batch = len(base[0])
    flat = tensor.reshape(tensor.shape[0], -1)
    first = np.stack([base[0], base[0] + eps[0], eps[0], rho[0]], axis=1)  # (B, 4, m)
    state = (first.reshape(-1, first.shape[-1]) @ flat).reshape(batch, 4, -1)
    for i in range(1, g):
        m = tensor.shape[i]
        state = state.reshape(batch, 4, m, -1)
        a, widened = base[i], base[i] + eps[i]
        contracted = _step(state, np.stack([a, widened, a, a], axis=1))
        contracted[:, 2:] += _step(state[:, :1], np.stack([eps[i], rho[i]], 1))
        state = contracted
    return state[:, 0], state[:, 1], state[:, 2], state[:, 3]


@dataclass(frozen=True)
class _Group:
    """Entries of M (packed indices) that depend on the same coordinates (axes)."""

    entries: np.ndarray
    axes: tuple[int, ...]
    tensor: np.ndarray
    absolute: np.ndarray
    curvature: np.ndarray  # per axis: sum of |C| m^2 / 2 over the terms that vary along it


@dataclass(frozen=True)
class BoxExpansion:
    """Bounds of M on a batch of B boxes (see :meth:`InertiaPolynomial.expand`), [kg m^2].

    Attributes:
        value: M(c) at the centres, (B, n, n).
        gradient: dM/dx_k at the centres per internal coordinate, (B, d, n, n).
        radius0, radius2: Entry-wise bounds of |M(q) - M(c)| and of
            |M(q) - M(c) - sum_k G_k (x_k - c_k)| over the box, (B, n, n).
        linear: Entry-wise bound of |sum_k G_k (x_k - c_k)|, (B, n, n).
        variation: An estimate of how much M can change along each coordinate in the box
            (first-order change plus curvature), the split heuristic, (B, d).
        margin: Rounding bound on any eigenvalue or norm built from these, (B,).
    """

    value: np.ndarray
    gradient: np.ndarray
    radius0: np.ndarray
    radius2: np.ndarray
    linear: np.ndarray
    variation: np.ndarray
    margin: np.ndarray


@dataclass(frozen=True)
class InertiaPolynomial:
    """M(q) on the free coordinates as a sum of coefficient matrices times basis products.

    Internal coordinates x (length d, one per free joint in ``joints``): the angle itself
    [rad] for a revolute or continuous joint, s = (q - centre) / half-width in [-1, 1] for a
    prismatic one. Other joints are held at ``fixed`` (they do not change M).

    Attributes:
        n: Size of M (robot.nv).
        joints: Index in q of each free coordinate; kinds: ``angle`` or ``linear`` for each.
        lower, upper: The joint box of each free coordinate [rad or m].
        fixed: Joint positions (length n) used for the coordinates that are not free.
        groups: Coefficient tensors by dependency set.
        dropped: Entry-wise bound of the dropped coefficients (added to every radius).
        terms: Largest number of products summed for one entry.
        fit_margin: Spectral-norm bound of |this polynomial - M(q)| [kg m^2].
        residual: Max |polynomial - CRBA| at the check points over max |M_ij|.
        grid_points: CRBA calls made on the grid.
        scale: max |M_ij| over the grid [kg m^2].
    """

    n: int
    joints: tuple[int, ...]
    kinds: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    fixed: np.ndarray
    groups: tuple[_Group, ...]
    dropped: np.ndarray
    terms: int
    fit_margin: float
    residual: float
    grid_points: int
    scale: float

    @property
    def d(self) -> int:
        return len(self.joints)

    # -- coordinates ---------------------------------------------------------------------------
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of the box in internal coordinates."""
        lo = np.where(np.array(self.kinds) == "angle", self.lower, -1.0)
        hi = np.where(np.array(self.kinds) == "angle", self.upper, 1.0)
        return lo.astype(float), hi.astype(float)

    def to_internal(self, q: np.ndarray) -> np.ndarray:
        """Internal coordinates of joint positions ``q`` (..., n) -> (..., d)."""
        q = np.asarray(q, dtype=float)[..., list(self.joints)]
        mid, half = (self.upper + self.lower) / 2, (self.upper - self.lower) / 2
        linear = np.array(self.kinds) == "linear"
        return np.where(linear, (q - mid) / np.where(linear, half, 1.0), q)

    def to_joint(self, x: np.ndarray) -> np.ndarray:
        """Joint positions (..., n) of internal coordinates (..., d), others at ``fixed``."""
        x = np.asarray(x, dtype=float)
        mid, half = (self.upper + self.lower) / 2, (self.upper - self.lower) / 2
        linear = np.array(self.kinds) == "linear"
        q = np.broadcast_to(self.fixed, (*x.shape[:-1], self.n)).copy()
        q[..., list(self.joints)] = np.where(linear, mid + half * x, x)
        return q

    # -- evaluation ----------------------------------------------------------------------------
    def _unpack(self, packed: np.ndarray) -> np.ndarray:
        """(..., P) packed upper triangle -> (..., n, n) symmetric."""
        rows, cols = np.triu_indices(self.n)
        out = np.zeros((*packed.shape[:-1], self.n, self.n))
        out[..., rows, cols] = packed
        out[..., cols, rows] = packed
        return out

    def matrices(self, x: np.ndarray) -> np.ndarray:
        """M at internal coordinates ``x`` (B, d), shape (B, n, n) [kg m^2]."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        values = [_basis_values(kind, x[:, k]) for k, kind in enumerate(self.kinds)]
        packed = np.zeros((len(x), self.n * (self.n + 1) // 2))
        for group in self.groups:
            if not group.axes:
                packed[:, group.entries] = group.tensor[None, :]
                continue
            value, _ = _contract(group.tensor, [values[a] for a in group.axes])
            packed[:, group.entries] = value
        return self._unpack(packed)

    def expand(self, centre: np.ndarray, half: np.ndarray) -> BoxExpansion:
        """Value, gradient and remainder radii on boxes ``centre +- half`` (B, d) each.

        With a_k, b_k, eps_k, rho_k the per-coordinate bounds of :func:`_basis_bounds` and A = |a|,
        a product of basis functions prod_k f_k is, for every x in the box,
        ``|prod f(x) - prod a| <= prod (A + eps) - prod A`` and
        ``|prod f(x) - prod a - sum_k b_k t_k prod_{j != k} a_j| <=
        sum_k rho_k prod_{j != k} A_j + prod (A + eps) - prod A - sum_k eps_k prod_{j != k} A_j``
        (expand prod (a + e) with |e_k| <= eps_k and e_k = b_k t_k + r_k, |r_k| <= rho_k).
        Summed with |C| over the products this gives R0 and R2.
        """
        centre, half = np.atleast_2d(centre), np.atleast_2d(half)
        batch, d, n = len(centre), self.d, self.n
        p = n * (n + 1) // 2
        per_axis = [
            _basis_bounds(kind, centre[:, k], half[:, k]) for k, kind in enumerate(self.kinds)
        ]
        value = np.zeros((batch, p))
        gradient = np.zeros((batch, d, p))
        absolute = np.zeros((batch, p))  # T|C|(A)
        widened = np.zeros((batch, p))  # T|C|(A + eps)
        first = np.zeros((batch, p))  # sum_k T|C| with eps_k in slot k
        second = np.zeros((batch, p))  # sum_k T|C| with rho_k in slot k
        curvature = np.zeros((batch, d))
        for group in self.groups:
            e = group.entries
            if not group.axes:
                value[:, e] = group.tensor
                absolute[:, e] = widened[:, e] = group.absolute
                continue
            axes = list(group.axes)
            a = [per_axis[k][0] for k in axes]
            v, slot = _contract(group.tensor, a, [per_axis[k][1] for k in axes])
            value[:, e] = v
            gradient[np.ix_(range(batch), axes, e)] = slot
            sums = _contract_dual(
                group.absolute,
                [np.abs(x) for x in a],
                [per_axis[k][2] for k in axes],
                [per_axis[k][3] for k in axes],
            )
            absolute[:, e], widened[:, e], first[:, e], second[:, e] = sums
            curvature[:, axes] += group.curvature
        dropped = self.dropped[np.triu_indices(n)]
        radius0 = np.maximum(widened - absolute, 0.0) + dropped
        linear = np.einsum("bkp,bk->bp", np.abs(gradient), half)
        radius2 = np.maximum(second + widened - absolute - first, 0.0)
        radius2 = np.minimum(radius2 + dropped, radius0 + linear)
        gamma = ROUNDING_ULPS * (self.terms + 4 * d + 16 * n) * UNIT_ROUNDOFF
        sizes = widened + absolute + first + second + dropped
        margin = gamma * np.linalg.norm(self._unpack(sizes), axis=(1, 2))
        # split heuristic: first-order change plus a curvature estimate along each coordinate
        variation = np.abs(gradient).sum(-1) * half + curvature * half**2
        return BoxExpansion(
            value=self._unpack(value),
            gradient=self._unpack(gradient),
            radius0=self._unpack(radius0),
            radius2=self._unpack(radius2),
            linear=self._unpack(linear),
            variation=variation,
            margin=margin,
        )

    def combination(self, other: InertiaPolynomial, a: float, b: float) -> InertiaPolynomial:
        """The polynomial of a self + b other (same coordinates), e.g. M - M_hat."""
        if self.joints != other.joints or self.kinds != other.kinds or self.n != other.n:
            raise BoundsError("the two inertia polynomials have different coordinates")
        dense = a * _densify(self) + b * _densify(other)
        return _from_dense(
            dense,
            self,
            fit_margin=abs(a) * self.fit_margin + abs(b) * other.fit_margin,
            residual=max(self.residual, other.residual),
            extra_dropped=abs(a) * self.dropped + abs(b) * other.dropped,
        )

    def difference(self, other: InertiaPolynomial) -> InertiaPolynomial:
        """The polynomial of self - other, e.g. M - M_hat."""
        return self.combination(other, 1.0, -1.0)


def _densify(poly: InertiaPolynomial) -> np.ndarray:
    """The full coefficient tensor (m_1, ..., m_d, P) of a grouped polynomial."""
    shape = tuple(5 if kind == "angle" else 3 for kind in poly.kinds)
    dense = np.zeros((*shape, poly.n * (poly.n + 1) // 2))
    for group in poly.groups:
        index = tuple(slice(None) if k in group.axes else 0 for k in range(poly.d))
        dense[index][..., group.entries] = group.tensor  # dense[index] is a view
    return dense


def _from_dense(
    dense: np.ndarray,
    template: InertiaPolynomial | None,
    *,
    fit_margin: float,
    residual: float,
    extra_dropped: np.ndarray | None = None,
    **fields,
) -> InertiaPolynomial:
    """Group the entries of a dense coefficient tensor by the coordinates they depend on."""
    d = dense.ndim - 1
    p = dense.shape[-1]
    n = round((math.sqrt(8 * p + 1) - 1) / 2)
    biggest = float(np.abs(dense).max()) if dense.size else 0.0
    threshold = DROP_RELATIVE * biggest
    dropped_packed = np.zeros(p)
    depends = np.zeros((d, p), bool)
    for k in range(d):
        moving = np.moveaxis(dense, k, 0)[1:]  # coefficients of the non-constant functions
        depends[k] = np.abs(moving).reshape(-1, p).max(0) > threshold if moving.size else False
    groups, terms = [], 1
    for key in sorted({tuple(np.flatnonzero(depends[:, j])) for j in range(p)}):
        entries = np.array([j for j in range(p) if tuple(np.flatnonzero(depends[:, j])) == key])
        kept = dense[..., entries]
        index = tuple(slice(None) if k in key else 0 for k in range(d))
        tensor = kept[index].copy()
        # what the constant slice of the dropped axes leaves out is bounded in ``dropped``
        rest = np.abs(kept).reshape(-1, len(entries)).sum(0) - np.abs(tensor).reshape(
            -1, len(entries)
        ).sum(0)
        dropped_packed[entries] += np.maximum(rest, 0.0) * (1 + 1e-12)
        groups.append(
            _Group(entries, tuple(int(a) for a in key), tensor, np.abs(tensor), _curvature(tensor))
        )
        terms = max(terms, int(np.prod(tensor.shape[:-1])) if key else 1)
    rows, cols = np.triu_indices(n)
    dropped = np.zeros((n, n))
    dropped[rows, cols] = dropped_packed
    dropped[cols, rows] = dropped_packed
    if extra_dropped is not None:
        dropped = dropped + extra_dropped
    base = (
        {}
        if template is None
        else {
            "n": template.n,
            "joints": template.joints,
            "kinds": template.kinds,
            "lower": template.lower,
            "upper": template.upper,
            "fixed": template.fixed,
            "grid_points": template.grid_points,
            "scale": template.scale,
        }
    )
    base.update(fields)
    return InertiaPolynomial(
        groups=tuple(groups),
        dropped=dropped,
        terms=terms,
        fit_margin=fit_margin,
        residual=residual,
        **base,
    )


def _curvature(tensor: np.ndarray) -> np.ndarray:
    """Per axis, sum of |C| (m^2 / 2) over the terms whose basis function on it is not 1."""
    out = []
    for k in range(tensor.ndim - 1):
        moving = np.abs(np.moveaxis(tensor, k, 0))
        size = moving.shape[0]
        weights = np.array([0.0, 0.5, 0.5, 2.0, 2.0]) if size == 5 else np.array([0.0, 0.0, 1.0])
        out.append(float(np.tensordot(weights, moving.reshape(size, -1).sum(1), 1)))
    return np.array(out)


def fit_inertia_polynomial(
    mass: Callable[[np.ndarray], np.ndarray],
    lower: np.ndarray,
    upper: np.ndarray,
    kinds: Sequence[str],
    joint_names: Sequence[str],
    check_lower: np.ndarray,
    check_upper: np.ndarray,
    *,
    check_points: int = 64,
    seed: int = 0,
    label: str = "robot",
) -> InertiaPolynomial:
    """Recover the trigonometric-polynomial representation of ``mass`` and check it.

    Args:
        mass: Joint positions (k, n) -> symmetric inertia matrices (k, n, n) [kg m^2].
        lower, upper: The box [rad or m]; coordinates with lower == upper are held fixed.
        kinds: Per joint ``revolute``, ``continuous`` or ``prismatic``.
        joint_names: For the error message.
        check_lower, check_upper: Where to draw the check points (base joints free here).
        check_points: Random joint positions the representation must reproduce.

    Raises:
        BoundsError: The grid would exceed ``MAX_GRID_POINTS``, or the representation does not
            reproduce ``mass`` to ``CHECK_RELATIVE`` (the message names the joint).
    """
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    n = len(lower)
    free = np.flatnonzero(upper > lower)
    axis_kinds = tuple("linear" if kinds[j] == "prismatic" else "angle" for j in free)
    sizes = [5 if kind == "angle" else 3 for kind in axis_kinds]
    grid_points = int(np.prod(sizes)) if sizes else 1
    if grid_points > MAX_GRID_POINTS:
        raise BoundsError(
            f"{label}: {len(free)} moving joints need {grid_points} CRBA grid points for the "
            f"certified bounds, more than {MAX_GRID_POINTS}; lock joints to certify this robot"
        )
    fixed = np.where(upper > lower, (lower + upper) / 2, lower)
    template = dict(
        n=n,
        joints=tuple(int(j) for j in free),
        kinds=axis_kinds,
        lower=lower[free].copy(),
        upper=upper[free].copy(),
        fixed=fixed,
        grid_points=grid_points,
    )
    nodes = [ANGLE_NODES if kind == "angle" else LINEAR_NODES for kind in axis_kinds]
    shell = InertiaPolynomial(
        groups=(),
        dropped=np.zeros((n, n)),
        terms=1,
        fit_margin=0.0,
        residual=0.0,
        scale=1.0,
        **template,
    )
    grid = np.array(list(itertools.product(*nodes))) if sizes else np.zeros((1, 0))
    stack = mass(shell.to_joint(grid))
    scale = float(np.abs(stack).max())
    rows, cols = np.triu_indices(n)
    coefficients = stack[:, rows, cols].reshape((*sizes, len(rows)))
    for k, kind in enumerate(axis_kinds):
        inverse = np.linalg.inv(_basis_values(kind, nodes[k]))
        coefficients = np.moveaxis(np.tensordot(inverse, coefficients, axes=([1], [k])), 0, k)
    crba_error = CRBA_ULPS * n * UNIT_ROUNDOFF * scale
    lebesgue = float(np.prod([LEBESGUE[kind] for kind in axis_kinds]))
    provisional = _from_dense(
        coefficients, None, fit_margin=0.0, residual=0.0, scale=scale, **template
    )
    rng = np.random.default_rng(seed)
    q_check = rng.uniform(check_lower, check_upper, (check_points, n))
    deviation = _deviation(provisional, mass, q_check)
    if deviation > CHECK_RELATIVE * scale:
        joint = _worst_joint(mass, kinds, lower, upper, check_lower, check_upper, rng)
        kind = kinds[joint]
        base = bool(upper[joint] == lower[joint])
        of = "" if kind == "prismatic" else "cos, sin of "
        rule = (
            f"M(q) changes with joint '{joint_names[joint]}' ({kind}), which is held fixed "
            "(a joint attached to the base cannot change M)"
            if base
            else f"M(q) is not a polynomial of degree <= 2 in {of}joint '{joint_names[joint]}' "
            f"({kind})"
        )
        raise BoundsError(
            f"{label}: {rule}: the trigonometric-polynomial fit differs from CRBA by "
            f"{deviation / scale:.1e} of max |M_ij| (must be <= {CHECK_RELATIVE:g}); the "
            "certified bounds need that structure"
        )
    entry_margin = 4.0 * max(deviation, (lebesgue + 1.0) * crba_error)
    return _from_dense(
        coefficients,
        provisional,
        fit_margin=n * entry_margin,
        residual=deviation / scale if scale > 0 else 0.0,
    )


def _deviation(poly: InertiaPolynomial, mass: Callable, q: np.ndarray) -> float:
    """max |poly - mass| over the rows of ``q``, entry-wise [kg m^2]."""
    return float(np.abs(poly.matrices(poly.to_internal(q)) - mass(q)).max())


def _worst_joint(
    mass: Callable,
    kinds: Sequence[str],
    lower: np.ndarray,
    upper: np.ndarray,
    check_lower: np.ndarray,
    check_upper: np.ndarray,
    rng: np.random.Generator,
) -> int:
    """The joint along which M departs most from the claimed structure (1-D sweeps).

    Along joint j, with the others held at random positions, M must be a degree-2
    trigonometric polynomial of the angle (a degree-2 polynomial of a prismatic coordinate, a
    constant for a held joint); the least-squares residual of that fit on 11 points measures
    how far it is, independently of the other joints.
    """
    worst, joint = -1.0, 0
    for j in np.flatnonzero(check_upper > check_lower):
        held = upper[j] == lower[j]
        t = rng.uniform(check_lower[j], check_upper[j], 11)
        deviation = 0.0
        for _ in range(2):
            q = np.repeat(rng.uniform(check_lower, check_upper)[None, :], len(t), axis=0)
            q[:, j] = t
            values = mass(q).reshape(len(t), -1)
            if held:
                basis = np.ones((len(t), 1))
            elif kinds[j] == "prismatic":
                mid, half = (upper[j] + lower[j]) / 2, (upper[j] - lower[j]) / 2
                basis = _basis_values("linear", (t - mid) / half)
            else:
                basis = _basis_values("angle", t)
            fit, *_ = np.linalg.lstsq(basis, values, rcond=None)
            deviation = max(deviation, float(np.abs(basis @ fit - values).max()))
        if deviation > worst:
            worst, joint = deviation, int(j)
    return joint


def robot_inertia_polynomial(
    robot: Robot, nominal: bool = False, check_points: int = 64, seed: int = 0
) -> InertiaPolynomial:
    """The representation of the robot's true (or nominal) M(q) on the certified box.

    The box is :func:`sfsmc.model.bounds.sampling_box` with base joints pinned; the check points
    draw the base joints too.
    """
    from .bounds import sampling_box

    model, data = (
        (robot.nominal_model, robot.nominal_data) if nominal else (robot.model, robot.data)
    )

    def mass(q: np.ndarray) -> np.ndarray:
        configs = robot.configuration(q)
        stack = np.empty((len(q), robot.nv, robot.nv))
        for k in range(len(q)):
            stack[k] = pin.crba(model, data, configs[k])
        return np.triu(stack) + np.swapaxes(np.triu(stack, 1), 1, 2)

    lower, upper = sampling_box(robot, include_base_joints=False)
    check_lower, check_upper = sampling_box(robot, include_base_joints=True)
    return fit_inertia_polynomial(
        mass,
        lower,
        upper,
        [joint.kind for joint in robot.joints],
        robot.joint_names,
        check_lower,
        check_upper,
        check_points=check_points,
        seed=seed,
        label=f"{robot.name}{' (nominal)' if nominal else ''}",
    )
