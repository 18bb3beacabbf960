"""Closed-loop simulation: a sampled controller on the true plant.

The controller runs as a zero-order hold at the sampling period ``dt`` (the paper: 1 ms); between
samples the true plant ``M q_ddot + C q_dot + g = tau + d`` (eq 1) is integrated by ``substeps``
classical RK4 steps on Pinocchio's ABA, with the disturbance evaluated in continuous time. The
loop knows nothing of the controller's insides: it calls ``controller(t, q, v, reference)`` and
records what the controller reports in :meth:`Controller.diagnostics` (the sliding variable S).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .controllers.controller import Controller
from .disturbances import Disturbance
from .exceptions import ScenarioError, SimulationError
from .plants import Plant
from .robot import Robot
from .trajectories import Reference

#: The per-sample arrays of a :class:`SimulationResult`, in trajectory.npz order.
ARRAY_FIELDS = ("t", "q", "v", "q_d", "v_d", "a_d", "tau", "tau_commanded", "e", "S", "disturbance")

#: A joint velocity above this is divergence [rad/s or m/s].
DIVERGENCE_VELOCITY = 1e4


@dataclass
class SimulationResult:
    """Arrays of one closed-loop run, one row per control sample (times ``t``).

    Shapes: ``t`` (K+1,); every other array (K+1, n). ``tau`` is the torque the controller
    commanded at each sample (after the effort limits, when applied) and held until the next;
    its last row is the command at the final state, never applied. ``S`` is the sliding
    variable (eq 36) when the controller reports one, else NaN. ``disturbance`` is d(t_k).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_d: np.ndarray
    v_d: np.ndarray
    a_d: np.ndarray
    tau: np.ndarray
    tau_commanded: np.ndarray
    e: np.ndarray
    S: np.ndarray
    disturbance: np.ndarray
    joint_names: tuple[str, ...]
    dt: float
    substeps: int
    controller: str
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def saturated(self) -> np.ndarray:
        """Samples where the effort limit clipped at least one joint's command."""
        return np.any(self.tau != self.tau_commanded, axis=1)

    def arrays(self) -> dict[str, np.ndarray]:
        """The per-sample arrays by name (what trajectory.npz holds)."""
        return {name: getattr(self, name) for name in ARRAY_FIELDS}

    def save(self, path: str | Path) -> Path:
        """Write ``trajectory.npz`` (all arrays plus joint names, dt, substeps) to ``path``."""
        path = Path(path)
        np.savez_compressed(
            path,
            **self.arrays(),
            joint_names=np.array(self.joint_names),
            dt=self.dt,
            substeps=self.substeps,
            controller=self.controller,
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        return cls(
            **{name: arrays[name] for name in ARRAY_FIELDS},
            joint_names=tuple(str(x) for x in arrays["joint_names"]),
            dt=float(arrays["dt"]),
            substeps=int(arrays["substeps"]),
            controller=str(arrays["controller"]),
        )


def check_settings(dt: float, substeps: int, duration: float) -> int:
    if not (math.isfinite(dt) and dt > 0):
        raise ScenarioError(f"simulation.dt = {dt} must be > 0 [s]")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ScenarioError(f"simulation.substeps = {substeps!r} must be an integer >= 1")
    if not (math.isfinite(duration) and duration > 0):
        raise ScenarioError(f"simulation.duration = {duration} must be > 0 [s]")
    steps = round(duration / dt)
    if not math.isclose(steps * dt, duration, rel_tol=1e-9, abs_tol=1e-12):
        raise ScenarioError(
            f"simulation.duration = {duration} s is not a whole number of samples of dt = {dt} s"
        )
    return steps


def simulate(
    robot: Robot | Plant,
    controller: Controller,
    reference: Reference,
    disturbance: Disturbance,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    *,
    dt: float = 1e-3,
    substeps: int = 4,
    duration: float = 10.0,
    effort_limits: bool = False,
    progress: Callable[[int], None] | None = None,
) -> SimulationResult:
    """Run the closed loop for ``duration`` seconds.

    Args:
        robot: Its true model is the plant (or any :class:`sfsmc.plants.Plant`).
        controller: Called once per sample as ``controller(t, q, v, (q_d, v_d, a_d))``.
        reference: The desired trajectory.
        disturbance: The external torque d(t) of eq 1 [N m].
        q0, v0: Initial joint positions and velocities (length nv).
        dt: Sampling period of the controller [s].
        substeps: RK4 steps of the plant per sample.
        duration: Length of the run [s]; a whole number of samples.
        effort_limits: Clip the command to the URDF's effort limits (joints with none are
            left free).
        progress: Called with the number of samples done, every 100 samples.

    Raises:
        SimulationError: The state or the torque became non-finite or a velocity exceeded
            1e4 rad/s; the message gives the time and the joint.
    """
    steps = check_settings(dt, substeps, duration)
    n = robot.nv
    q = _state_vector("initial_state.q", q0, n)
    v = _state_vector("initial_state.v", np.zeros(n) if v0 is None else v0, n)
    if reference.n != n or disturbance.n != n:
        raise ScenarioError(
            f"reference has {reference.n} joints and disturbance {disturbance.n}; the robot has {n}"
        )
    t = np.arange(steps + 1) * dt
    q_d, v_d, a_d = (np.asarray(x, dtype=float) for x in reference.evaluate(t))
    bad = ~np.all(np.isfinite(q_d) & np.isfinite(v_d) & np.isfinite(a_d), axis=1)
    if bad.any():
        raise ScenarioError(f"the reference is not finite at t = {t[np.argmax(bad)]:.4g} s")
    limit = robot.effort_limit if effort_limits else np.full(n, np.inf)

    qs, vs = np.empty((steps + 1, n)), np.empty((steps + 1, n))
    taus, commanded = np.empty((steps + 1, n)), np.empty((steps + 1, n))
    sliding, ds = np.full((steps + 1, n), np.nan), np.empty((steps + 1, n))
    h = dt / substeps
    # d(t) is a function of time alone: evaluate it once, vectorised, on every time an RK4
    # stage needs (each half substep), instead of 4 * substeps calls a sample.
    half_steps = 2 * substeps
    d_grid = np.asarray(disturbance(np.arange(steps * half_steps + 1) * (h / 2)), dtype=float)
    d_grid = d_grid.reshape(steps * half_steps + 1, n)

    if isinstance(robot, Robot):  # the hot path: ABA straight on the true model
        model, data, configuration = robot.model, robot.data, robot.configuration

        def acceleration(position: np.ndarray, velocity: np.ndarray, torque: np.ndarray):
            return pin.aba(model, data, configuration(position), velocity, torque)
    else:
        acceleration = robot.forward_dynamics

    controller.reset()
    for k in range(steps + 1):
        time = t[k]
        command = np.asarray(controller(time, q, v, (q_d[k], v_d[k], a_d[k])), dtype=float)
        if command.shape != (n,) or not np.all(np.isfinite(command)):
            raise SimulationError(
                f"{controller!r} returned a non-finite or mis-shaped torque at t = {time:.4f} s"
                f" (shape {command.shape})"
            )
        tau = np.clip(command, -limit, limit)
        qs[k], vs[k], taus[k], commanded[k] = q, v, tau, command
        ds[k] = d_grid[k * half_steps]
        diag = controller.diagnostics()
        if "S" in diag:
            sliding[k] = diag["S"]
        if k == steps:
            break
        for j in range(substeps):
            i = k * half_steps + 2 * j
            q, v = rk4_step(acceleration, h, q, v, tau + d_grid[i : i + 3])
        _check_divergence(robot, time + dt, q, v)
        if progress is not None and (k + 1) % 100 == 0:
            progress(k + 1)
    return SimulationResult(
        t=t,
        q=qs,
        v=vs,
        q_d=q_d,
        v_d=v_d,
        a_d=a_d,
        tau=taus,
        tau_commanded=commanded,
        e=qs - q_d,
        S=sliding,
        disturbance=ds,
        joint_names=robot.joint_names,
        dt=dt,
        substeps=substeps,
        controller=repr(controller),
    )


def rk4_step(acceleration, h, q, v, torque):
    """One classical RK4 step of (q_dot, v_dot) = (v, ABA(q, v, tau + d(t))).

    ``torque`` holds tau + d at the step's start, middle and end (rows 0, 1, 2). Element-wise
    in q and v, so the batched simulator steps (B, n) arrays with it too.
    """
    k1q, k1v = v, acceleration(q, v, torque[0])
    k2q = v + 0.5 * h * k1v
    k2v = acceleration(q + 0.5 * h * k1q, k2q, torque[1])
    k3q = v + 0.5 * h * k2v
    k3v = acceleration(q + 0.5 * h * k2q, k3q, torque[1])
    k4q = v + h * k3v
    k4v = acceleration(q + h * k3q, k4q, torque[2])
    return (
        q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q),
        v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v),
    )


def _state_vector(name: str, value: Any, n: int) -> np.ndarray:
    try:
        vector = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name} = {value!r} must be {n} numbers") from None
    if vector.shape != (n,):
        raise ScenarioError(f"{name} has {vector.size} entries but the robot has {n} joints")
    if not np.all(np.isfinite(vector)):
        raise ScenarioError(f"{name} = {vector.tolist()} must be finite")
    return vector


def _check_divergence(robot: Robot | Plant, time: float, q: np.ndarray, v: np.ndarray) -> None:
    finite = np.isfinite(q) & np.isfinite(v)
    fast = np.abs(np.where(finite, v, 0.0)) > DIVERGENCE_VELOCITY
    if finite.all() and not fast.any():
        return
    joint = int(np.argmax(~finite | fast))
    value = v[joint] if np.isfinite(v[joint]) else "non-finite"
    raise SimulationError(
        f"the closed loop diverged at t = {time:.4f} s: joint '{robot.joint_names[joint]}' "
        f"velocity {value} (limit {DIVERGENCE_VELOCITY:g})"
    )
