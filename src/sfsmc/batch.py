"""Batched closed loops: B runs of SFSMC on the true plant, advanced together.

The same loop as :func:`sfsmc.simulate.simulate` (a zero-order-hold controller every ``dt``,
``substeps`` classical RK4 steps on ABA between samples, the disturbance d(t) of eq 1 in
continuous time), with every array one axis longer: states are (B, n). The controller is
SFSMC (eqs 36-44, both forms) vectorised over the batch in numpy: :class:`BatchSFSMC` calls the
element-wise :mod:`sfsmc.switching` on (B, n) arrays, so it shares their math with
:class:`sfsmc.controllers.SFSMC`. The rigid-body work is Pinocchio's: ``abaInParallel`` /
``rneaInParallel`` on a ``ModelPool`` when the bindings have them (Pinocchio >= 3), else one
``aba`` / ``rnea`` call per run (:class:`BatchDynamics`).

Each run may have its own true plant (``plants``: one Pinocchio model per run, e.g. link masses
scaled by an uncertainty draw, :func:`scale_model_masses`); the controller's nominal model is
the robot's, shared. A run that diverges (a non-finite state or torque, or a velocity above
:data:`sfsmc.simulate.DIVERGENCE_VELOCITY`) is recorded in :class:`BatchResult` with the time
and the reason, not raised: its state is parked on the reference so that the others go on.

Per-run indices are accumulated on line (settling times to the delta-ball and to a tolerance,
reaching time of ||S||, peaks, saturation), so a batch of thousands of 10 s runs does not keep
its trajectories; ``record=True`` keeps them too, for :meth:`BatchResult.simulation_result`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .controllers.sfsmc import SFSMC
from .disturbances import Disturbance
from .exceptions import ScenarioError
from .robot import Robot
from .simulate import DIVERGENCE_VELOCITY, SimulationResult, check_settings, rk4_step
from .trajectories import Reference

BACKENDS = ("auto", "parallel", "loop")


def has_parallel_dynamics() -> bool:
    """Whether the bindings have ``ModelPool``, ``abaInParallel`` and ``rneaInParallel``."""
    return all(hasattr(pin, name) for name in ("ModelPool", "abaInParallel", "rneaInParallel"))


class BatchDynamics:
    """ABA and RNEA of one Pinocchio model on B states at once.

    Args:
        model: The model (copied into a ``ModelPool`` by the parallel backend).
        backend: ``parallel`` (``abaInParallel`` / ``rneaInParallel``), ``loop`` (one call per
            state), or ``auto`` (parallel when available).
        threads: Threads of the parallel backend (OpenMP); 1 when processes already share the
            cores.
    """

    def __init__(self, model: pin.Model, backend: str = "auto", threads: int = 1) -> None:
        if backend not in BACKENDS:
            raise ScenarioError(f"backend = {backend!r} is not one of {', '.join(BACKENDS)}")
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ScenarioError(f"threads = {threads!r} must be an integer >= 1")
        if backend == "auto":
            backend = "parallel" if has_parallel_dynamics() else "loop"
        elif backend == "parallel" and not has_parallel_dynamics():
            raise ScenarioError(
                f"backend = 'parallel' needs pin.ModelPool and pin.abaInParallel, which "
                f"Pinocchio {pin.__version__} does not have (use 'loop')"
            )
        self.model, self.backend, self.threads = model, backend, threads
        if backend == "parallel":
            self._pool = pin.ModelPool(model, threads)
        else:
            self._data = model.createData()

    def aba(self, config: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Accelerations M^-1 (tau - C v - g), shapes (B, nq), (B, nv), (B, nv) -> (B, nv)."""
        if self.backend == "parallel":
            out = pin.abaInParallel(self.threads, self._pool, config.T, v.T, tau.T)
            return out.reshape(self.model.nv, len(v)).T  # a (B,) vector when nv = 1
        out = np.empty_like(v)
        for b in range(len(v)):
            out[b] = pin.aba(self.model, self._data, config[b], v[b], tau[b])
        return out

    def rnea(self, config: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Torques M a + C v + g [N m], shapes (B, nq), (B, nv), (B, nv) -> (B, nv)."""
        if self.backend == "parallel":
            out = pin.rneaInParallel(self.threads, self._pool, config.T, v.T, a.T)
            return out.reshape(self.model.nv, len(v)).T
        out = np.empty_like(v)
        for b in range(len(v)):
            out[b] = pin.rnea(self.model, self._data, config[b], v[b], a[b])
        return out


def scale_model_masses(model: pin.Model, factor: float) -> pin.Model:
    """A copy of ``model`` with every body's mass and rotational inertia times ``factor``.

    Scaling mass and inertia tensor together keeps each body's centre of mass, as
    :func:`sfsmc.uncertainty.scale_link_inertias` does on the URDF; one factor for all links
    commutes with the merging of links across fixed (and locked) joints, so this equals
    rebuilding from the scaled URDF. Rotor inertias (``model.armature``) are not scaled: they
    are taken as known (see :mod:`sfsmc.uncertainty`).
    """
    if not (math.isfinite(factor) and factor > 0):
        raise ScenarioError(f"mass factor = {factor} must be finite and > 0")
    scaled = model.copy()
    for i in range(1, scaled.njoints):
        body = scaled.inertias[i]
        scaled.inertias[i] = pin.Inertia(
            body.mass * factor, body.lever.copy(), body.inertia * factor
        )
    return scaled


class BatchSFSMC:
    """SFSMC (eqs 36-44) evaluated on B states at once; the same law as :class:`SFSMC`.

    Built from a designed :class:`SFSMC` (its gains, form, sigma, m0 and nominal model), it
    computes ``tau`` of eq 40 and S of eq 36 for states of shape (B, n) against one reference
    sample. The nominal RNEA runs through :class:`BatchDynamics`; the inertia-shaped form's
    Coriolis matrix C_hat(q, q_dot) is one ``computeCoriolisMatrix`` call per state.
    """

    def __init__(self, controller: SFSMC, backend: str = "auto", threads: int = 1) -> None:
        robot, gains = controller.robot, controller.gains
        n = robot.nv
        self.robot, self.gains, self.form = robot, gains, controller.form
        self.sigma, self.m0 = controller.sigma, controller.m0
        self._controller = controller
        self._rho_w = gains.vector("rho_w", n)
        self._nominal = BatchDynamics(robot.nominal_model, backend, threads)
        self._model, self._data = robot.nominal_model, robot.nominal_model.createData()

    def __call__(
        self, q: np.ndarray, v: np.ndarray, q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(tau, S) for states q, v (B, n) and one reference sample q_d, v_d, a_d (n,)."""
        S, rate = self._controller.surface(q - q_d, v - v_d)  # eqs 36-37, shared with SFSMC
        config = self.robot.configuration(q)
        if self.form == "paper":
            # eta of eq 39: C0 q_dot + g0, RNEA with zero acceleration
            nominal = self._nominal.rnea(config, v, np.zeros_like(v))
            eta = self.m0 * (rate - a_d) - nominal
        else:
            a_r = a_d - rate
            # M_hat a_r + C_hat v_r + g_hat = rnea(q, v, a_r) + C_hat (v_r - v), v_r - v = -S
            rnea = self._nominal.rnea(config, v, a_r)
            coriolis_s = np.empty_like(S)
            for b in range(len(S)):
                coriolis = pin.computeCoriolisMatrix(self._model, self._data, config[b], v[b])
                coriolis_s[b] = coriolis @ S[b]
            eta = -(rnea - coriolis_s)
        g = self.gains
        tau0 = self._controller.reaching_law(S)  # eq 41
        w = (
            g.a0 + g.a1 * np.sum(v * v, axis=1) + self.sigma * np.linalg.norm(tau0 - eta, axis=1)
        ) / (1.0 - self.sigma)  # eq 44
        # b(S) of eq 43 row by row, or psi of eq 67 as tanh (NOTES item 7)
        unit = g.switching == "unit"
        direction = unit_directions(S) if unit else np.tanh(0.5 * self._rho_w * S)
        tau1 = -direction * w[:, None]  # eq 42 (unit) or eq 66 (tanh)
        return -eta + tau0 + tau1, S  # eq 40


def unit_directions(s: np.ndarray) -> np.ndarray:
    """b(S) = S / ||S|| of eq 43 for each row of ``s`` (B, n); 0 for a zero row.

    As :func:`sfsmc.switching.unit_direction`: each row is scaled by its largest entry first,
    so neither huge nor subnormal entries break the norm; a non-finite row gives NaN.
    """
    scale = np.max(np.abs(s), axis=1, initial=0.0)
    safe = np.where((scale > 0) & np.isfinite(scale), scale, 1.0)
    t = s / safe[:, None]
    norm = np.sqrt(np.sum(t * t, axis=1))
    out = t / np.where(norm > 0, norm, 1.0)[:, None]
    out[scale == 0] = 0.0
    out[~np.isfinite(scale)] = np.nan
    return out


@dataclass
class BatchResult:
    """Per-run indices of a batch of B closed loops (and, if recorded, the trajectories).

    Times [s], errors [rad], torques [N m]; arrays of shape (B,) or (B, n).

    Attributes:
        t: Sample times (K+1,).
        settling_time_delta: First time after which every |e_i| <= delta for the rest of the
            run (the ball T_max bounds, NOTES item 6); inf if never, or if the run diverged.
        settling_time_tolerance: The same for |e_i| <= tolerance.
        reaching_time: First time after which ||S|| <= s_tolerance for the rest of the run.
        max_abs_error, final_abs_error: max_k |e_i| and |e_i| at the last sample.
        max_abs_torque: max_k |tau_i| (applied torque).
        saturated_fraction: Fraction of samples where the effort limit clipped the command.
        over_effort: The command exceeded the URDF effort limit at some sample (clipped when
            ``effort_limits`` is on, else applied as commanded).
        diverged: The run diverged; ``diverged_at`` [s] and ``divergence`` (a one-line reason)
            say when and why (NaN and "" otherwise).
        trajectories: With ``record=True``: ``q, v, tau, tau_commanded, e, S`` (B, K+1, n),
            NaN after a divergence; else None.
    """

    t: np.ndarray
    delta: float
    tolerance: float
    s_tolerance: float
    settling_time_delta: np.ndarray
    settling_time_tolerance: np.ndarray
    reaching_time: np.ndarray
    max_abs_error: np.ndarray
    final_abs_error: np.ndarray
    max_abs_torque: np.ndarray
    saturated_fraction: np.ndarray
    over_effort: np.ndarray
    diverged: np.ndarray
    diverged_at: np.ndarray
    divergence: tuple[str, ...]
    reference: tuple[np.ndarray, np.ndarray, np.ndarray]
    disturbance: np.ndarray
    joint_names: tuple[str, ...]
    dt: float
    substeps: int
    controller: str
    trajectories: dict[str, np.ndarray] | None = None

    @property
    def size(self) -> int:
        return len(self.settling_time_delta)

    def simulation_result(self, b: int) -> SimulationResult:
        """Run ``b`` as a :class:`SimulationResult` (needs ``record=True``)."""
        if self.trajectories is None:
            raise ScenarioError("the batch was run with record=False: no trajectories to return")
        tr = self.trajectories
        q_d, v_d, a_d = self.reference
        return SimulationResult(
            t=self.t,
            q=tr["q"][b],
            v=tr["v"][b],
            q_d=q_d,
            v_d=v_d,
            a_d=a_d,
            tau=tr["tau"][b],
            tau_commanded=tr["tau_commanded"][b],
            e=tr["e"][b],
            S=tr["S"][b],
            disturbance=self.disturbance,
            joint_names=self.joint_names,
            dt=self.dt,
            substeps=self.substeps,
            controller=self.controller,
        )


def _settling(t: np.ndarray, last_outside: np.ndarray, steps: int) -> np.ndarray:
    """:func:`sfsmc.metrics.settling_time` from the last sample index found outside."""
    after = np.minimum(last_outside + 1, steps)
    return np.where(last_outside >= steps, math.inf, t[after])


def simulate_batch(
    robot: Robot,
    controller: SFSMC,
    reference: Reference,
    disturbance: Disturbance,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    *,
    plants: pin.Model | Sequence[pin.Model] | None = None,
    dt: float = 1e-3,
    substeps: int = 4,
    duration: float = 10.0,
    effort_limits: bool = False,
    delta: float | None = None,
    tolerance: float = 1e-3,
    s_tolerance: float = 1e-2,
    record: bool = False,
    backend: str = "auto",
    threads: int = 1,
) -> BatchResult:
    """Run B closed loops of ``controller`` for ``duration`` seconds, all at once.

    Args:
        robot: Its nominal model is the controller's; its true model the default plant.
        controller: A designed SFSMC (:func:`sfsmc.controllers.design`), applied to every run.
        reference, disturbance: Shared by all runs (eq 1; d [N m]).
        q0, v0: Initial positions and velocities, shape (B, n) [rad, rad/s].
        plants: The true plant: one model for all runs or one per run (default the robot's).
        dt, substeps, duration, effort_limits: As :func:`sfsmc.simulate.simulate`.
        delta: Radius of the ball for the settling time (default the gains' delta, eq 30).
        tolerance: Second settling threshold [rad]; s_tolerance: threshold on ||S||.
        record: Keep the trajectories (memory B (K+1) n x 6 floats).
        backend, threads: Of :class:`BatchDynamics`.
    """
    steps = check_settings(dt, substeps, duration)
    n = robot.nv
    q = _states("q0", q0, n)
    count = len(q)
    v = np.zeros_like(q) if v0 is None else _states("v0", v0, n)
    if v.shape != q.shape:
        raise ScenarioError(f"v0 has {len(v)} rows but q0 has {count}")
    if reference.n != n or disturbance.n != n:
        raise ScenarioError(
            f"reference has {reference.n} joints and disturbance {disturbance.n}; the robot has {n}"
        )
    delta = controller.gains.delta if delta is None else float(delta)
    t = np.arange(steps + 1) * dt
    q_d, v_d, a_d = (np.asarray(x, dtype=float) for x in reference.evaluate(t))
    bad = ~np.all(np.isfinite(q_d) & np.isfinite(v_d) & np.isfinite(a_d), axis=1)
    if bad.any():
        raise ScenarioError(f"the reference is not finite at t = {t[np.argmax(bad)]:.4g} s")
    effort = robot.effort_limit
    limit = effort if effort_limits else np.full(n, np.inf)
    groups = _plant_groups(robot, plants, count, backend, threads)
    law = BatchSFSMC(controller, backend, threads)
    h = dt / substeps
    half_steps = 2 * substeps
    d_grid = np.asarray(disturbance(np.arange(steps * half_steps + 1) * (h / 2)), dtype=float)
    d_grid = d_grid.reshape(steps * half_steps + 1, n)

    def acceleration(position: np.ndarray, velocity: np.ndarray, torque: np.ndarray):
        config = robot.configuration(position)
        if len(groups) == 1:
            return groups[0][0].aba(config, velocity, torque)
        out = np.empty_like(velocity)
        for dynamics, rows in groups:
            out[rows] = dynamics.aba(config[rows], velocity[rows], torque[rows])
        return out

    last_out_delta = np.full(count, -1)
    last_out_tol, last_out_s = last_out_delta.copy(), last_out_delta.copy()
    max_e, max_tau = np.zeros((count, n)), np.zeros((count, n))
    clipped, over = np.zeros(count, dtype=int), np.zeros(count, dtype=bool)
    diverged, diverged_at = np.zeros(count, dtype=bool), np.full(count, np.nan)
    reasons = [""] * count
    record_names = ("q", "v", "tau", "tau_commanded", "e", "S")
    trajectories = (
        {name: np.full((count, steps + 1, n), np.nan) for name in record_names} if record else None
    )

    def fail(rows: np.ndarray, time: float, why: list[str], k: int) -> None:
        """Record the first divergence of ``rows``; park their state on the reference."""
        for b, reason in zip(rows, why, strict=True):
            if not diverged[b]:
                diverged[b], diverged_at[b], reasons[b] = True, time, reason
        q[rows], v[rows] = q_d[min(k + 1, steps)], v_d[min(k + 1, steps)]

    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps + 1):
            time = t[k]
            command, S = law(q, v, q_d[k], v_d[k], a_d[k])
            bad = ~np.all(np.isfinite(command), axis=1) & ~diverged
            if bad.any():
                rows = np.flatnonzero(bad)
                why = [f"the controller returned a non-finite torque at t = {time:.4f} s"]
                fail(rows, time, why * len(rows), k)
                command[rows] = 0.0
            tau = np.clip(command, -limit, limit)
            e = q - q_d[k]
            abs_e = np.abs(e)
            live = ~diverged
            last_out_delta[live & np.any(abs_e > delta, axis=1)] = k
            last_out_tol[live & np.any(abs_e > tolerance, axis=1)] = k
            last_out_s[live & ~(np.linalg.norm(S, axis=1) <= s_tolerance)] = k
            np.maximum(max_e, np.where(live[:, None], abs_e, 0.0), out=max_e)
            np.maximum(max_tau, np.where(live[:, None], np.abs(tau), 0.0), out=max_tau)
            clipped += live & np.any(tau != command, axis=1)
            over |= live & np.any(np.abs(command) > effort, axis=1)
            if trajectories is not None:
                for name, value in zip(record_names, (q, v, tau, command, e, S), strict=True):
                    trajectories[name][live, k] = value[live]
            if k == steps:
                final_e = abs_e
                break
            for j in range(substeps):
                i = k * half_steps + 2 * j
                q, v = rk4_step(acceleration, h, q, v, tau[None] + d_grid[i : i + 3, None])
            finite = np.all(np.isfinite(q) & np.isfinite(v), axis=1)
            fast = np.any(np.abs(np.where(np.isfinite(v), v, 0.0)) > DIVERGENCE_VELOCITY, axis=1)
            bad = ~(finite & ~fast)
            if bad.any():
                rows = np.flatnonzero(bad)
                why = [_divergence(robot, time + dt, v[b]) for b in rows]
                fail(rows, time + dt, why, k)
    never = np.where(diverged, steps, 0)
    return BatchResult(
        t=t,
        delta=delta,
        tolerance=tolerance,
        s_tolerance=s_tolerance,
        settling_time_delta=_settling(t, np.maximum(last_out_delta, never), steps),
        settling_time_tolerance=_settling(t, np.maximum(last_out_tol, never), steps),
        reaching_time=_settling(t, np.maximum(last_out_s, never), steps),
        max_abs_error=max_e,
        final_abs_error=np.where(diverged[:, None], np.nan, final_e),
        max_abs_torque=max_tau,
        saturated_fraction=clipped / (steps + 1),
        over_effort=over,
        diverged=diverged,
        diverged_at=diverged_at,
        divergence=tuple(reasons),
        reference=(q_d, v_d, a_d),
        disturbance=d_grid[::half_steps],
        joint_names=robot.joint_names,
        dt=dt,
        substeps=substeps,
        controller=repr(controller),
        trajectories=trajectories,
    )


def _divergence(robot: Robot, time: float, v: np.ndarray) -> str:
    """The one-line reason :func:`sfsmc.simulate.simulate` would raise."""
    finite = np.isfinite(v)
    fast = np.abs(np.where(finite, v, 0.0)) > DIVERGENCE_VELOCITY
    joint = int(np.argmax(~finite | fast))
    value = f"{v[joint]:.4g}" if np.isfinite(v[joint]) else "non-finite"
    return (
        f"the closed loop diverged at t = {time:.4f} s: joint '{robot.joint_names[joint]}' "
        f"velocity {value} (limit {DIVERGENCE_VELOCITY:g})"
    )


def _states(name: str, value, n: int) -> np.ndarray:
    try:
        states = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name} must be an array of shape (B, {n})") from None
    if states.ndim != 2 or states.shape[1] != n or len(states) == 0:
        raise ScenarioError(f"{name} has shape {states.shape}; the batch needs (B >= 1, {n})")
    if not np.all(np.isfinite(states)):
        raise ScenarioError(f"{name} must be finite")
    return states


def _plant_groups(
    robot: Robot,
    plants: pin.Model | Sequence[pin.Model] | None,
    count: int,
    backend: str,
    threads: int,
) -> list[tuple[BatchDynamics, np.ndarray]]:
    """The runs grouped by true plant: [(dynamics, row indices)]."""
    if plants is None or isinstance(plants, pin.Model):
        model = robot.model if plants is None else plants
        return [(BatchDynamics(model, backend, threads), np.arange(count))]
    plants = list(plants)
    if len(plants) != count:
        raise ScenarioError(f"plants has {len(plants)} models but the batch has {count} runs")
    rows: dict[int, list[int]] = {}
    models: dict[int, pin.Model] = {}
    for b, model in enumerate(plants):
        if model.nv != robot.nv:
            raise ScenarioError(f"plants[{b}] has nv = {model.nv}; the robot has {robot.nv}")
        rows.setdefault(id(model), []).append(b)
        models[id(model)] = model
    return [
        (BatchDynamics(models[key], backend, threads), np.array(indices))
        for key, indices in rows.items()
    ]
