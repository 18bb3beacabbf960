"""One sample of the SFSMC law, compiled: the surface and the explicit and implicit torque.

A sample of the law makes a few Pinocchio calls (the nominal RNEA, CRBA, Coriolis matrix) on
vectors of 2-7 entries; around them, numpy would spend more time dispatching its ~100 small
operations than Pinocchio spends on the dynamics. These functions, compiled once by numba
(``cache=True``: the machine code is kept beside the module), do each stretch of arithmetic
between two Pinocchio calls in one call. They take flat float64 arrays of ``rows * n`` entries
(one state, or a batch of states row after row) and per-joint parameters of length n, so one
run and a batch call the same code; results go to ``out`` arrays owned by the caller.

The formulas are the paper's: f and h of eqs 30 and 32 (the inner branch for |x| < delta),
the surface of eq 36 and the e-part of its derivative (eq 37 with the factor beta, readings
item 3), the reaching law of eq 41, the robust gain of eq 44 and the switching of eqs 42-43 or
66-67 (tanh, readings item 7); the implicit law's solve is :mod:`sfsmc.control.discretization`'s.
They are checked through what calls them: the law against the paper's closed-loop identities,
eqs 38 and 45 (``tests/control/test_sfsmc.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .discretization import implicit_root

#: Switching codes of :func:`sfsmc_torque`.
UNIT, TANH = 0, 1


@njit(cache=True, inline="always")
def _sig(x: float, r: float) -> float:
    """sig^r(x) = |x|^r sign(x) (eq 8)."""
    if x > 0.0:
        return x**r
    if x < 0.0:
        return -((-x) ** r)
    return 0.0


#: Indices of the scalars of :func:`sfsmc_torque`'s and :func:`sfsmc_implicit_torque`'s
#: ``params``: the paper's (eqs 41-44), the form, and the implicit law's (sampling period h,
#: order of the time-delay estimate, whether a previous sample exists, how w is found, the
#: largest share of S the reaching law may remove in one sample), then the extrapolation of the
#: estimate over its age (the samples from the disturbance it measured to the one the
#: correction meets; the predictor's weight of the slope is per joint, ``joint[5]``,
#: :meth:`MeasurementChain.slope_predictors`).
NU1, NU2, A0, A1, SIGMA, M0, SWITCHING, FORM, H, TDE, STARTED, W_MODE, STEP = range(13)
AGE = 13
PARAMS = 14
#: ``W_MODE``: w of eq 44 (divided by m0: the paper's form), or the measured residual of the
#: time-delay estimate (:func:`sfsmc_implicit_torque`).
W_EQ44, W_RESIDUAL = 0, 1
#: Rows of the implicit law's state: the S expected at this sample, the last estimate of the
#: lumped uncertainty, the robust gain, the estimate the last command used, whether the last
#: command was saturated, the estimate's low-passed change per sample (its slope) and whether
#: one estimate came before (the slope needs two), then the measurement chain's histories
#: (:func:`chain_rows`): the corrections h u sent, newest first, and the last outputs of the
#: expected-measurement and predictor filters (:mod:`sfsmc.control.measurement`).
EXPECTED, ESTIMATE, GAIN, USED, SATURATED, SLOPE, PRIMED, HISTORY = range(8)
STATE_ROWS = 7  # before the chain's rows

#: Positions in the packed chain array (:meth:`MeasurementChain.packed`).
CHAIN_NB, CHAIN_NA, CHAIN_NQ, CHAIN_LAG, CHAIN_COEFFICIENTS = range(5)


def chain_rows(chain: np.ndarray) -> tuple[int, int, int]:
    """(corrections kept, rows of each filter's outputs, first output row) of a packed chain."""
    nb, na, nq = int(chain[CHAIN_NB]), int(chain[CHAIN_NA]), int(chain[CHAIN_NQ])
    kept = max(nb, nq, 1)
    return kept, na, HISTORY + kept


def state_rows(chain: np.ndarray) -> int:
    """Rows of the implicit law's state for a packed measurement chain."""
    kept, na, _ = chain_rows(chain)
    return STATE_ROWS + kept + 2 * na


@njit(cache=True, inline="always")
def _filter_history(
    chain: np.ndarray,
    numerator: int,
    taps: int,
    denominator: int,
    order: int,
    state: np.ndarray,
    outputs: int,
    column: int,
) -> float:
    """One step of a filter [B/A] of the chain over column's corrections h u (``HISTORY``
    rows, newest first): B's taps at ``chain[numerator:]``, A's at ``chain[denominator:]``
    (A[0] = 1), its last outputs in the ``order`` rows from ``outputs``, shifted and the new
    output pushed on top; the new output."""
    out = 0.0
    for back in range(taps):
        out += chain[numerator + back] * state[HISTORY + back, column]
    for back in range(1, order):
        out -= chain[denominator + back] * state[outputs + back - 1, column]
    for back in range(order - 1, 0, -1):
        state[outputs + back, column] = state[outputs + back - 1, column]
    state[outputs, column] = out
    return out


#: Per sample, the residual's envelope keeps this share of its last value (peak hold).
W_DECAY = 0.99
#: Forms of :func:`sfsmc_torque`: eta of eq 39 (paper) or of the Slotine-Li form (shaped).
PAPER, SHAPED = 0, 1


#: Rows of :func:`surface`'s per-joint ``gains``: C1, C2, the velocity cap, f's K_a and K_b
#: and ball radius delta (eqs 30-31), whether the error wraps (a continuous joint).
C1_ROW, C2_ROW, CAP_ROW, KA_ROW, KB_ROW, DELTA_ROW, WRAP_ROW = range(7)
SURFACE_ROWS = 7


@njit(cache=True)
def surface(
    q: np.ndarray,
    v: np.ndarray,
    reference: np.ndarray,
    gains: np.ndarray,
    constants: np.ndarray,
    out: np.ndarray,
) -> None:
    """S of eq 36, the e-part of S_dot and a_r = a_d minus it (eq 37), element-wise.

    q, v: one state (n,) or states (B, n); reference: (q_d, v_d, a_d) rows (3, n), or (3, B n)
    for one reference per state (an online reference planned from each run's start); gains:
    per joint (``C1_ROW ...``, (SURFACE_ROWS, n)): C1, C2, the cap, K_a, K_b and delta of eqs
    30-31 (delta per joint: a prismatic joint's ball scales with its stroke), and whether e
    wraps into [-pi, pi] (a continuous joint: the short way round, readings item 37);
    constants: (alpha, r, beta, beta_factor) of eqs 30, 36 and readings item 3; out (3, B n):
    S, (C1 B(e) + beta C2 D^(beta-1)(e)) e_dot and a_r. e = q - q_d, e_dot = v - v_d (eq 9).
    """
    qf, vf = q.reshape(-1), v.reshape(-1)
    n = gains.shape[1]
    alpha, r, beta, beta_factor = constants[0], constants[1], constants[2], constants[3]
    per_row = reference.shape[1] != n
    for i in range(qf.shape[0]):
        j = i % n
        ri = i if per_row else j
        x = qf[i] - reference[0, ri]
        if gains[WRAP_ROW, j] > 0:
            x -= 2.0 * math.pi * math.floor((x + math.pi) / (2.0 * math.pi))
        x_dot = vf[i] - reference[1, ri]
        a = abs(x)
        delta = gains[DELTA_ROW, j]
        if a < delta:  # eq 30, inner branch, and its derivative h of eq 32
            K_a, K_b = gains[KA_ROW, j], gains[KB_ROW, j]
            power = a ** (r - 1.0)
            exp = delta**a
            f = (K_a * power + K_b * exp) * x
            h = K_a * r * power + K_b * (a * math.log(delta) + 1.0) * exp
        else:
            power = a ** (alpha - 1.0)
            f = power * x
            h = alpha * power
        d_beta = a ** (beta - 1.0)
        c1, c2, cap = gains[C1_ROW, j], gains[C2_ROW, j], gains[CAP_ROW, j]
        part = c1 * f + c2 * d_beta * x
        if abs(part) < cap:
            rate = (c1 * h + beta_factor * c2 * d_beta) * x_dot
        else:  # capped: the surface asks for the feasible speed P
            part = math.copysign(cap, part)
            rate = 0.0
        out[0, i] = x_dot + part
        out[1, i] = rate
        out[2, i] = reference[2, ri] - rate


@njit(cache=True)
def sfsmc_torque(
    surface_out: np.ndarray,
    a_d: np.ndarray,
    pinocchio_out: np.ndarray,
    coriolis: np.ndarray,
    v: np.ndarray,
    joint: np.ndarray,
    params: np.ndarray,
    tau: np.ndarray,
) -> None:
    """tau = -eta + tau0 + tau1 of eq 40, one row (state) at a time.

    surface_out: :func:`surface`'s (S, rate, a_r); pinocchio_out: C0 v + g0 by RNEA (paper
    form) or rnea(q, v, a_r) of the nominal model (shaped); coriolis: C_hat(q, v), (n, n) or
    (B, n, n) (shaped; ignored by the paper form); joint: (K1, K2, rho_w, the estimate's
    low-pass gain, unused here) (4, n); params: see ``NU1 ...``. eta = M0 (rate - a_d) -
    (C0 v + g0) (eq 39, paper) or C_hat S - rnea(a_r) (readings item 14); tau0 = -K1 Sig^nu1(S)
    - K2 Sig^nu2(S) (eq 41); w = (a0 + a1 ||v||^2 + sigma ||tau0 - eta||) / (1 - sigma)
    (eq 44); tau1 = -b(S) w (eqs 42-43) or -tanh(rho_w S / 2) w (eqs 66-67, readings item 7).
    """
    S, rate = surface_out[0], surface_out[1]
    p, vf, out = pinocchio_out.reshape(-1), v.reshape(-1), tau.reshape(-1)
    n = joint.shape[1]
    nu1, nu2, sigma, m0 = params[NU1], params[NU2], params[SIGMA], params[M0]
    shaped = params[FORM] == SHAPED
    C = coriolis.reshape(-1)
    for row in range(S.shape[0] // n):
        base = row * n
        speed2, gap2, scale = 0.0, 0.0, 0.0
        for j in range(n):
            i = base + j
            s = S[i]
            if shaped:
                cs = 0.0
                for k in range(n):
                    cs += C[row * n * n + j * n + k] * S[base + k]
                eta = cs - p[i]
            else:
                eta = m0 * (rate[i] - a_d[i if a_d.shape[0] != n else j]) - p[i]
            tau0 = -joint[0, j] * _sig(s, nu1) - joint[1, j] * _sig(s, nu2)
            out[i] = tau0 - eta  # -eta + tau0, tau1 added below
            speed2 += vf[i] * vf[i]
            gap2 += (tau0 - eta) ** 2
            scale = max(scale, abs(s))
        w = (params[A0] + params[A1] * speed2 + sigma * math.sqrt(gap2)) / (1.0 - sigma)
        if params[SWITCHING] == TANH:
            for j in range(n):
                out[base + j] -= math.tanh(0.5 * joint[2, j] * S[base + j]) * w
        elif scale > 0.0 and math.isfinite(scale):  # b(S) = S / ||S||, scaled against overflow
            norm2 = 0.0
            for j in range(n):
                norm2 += (S[base + j] / scale) ** 2
            norm = math.sqrt(norm2)
            for j in range(n):
                out[base + j] -= (S[base + j] / scale) / norm * w
        elif not math.isfinite(scale):
            for j in range(n):
                out[base + j] = math.nan


#: Iterations of :func:`_box_projection`'s active-set method before its fallback, and the
#: fallback's sweeps (projected Gauss-Seidel).
BOX_ITERATIONS, BOX_SWEEPS = 32, 2000


@njit(cache=True)
def _box_projection(
    M: np.ndarray,
    base: np.ndarray,
    u_free: np.ndarray,
    effort: np.ndarray,
    tau: np.ndarray,
    side: np.ndarray,
) -> None:
    """The correction nearest u_free in M's metric whose torque base + M u lies in the box.

    min 1/2 (u - u_free)' M (u - u_free) over |base + M u| <= effort, i.e. in tau = base + M u
    the projection of tau_free onto the box in M^-1's metric: strictly convex, one solution,
    whose conditions (KKT) say what the implicit law's per-joint clip says for M = m0 I: a joint
    inside the box gets its free correction exactly (u_j = u_free_j), a joint at its upper
    bound a correction short of it (u_j <= u_free_j), at its lower bound beyond it
    (u_j >= u_free_j). Solved by the primal-dual active-set method (Hintermueller, Ito and
    Kunisch 2002) from the clipped free torque, with projected Gauss-Seidel on tau as the
    fallback where it cycles. Writes tau (within the box) and side (+1 at the upper bound, -1
    at the lower, 0 free); the caller solves the applied correction back from tau.
    """
    n = base.shape[0]
    tau_free = base + M @ u_free
    for j in range(n):
        side[j] = 1.0 if tau_free[j] > effort[j] else (-1.0 if tau_free[j] < -effort[j] else 0.0)
    u = u_free.copy()
    converged = False
    for _ in range(BOX_ITERATIONS):
        bound = np.nonzero(side)[0]
        free = np.nonzero(side == 0.0)[0]
        u[:] = u_free
        if bound.size > 0:  # the bound joints' corrections, the free ones' kept
            rhs = np.empty(bound.size)
            block = np.empty((bound.size, bound.size))
            for a in range(bound.size):
                j = bound[a]
                rhs[a] = side[j] * effort[j] - base[j]
                for f in free:
                    rhs[a] -= M[j, f] * u_free[f]
                for b in range(bound.size):
                    block[a, b] = M[j, bound[b]]
            solved = np.linalg.solve(block, rhs)
            for a in range(bound.size):
                u[bound[a]] = solved[a]
        moved = False
        for j in range(n):
            total = base[j]
            for k in range(n):
                total += M[j, k] * u[k]
            if side[j] != 0.0:
                total = side[j] * effort[j]
            tau[j] = total
            # the active-set test, multiplier -(u_j - u_free_j) scaled by M_jj
            y = total - M[j, j] * (u[j] - u_free[j])
            new = 1.0 if y > effort[j] else (-1.0 if y < -effort[j] else 0.0)
            if new != side[j]:
                moved = True
            side[j] = new
        if not moved:
            converged = True
            break
    if converged:
        return
    # fallback: coordinate descent on 1/2 (tau - tau_free)' W (tau - tau_free), W = M^-1
    W = np.linalg.inv(M)
    for j in range(n):
        tau[j] = min(max(tau[j], -effort[j]), effort[j])
    gradient = W @ (tau - tau_free)
    for _ in range(BOX_SWEEPS):
        change = 0.0
        for j in range(n):
            new = min(max(tau[j] - gradient[j] / W[j, j], -effort[j]), effort[j])
            delta = new - tau[j]
            if delta != 0.0:
                tau[j] = new
                for k in range(n):
                    gradient[k] += W[k, j] * delta
                change = max(change, abs(delta))
        if change <= 1e-12 * (1.0 + np.max(np.abs(tau))):
            break
    for j in range(n):
        side[j] = 1.0 if tau[j] >= effort[j] else (-1.0 if tau[j] <= -effort[j] else 0.0)


@njit(cache=True)
def sfsmc_implicit_torque(
    surface_out: np.ndarray,
    pinocchio_out: np.ndarray,
    inertia: np.ndarray,
    v: np.ndarray,
    joint: np.ndarray,
    effort: np.ndarray,
    params: np.ndarray,
    chain: np.ndarray,
    state: np.ndarray,
    tau: np.ndarray,
) -> bool:
    """The implicit SFSMC law (:mod:`sfsmc.control.controllers.sfsmc`), one row (state) at a time;
    returns whether any row's command was saturated (a single state's flag, without a second
    pass over ``state[SATURATED]``).

    Per joint: the lumped uncertainty of the last sample, d_hat = S - S_expected (time-delay
    estimate, order ``params[TDE]``), extrapolated over its age (``params[AGE]`` samples) by
    its low-passed slope where ``joint[4]`` (the slope's low-pass gain) is > 0, the predictor
    then adding ``joint[5]`` slopes (readings item 38); the robust gain w,
    eq 44's (paper form, divided by m0) or the peak-held residual |d_hat - d_used| / h; the S
    of now predicted from the measured one through the measurement chain
    (:mod:`sfsmc.control.measurement`: s_now = S + [z^-1 Q/A h u] + lag d_hat, a Smith
    predictor that also knows the velocity estimator's lag; S itself with no lag); the
    implicit root S+ of S+ + h F(S+) = S_now with F = (K1 sig^nu1 + K2 sig^nu2 +
    w psi) / m_n (:func:`sfsmc.control.discretization.implicit_root`; m_n = m0 for the paper's
    form, 1 for the inertia-shaped one, whose gains are accelerations), moving S_now by at most
    ``params[STEP]`` of itself (the sampled-loop analysis may ask for less than the deadbeat
    step, :mod:`sfsmc.control.sampled_loop`); the correction u = (S+ - S_now)/h - d_hat/h,
    boxed so that tau = base + M_n u stays within the efforts (per joint for M_n = m0 I; for
    M_hat, where the torque box is no box in u, the projection of u_free onto it in M_hat's
    metric, :func:`_box_projection`: a free command is kept as it is, and a saturated one keeps
    each joint's torque on the side its free torque asks for); the S expected at the next
    measurement,
    S + [z^-d B/A h u_applied].

    pinocchio_out: C0 v + g0 (paper: base = m0 a_r + it) or rnea_hat(q, v, a_r) (shaped: base);
    inertia: M_hat(q) (n, n) or (B, n, n), upper triangle (CRBA), unused by the paper form;
    chain: :meth:`sfsmc.control.measurement.MeasurementChain.packed`; state: (state_rows, B n),
    rows ``EXPECTED ...`` then the chain's (:func:`chain_rows`), updated in place.
    """
    S, a_r = surface_out[0], surface_out[2]
    p, vf, out = pinocchio_out.reshape(-1), v.reshape(-1), tau.reshape(-1)
    Mf = inertia.reshape(-1)
    n = joint.shape[1]
    nu1, nu2, sigma, m0, h = params[NU1], params[NU2], params[SIGMA], params[M0], params[H]
    shaped = params[FORM] == SHAPED
    tanh = params[SWITCHING] == TANH
    order = int(params[TDE])
    age = params[AGE]
    step = params[STEP]  # 1: the implicit root itself
    started = params[STARTED] > 0
    residual = params[W_MODE] == W_RESIDUAL
    scale = 1.0 if shaped else m0  # F is an acceleration: the paper's torques over m0
    # the measurement chain: z^-d B (nb), A (na, A[0] = 1), Q (nq), its lag
    nb, na, nq = int(chain[CHAIN_NB]), int(chain[CHAIN_NA]), int(chain[CHAIN_NQ])
    lag = chain[CHAIN_LAG]
    b0 = CHAIN_COEFFICIENTS
    a0_, q0 = b0 + nb, b0 + nb + na
    kept = max(nb, nq, 1)
    expected_rows = HISTORY + kept  # the expected-measurement filter's outputs, newest first
    predictor_rows = expected_rows + na  # the predictor filter's outputs, newest first
    base = np.empty(n)
    diag = np.empty(n)
    lo = np.empty(n)
    hi = np.empty(n)
    u_free = np.empty(n)
    u = np.empty(n)
    shift = np.empty(n)
    any_saturated = False
    for row in range(S.shape[0] // n):
        first = row * n
        speed2, gap2 = 0.0, 0.0
        for j in range(n):
            i = first + j
            base[j] = p[i] if shaped else m0 * a_r[i] + p[i]
            diag[j] = Mf[row * n * n + j * n + j] if shaped else m0
            speed2 += vf[i] * vf[i]
            s = S[i]
            tau0 = -joint[0, j] * _sig(s, nu1) - joint[1, j] * _sig(s, nu2)
            gap2 += (tau0 + base[j]) ** 2  # tau0 - eta, -eta = base (eq 39)
        w_eq44 = (params[A0] + params[A1] * speed2 + sigma * math.sqrt(gap2)) / (1.0 - sigma)
        for j in range(n):
            i = first + j
            estimate = 0.0
            if order > 0 and started:
                d_hat = S[i] - state[EXPECTED, i]
                smoothing = joint[3, j]  # 1: the raw estimate; < 1: a first-order low-pass
                if smoothing < 1.0:
                    d_hat = state[ESTIMATE, i] + smoothing * (d_hat - state[ESTIMATE, i])
                estimate = d_hat if order == 1 else 2.0 * d_hat - state[ESTIMATE, i]
                slope_gain = joint[4, j]  # 0: none; > 0: the slope's low-pass gain
                if slope_gain > 0.0:
                    if state[PRIMED, i] > 0:
                        change = d_hat - state[ESTIMATE, i]
                        state[SLOPE, i] += slope_gain * (change - state[SLOPE, i])
                    state[PRIMED, i] = 1.0
                    estimate = d_hat + age * state[SLOPE, i]
                state[ESTIMATE, i] = d_hat
            if residual:
                change = abs(state[ESTIMATE, i] - state[USED, i]) / h if started else 0.0
                w = max(W_DECAY * state[GAIN, i], change)
            else:
                w = w_eq44 / scale
            state[GAIN, i] = w
            state[USED, i] = estimate
            shift[j] = estimate / h
            # the S of now, predicted from the measured one: the corrections it does not show
            # yet and the lumped uncertainty over the chain's lag (a Smith predictor; without
            # the estimate it settles at S = h d / Lambda, off the surface)
            s_now = S[i]
            if joint[4, j] > 0.0:  # the uncertainty of the lag's samples, extrapolated
                if nq > 0:
                    s_now += state[predictor_rows, i] + lag * state[ESTIMATE, i]
                s_now += joint[5, j] * state[SLOPE, i]  # the joint's slope predictor
            elif nq > 0:
                s_now += state[predictor_rows, i] + lag * estimate
            s_plus = implicit_root(
                s_now,
                h,
                h * w,
                joint[0, j] / scale,
                nu1,
                joint[1, j] / scale,
                nu2,
                joint[2, j],
                tanh,
            )
            if step < 1.0 and abs(s_plus - s_now) > step * abs(s_now):
                s_plus = s_now - step * s_now  # S+ lies between 0 and S_now: a share of the way
            u_free[j] = (s_plus - s_now) / h - shift[j]
            lo[j] = (-effort[j] - base[j]) / diag[j]
            hi[j] = (effort[j] - base[j]) / diag[j]
        clipped = False
        if shaped:  # the torque of the free correction; if it leaves the box, the projection
            feasible = True
            for j in range(n):
                total = base[j]
                for k in range(n):
                    a, b = min(j, k), max(j, k)
                    total += Mf[row * n * n + a * n + b] * u_free[k]
                out[first + j] = total
                state[SATURATED, first + j] = 0.0
                if abs(total) > effort[j]:
                    feasible = False
            if not feasible:
                full = np.empty((n, n))
                for j in range(n):
                    for k in range(n):
                        full[j, k] = Mf[row * n * n + min(j, k) * n + max(j, k)]
                side = np.zeros(n)
                _box_projection(full, base, u_free, effort, out[first : first + n], side)
                for j in range(n):
                    state[SATURATED, first + j] = 1.0 if side[j] != 0.0 else 0.0
                applied = np.linalg.solve(full, out[first : first + n] - base)
                for j in range(n):
                    u[j] = applied[j]
                clipped = True
            else:
                for j in range(n):
                    u[j] = u_free[j]
        else:
            for j in range(n):
                u[j] = min(max(u_free[j], lo[j]), hi[j])
                state[SATURATED, first + j] = 1.0 if u[j] != u_free[j] else 0.0
            for j in range(n):
                total = base[j] + m0 * u[j]
                if abs(total) > effort[j]:  # round-off at the bound: clip, and say so
                    total = math.copysign(effort[j], total)
                    clipped = True
                    state[SATURATED, first + j] = 1.0
                out[first + j] = total
            if clipped:  # the correction actually applied: M_n^-1 (tau - base)
                for j in range(n):
                    u[j] = (out[first + j] - base[j]) / m0
        for j in range(n):
            i = first + j
            for back in range(kept - 1, 0, -1):
                state[HISTORY + back, i] = state[HISTORY + back - 1, i]
            state[HISTORY, i] = h * u[j]
            # the next measurement is this one moved by the corrections as the chain passes
            # them on: y = [z^-d B/A h u] (the nominal loop, Lambda = I)
            expected = _filter_history(chain, b0, nb, a0_, na, state, expected_rows, i)
            state[EXPECTED, i] = S[i] + expected
            if nq > 0:  # the predictor's [Q/A h u], read as z^-1 of it at the next sample
                _filter_history(chain, q0, nq, a0_, na, state, predictor_rows, i)
            if state[SATURATED, i] > 0:
                any_saturated = True
    return any_saturated


@njit(cache=True)
def any_positive_rows(flags: np.ndarray, n: int, out: np.ndarray) -> None:
    """out[b] = any(flags[b n : (b + 1) n] > 0): per state, whether any joint's flag is set."""
    for b in range(out.size):
        hit = False
        for j in range(b * n, (b + 1) * n):
            if flags[j] > 0:
                hit = True
                break
        out[b] = hit
