"""Batched closed loops: B runs of SFSMC on the true plant, advanced together.

The same loop as :func:`sfsmc.simulation.loop.simulate` (the same preparation, the same step between
samples and the same divergence check, from :mod:`sfsmc.simulation.loop`), with every array one axis
longer: states are (B, n). Any controller that offers a vectorised call runs here: its
``batched()`` copy takes (B, n) states, and SFSMC's is the very code a single run calls. The
rigid-body work is Pinocchio's: ``abaInParallel`` / ``rneaInParallel`` on a ``ModelPool`` when
the bindings have them (Pinocchio >= 3), else one ``aba`` / ``rnea`` call per run
(:class:`sfsmc.model.dynamics.Dynamics`).

Each run may have its own true plant (``plants``: one Pinocchio model per run, e.g. link masses
scaled by an uncertainty draw, :func:`scale_model_masses`); the controller's nominal model is
the robot's, shared. A run that diverges (a non-finite state or torque, or a velocity above
:data:`sfsmc.simulation.loop.DIVERGENCE_VELOCITY`) is recorded in :class:`BatchResult` with the time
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

from ..control.controllers.controller import Controller
from ..exceptions import ScenarioError, check_interrupt
from ..model.dynamics import Dynamics
from ..model.robot import Robot
from ..plant_settings import PlantSettings
from ..settings import DEFAULT_SUBSTEPS
from .disturbances import Disturbance
from .effects import plant_effects, plant_model
from .loop import (
    Integrator,
    diverged,
    divergence_reason,
    effect_integrator,
    effort_box,
    error_limits,
    native_batch_integrator,
    nominal_acceleration,
    prepare_loop,
    tracking_error,
    warn_if_the_law_ignores_the_box,
)
from .mujoco_plant import MujocoIntegrator
from .references import Reference
from .results import SimulationResult
from .sensing import SensingSettings, Sensor


def scale_model_masses(model: pin.Model, factor: float) -> pin.Model:
    """A copy of ``model`` with every body's mass and rotational inertia times ``factor``.

    Scaling mass and inertia tensor together keeps each body's centre of mass, as
    :func:`sfsmc.model.uncertainty.scale_link_inertias` does on the URDF; one factor for all links
    commutes with the merging of links across fixed (and locked) joints, so this equals
    rebuilding from the scaled URDF. Rotor inertias (``model.armature``) are not scaled: they
    are taken as known (see :mod:`sfsmc.model.uncertainty`).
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


@dataclass
class BatchResult:
    """Per-run indices of a batch of B closed loops (and, if recorded, the trajectories).

    Times [s], errors [rad], torques [N m]; arrays of shape (B,) or (B, n).

    Attributes:
        t: Sample times (K+1,).
        settling_time_delta: First time after which every |e_i| <= delta for the rest of the
            run (the ball T_max bounds, readings item 6); inf if never, or if the run diverged.
        settling_time_tolerance: The same for |e_i| <= tolerance.
        reaching_time: First time after which ||S|| <= s_tolerance for the rest of the run.
        max_abs_error, final_abs_error: max_k |e_i| and |e_i| at the last sample.
        max_abs_torque: max_k |tau_i| (applied torque).
        saturated_fraction: Fraction of samples where the effort limit clipped the command.
        over_effort: The command exceeded the URDF effort limit at some sample (clipped when
            ``effort_limits`` is on, else applied as commanded).
        diverged: The run diverged; ``diverged_at`` [s] and ``divergence`` (a one-line reason)
            say when and why (NaN and "" otherwise).
        velocity_error_rms, velocity_error_max: Over the run and the joints, the RMS and the
            largest |v_measured - v| the controller saw [rad/s] (0 without sensing).
        initial_abs_error: |e_i| at the first sample.
        limit_excursion: How much farther beyond its position limits each joint went than it
            started [rad or m] (0: it did not leave them).
        trajectories: With ``record=True``: ``q, v, tau, tau_commanded, e, S`` (B, K+1, n),
            and with sensing ``q_measured, v_measured``, NaN after a divergence; else None.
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
    velocity_error_rms: np.ndarray | None = None
    velocity_error_max: np.ndarray | None = None
    trajectories: dict[str, np.ndarray] | None = None
    initial_abs_error: np.ndarray | None = None
    limit_excursion: np.ndarray | None = None

    @property
    def size(self) -> int:
        return len(self.settling_time_delta)

    def simulation_result(self, b: int) -> SimulationResult:
        """Run ``b`` as a :class:`SimulationResult` (needs ``record=True``)."""
        if self.trajectories is None:
            raise ScenarioError("the batch was run with record=False: no trajectories to return")
        tr = self.trajectories
        q_d, v_d, a_d = (x[b] if x.ndim == 3 else x for x in self.reference)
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
            law_saturated=tr["law_saturated"][b] if tr["law_saturated"].any() else None,
            q_measured=tr["q_measured"][b] if "q_measured" in tr else None,
            v_measured=tr["v_measured"][b] if "v_measured" in tr else None,
        )


def _settling(t: np.ndarray, last_outside: np.ndarray, steps: int) -> np.ndarray:
    """:func:`sfsmc.cases.metrics.settling_time` from the last sample index found outside."""
    after = np.minimum(last_outside + 1, steps)
    return np.where(last_outside >= steps, math.inf, t[after])


def simulate_batch(
    robot: Robot,
    controller: Controller,
    reference: Reference | Sequence[Reference],
    disturbance: Disturbance,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    *,
    plants: pin.Model | Sequence[pin.Model] | None = None,
    dt: float = 1e-3,
    substeps: int = DEFAULT_SUBSTEPS,
    duration: float = 10.0,
    effort_limits: bool = False,
    delta: float | None = None,
    tolerance: float = 1e-3,
    s_tolerance: float = 1e-2,
    record: bool = False,
    backend: str = "auto",
    threads: int = 1,
    sensing: SensingSettings | None = None,
    first_run: int = 0,
    plant: PlantSettings | None = None,
    mass_factor: float = 1.0,
) -> BatchResult:
    """Run B closed loops of ``controller`` for ``duration`` seconds, all at once.

    Args:
        robot: Its true model is the default plant.
        controller: A controller with a vectorised call, ``batched(backend, threads)`` (a
            designed SFSMC: :meth:`sfsmc.control.design.Design.controller`), applied to every run.
        reference: Shared by all runs, or one per run (online references planned from each
            run's start, :meth:`sfsmc.cases.plan.Plan.reference_from`).
        disturbance: Shared by all runs (eq 1; d [N m]).
        q0, v0: Initial positions and velocities, shape (B, n) [rad, rad/s].
        plants: The true plant: one model for all runs or one per run (default the robot's).
        dt, substeps, duration, effort_limits: As :func:`sfsmc.simulation.loop.simulate`.
        delta: Radius of the ball for the settling time (default the gains' delta, eq 30).
        tolerance: Second settling threshold [rad]; s_tolerance: threshold on ||S||. Both
            balls scale on a prismatic joint (:attr:`sfsmc.model.robot.Robot.joint_scale`).
        record: Keep the trajectories (memory B (K+1) n x 6 floats).
        backend, threads: Of :class:`sfsmc.model.dynamics.Dynamics`, for the plant and the
            controller's nominal model.
        sensing: What the controller measures, as :func:`sfsmc.simulation.loop.simulate`.
        first_run: Run b draws the noise stream ``sensing.stream + first_run + b`` (a
            campaign's chunks pass their first run's index, so a run sees the same noise in
            any chunk, and a single run with ``stream`` = its index replays it).
        plant: The plant's engine and effects (``[plant]``), for every run: on Pinocchio
            applied to ``plants`` (payload, armature) and by the Python step of
            :mod:`sfsmc.simulation.effects` (friction, damping, lag); on MuJoCo one ``MjData``
            a run (:mod:`sfsmc.simulation.mujoco_plant`), its link masses times
            ``mass_factor`` (the factor ``plants`` was scaled by).
    """
    if not hasattr(controller, "batched"):
        raise ScenarioError(
            f"{controller!r} has no vectorised call (a batched() method): the batched loop runs "
            "SFSMC; simulate other controllers one run at a time with sfsmc.simulate"
        )
    n = robot.nv
    q = _states("q0", q0, n)
    count = len(q)
    v = np.zeros_like(q) if v0 is None else _states("v0", v0, n)
    if v.shape != q.shape:
        raise ScenarioError(f"v0 has {len(v)} rows but q0 has {count}")
    own = not isinstance(reference, Reference)  # one reference per run
    if own and len(reference) != count:
        raise ScenarioError(f"{len(reference)} references for {count} runs: give one per run")
    grid = prepare_loop(
        robot,
        reference[0] if own else reference,
        disturbance,
        dt=dt,
        substeps=substeps,
        duration=duration,
        runs=count * (2 if own else 1),
        recorded_runs=count if record else 0,
    )
    steps, t = grid.steps, grid.t
    # (K+1, 3, n) shared, or (K+1, 3, B n): run b's in columns b n .. (b + 1) n
    references = _per_run_references(reference, grid) if own else grid.references
    if delta is None:
        delta = controller.gains.delta
    effort = np.asarray(robot.effort_limit, dtype=float)
    limit = effort_box(robot, effort_limits)
    warn_if_the_law_ignores_the_box(controller, limit)
    settings = None if plant is None or plant.is_default else plant
    if settings is not None and settings.engine == "pinocchio":
        plants = _with_effects(robot, settings, plants, count)
    groups = _plant_groups(robot, plants, count, backend, threads)
    law = controller.batched(backend, threads)

    def acceleration(position: np.ndarray, velocity: np.ndarray, torque: np.ndarray):
        config = robot.configuration(position)
        if len(groups) == 1:
            return groups[0][0].aba(config, velocity, torque)
        out = np.empty_like(velocity)
        for dynamics, rows in groups:
            out[rows] = dynamics.aba(config[rows], velocity[rows], torque[rows])
        return out

    if settings is None:
        integrator = Integrator(acceleration, grid, q.shape)
    elif settings.engine == "mujoco":
        effects = plant_effects(robot, settings)
        integrator = MujocoIntegrator(robot, effects, grid, runs=count, mass_factor=mass_factor)
    else:
        per_run = [None] * count
        for dynamics, rows in groups:
            for b in rows:
                per_run[b] = dynamics.model
        effects = plant_effects(robot, settings, per_run[0])
        integrator = None
        if effects.dynamic:
            integrator = native_batch_integrator(robot, effects, per_run, grid, q.shape)
        if integrator is None:
            integrator = effect_integrator(
                robot, effects, grid, q.shape, acceleration=acceleration, models=per_run
            )
    unstable, error_limit = np.zeros(count, dtype=bool), error_limits(robot)

    scale = np.asarray(robot.joint_scale, dtype=float)  # a prismatic joint's ball scales
    ball, tol = delta * scale, tolerance * scale
    bounded = ~np.asarray(robot.continuous)
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    farthest = np.full((count, n), -np.inf)
    last_out_delta = np.full(count, -1)
    last_out_tol, last_out_s = last_out_delta.copy(), last_out_delta.copy()
    max_e, max_tau = np.zeros((count, n)), np.zeros((count, n))
    clipped, over = np.zeros(count, dtype=int), np.zeros(count, dtype=bool)
    failed, failed_at = np.zeros(count, dtype=bool), np.full(count, np.nan)
    reasons = [""] * count
    sensor = None
    if sensing is not None and not sensing.is_identity:
        sensor = Sensor(
            sensing,
            dt,
            n,
            runs=count,
            first_run=first_run,
            acceleration=nominal_acceleration(robot, backend),
        )
        sensor.reset(q, v)
    velocity_error2, velocity_error_max = np.zeros(count), np.zeros(count)
    record_names = ("q", "v", "tau", "tau_commanded", "e", "S")
    if sensor is not None:
        record_names += ("q_measured", "v_measured")
    trajectories = (
        {name: np.full((count, steps + 1, n), np.nan) for name in record_names} if record else None
    )
    if trajectories is not None:
        trajectories["law_saturated"] = np.zeros((count, steps + 1), dtype=bool)

    def fail(rows: np.ndarray, time: float, why: list[str], k: int) -> None:
        """Record the first divergence of ``rows``; park their state on the reference."""
        for b, reason in zip(rows, why, strict=True):
            if not failed[b]:
                failed[b], failed_at[b], reasons[b] = True, time, reason
        target = references[min(k + 1, steps), :2].reshape(2, -1, n)
        q[rows], v[rows] = target[:, rows] if own else target[:, 0]

    last_tau = None  # the torque applied over the last sample (the observer's input)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps + 1):
            time = t[k]
            q_seen, v_seen = (q, v) if sensor is None else sensor.measure(q, v, last_tau)
            command = np.asarray(law(time, q_seen, v_seen, references[k]), dtype=float)
            diagnostics = law.diagnostics()
            S = diagnostics.get("S", np.full((count, n), np.nan))
            law_saturated = diagnostics.get("saturated", np.zeros(count, dtype=bool))
            bad = ~np.all(np.isfinite(command), axis=1) & ~failed
            if bad.any():
                rows = np.flatnonzero(bad)
                why = [f"the controller returned a non-finite torque at t = {time:.4f} s"]
                fail(rows, time, why * len(rows), k)
                command[rows] = 0.0
            tau = np.clip(command, -limit, limit)
            last_tau = tau
            e = tracking_error(q, references[k, 0].reshape(-1, n), robot)
            abs_e = np.abs(e)
            live = ~failed
            last_out_delta[live & np.any(abs_e > ball, axis=1)] = k
            last_out_tol[live & np.any(abs_e > tol, axis=1)] = k
            outside = np.where(bounded, np.maximum(lower - q, q - upper), 0.0)
            if k == 0:
                initial_e, start_outside = abs_e.copy(), np.maximum(outside, 0.0)
            np.maximum(farthest, np.where(live[:, None], outside, -np.inf), out=farthest)
            last_out_s[live & ~(np.linalg.norm(S, axis=1) <= s_tolerance)] = k
            np.maximum(max_e, np.where(live[:, None], abs_e, 0.0), out=max_e)
            np.maximum(max_tau, np.where(live[:, None], np.abs(tau), 0.0), out=max_tau)
            clipped += live & (np.any(tau != command, axis=1) | law_saturated)
            over |= live & np.any(np.abs(command) > effort, axis=1)
            if sensor is not None:
                miss = np.where(live[:, None], np.abs(v_seen - v), 0.0)
                velocity_error2 += np.sum(miss**2, axis=1)
                np.maximum(velocity_error_max, miss.max(axis=1), out=velocity_error_max)
            if trajectories is not None:
                values = (q, v, tau, command, e, S, q_seen, v_seen)
                for name, value in zip(record_names, values, strict=False):
                    trajectories[name][live, k] = value[live]
                trajectories["law_saturated"][live, k] = law_saturated[live]
            if k == steps:
                final_e = abs_e
                break
            if k % 100 == 99:
                check_interrupt()  # a Ctrl-C swallowed in a finaliser stops the batch here
            integrator.advance(k, q, v, tau)
            bad = diverged(q, v, references[k + 1, 0], error_limit, unstable)
            if bad.any():
                rows = np.flatnonzero(bad)
                why = [
                    divergence_reason(
                        robot.joint_names,
                        time + dt,
                        q[b],
                        v[b],
                        references[k + 1, 0].reshape(-1, n)[b if own else 0],
                        error_limit,
                    )
                    for b in rows
                ]
                fail(rows, time + dt, why, k)
    never = np.where(failed, steps, 0)
    return BatchResult(
        t=t,
        delta=delta,
        tolerance=tolerance,
        s_tolerance=s_tolerance,
        settling_time_delta=_settling(t, np.maximum(last_out_delta, never), steps),
        settling_time_tolerance=_settling(t, np.maximum(last_out_tol, never), steps),
        reaching_time=_settling(t, np.maximum(last_out_s, never), steps),
        max_abs_error=max_e,
        final_abs_error=np.where(failed[:, None], np.nan, final_e),
        initial_abs_error=initial_e,
        limit_excursion=np.maximum(np.maximum(farthest, 0.0) - start_outside, 0.0),
        max_abs_torque=max_tau,
        saturated_fraction=clipped / (steps + 1),
        over_effort=over,
        diverged=failed,
        diverged_at=failed_at,
        divergence=tuple(reasons),
        reference=(
            tuple(references[:, i].reshape(steps + 1, count, n).swapaxes(0, 1) for i in range(3))
            if own
            else (grid.q_d, grid.v_d, grid.a_d)
        ),
        disturbance=grid.disturbance_at_samples,
        joint_names=robot.joint_names,
        dt=dt,
        substeps=substeps,
        controller=repr(controller),
        velocity_error_rms=np.sqrt(velocity_error2 / ((steps + 1) * n)),
        velocity_error_max=velocity_error_max,
        trajectories=trajectories,
    )


def _per_run_references(references: Sequence[Reference], grid) -> np.ndarray:
    """(K+1, 3, B n): each run's (q_d, v_d, a_d) on the grid, run b in columns b n..(b+1) n."""
    per_run = []
    for b, reference in enumerate(references):
        q_d, v_d, a_d = (np.asarray(x, dtype=float) for x in reference.evaluate(grid.t))
        if not np.all(np.isfinite(q_d) & np.isfinite(v_d) & np.isfinite(a_d)):
            raise ScenarioError(f"the reference of run {b} is not finite on the grid")
        per_run.append(np.stack([q_d, v_d, a_d], axis=1))  # (K+1, 3, n)
    return np.ascontiguousarray(np.concatenate(per_run, axis=2))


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


def _with_effects(robot: Robot, settings: PlantSettings, plants, count: int):
    """``plants`` (one model, one a run, or None: the robot's) with the payload and armature
    ``settings`` declare, each distinct model built once."""
    if plants is None or isinstance(plants, pin.Model):
        return plant_model(robot, settings, plants)
    built: dict[int, pin.Model] = {}
    return [built.setdefault(id(m), plant_model(robot, settings, m)) for m in plants]


def _plant_groups(
    robot: Robot,
    plants: pin.Model | Sequence[pin.Model] | None,
    count: int,
    backend: str,
    threads: int,
) -> list[tuple[Dynamics, np.ndarray]]:
    """The runs grouped by true plant: [(dynamics, row indices)]."""
    if plants is None or isinstance(plants, pin.Model):
        model = robot.model if plants is None else plants
        return [(Dynamics(model, backend, threads), np.arange(count))]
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
        (Dynamics(models[key], backend, threads), np.array(indices))
        for key, indices in rows.items()
    ]
