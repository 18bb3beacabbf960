"""The sampled closed loop: a zero-order-hold controller on the true plant, one run or a batch.

The controller runs every ``dt`` seconds (the paper: 1 ms) and its torque is held until the
next sample; between samples the true plant ``M q_ddot + C q_dot + g = tau + d`` (eq 1) is
integrated by ``substeps`` classical RK4 steps on Pinocchio's ABA, with the disturbance
evaluated in continuous time. The loop knows nothing of the controller's insides: it calls
``controller(t, q, v, reference)`` and records what :meth:`Controller.diagnostics` reports
(the sliding variable S).

What one run (:func:`simulate`) and a batch (:func:`sfsmc.simulation.batch.simulate_batch`) share
lives here: the preparation (:func:`prepare_loop`: settings, sizes, the reference and disturbance on
the time grid), the step between two samples (:class:`Integrator`) and the divergence check
(:func:`diverged`, :func:`divergence_reason`). The step is element-wise in q and v, so it advances
(n,) and (B, n) states alike. One run takes the compiled form of the same step where it can
(:class:`NativeIntegrator`, :mod:`sfsmc.simulation.plant_step`: the sample in C++, the same
numbers); :func:`integrator_for` chooses.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from ..control.controllers.controller import Controller
from ..exceptions import ScenarioError, SfsmcWarning, SimulationError, check_interrupt
from ..model.dynamics import Dynamics
from ..model.plant import Plant
from ..model.robot import Robot
from ..plant_settings import PlantSettings
from ..settings import DEFAULT_SUBSTEPS, SimulationSettings, check_flag
from . import rk4
from .disturbances import Disturbance
from .effects import PlantEffects, plant_effects
from .references import Reference
from .results import SimulationResult
from .sensing import SensingSettings, Sensor

#: A joint velocity above this is divergence [rad/s or m/s].
DIVERGENCE_VELOCITY = 1e4

#: A run whose arrays would take more memory than this is refused before it starts [bytes].
MEMORY_LIMIT = 4 * 2**30

#: float64 arrays of (samples, n) a run keeps: the result's eleven plus the loop's own.
_ARRAYS_PER_RUN = 12

Acceleration = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class LoopGrid:
    """The time grid of a run and everything on it known before the loop starts.

    Attributes:
        t: Sample times (K+1,) [s].
        references: (q_d, v_d, a_d) at every sample, (K+1, 3, n) [rad, rad/s, rad/s^2].
        d: The disturbance at every half RK4 substep (2 K substeps + 1, n) [N m]: d(t) is a
            function of time alone, so it is evaluated once, vectorised, instead of 4 substeps
            calls a sample.
        dt: Sampling period [s]; substeps: RK4 steps per sample.
    """

    t: np.ndarray
    references: np.ndarray
    d: np.ndarray
    dt: float
    substeps: int

    @property
    def q_d(self) -> np.ndarray:
        return self.references[:, 0]

    @property
    def v_d(self) -> np.ndarray:
        return self.references[:, 1]

    @property
    def a_d(self) -> np.ndarray:
        return self.references[:, 2]

    @property
    def steps(self) -> int:
        """Samples after the initial one."""
        return len(self.t) - 1

    @property
    def h(self) -> float:
        """The RK4 step [s]."""
        return self.dt / self.substeps

    @property
    def disturbance_at_samples(self) -> np.ndarray:
        """d(t_k) (K+1, n) [N m]."""
        return self.d[:: 2 * self.substeps]

    def reference(self, k: int) -> np.ndarray:
        """(q_d, v_d, a_d) at sample k, the rows of a (3, n) array (unpacks like a tuple)."""
        return self.references[k]


def check_memory(
    n: int, *, dt: float, substeps: int, duration: float, recorded_runs: int = 1
) -> None:
    """Refuse a run whose arrays would need more than :data:`MEMORY_LIMIT` bytes.

    Raises:
        ScenarioError: Naming the duration, dt and the memory the run would need.
    """
    steps = SimulationSettings(dt=dt, substeps=substeps, duration=duration).steps
    kept = max(recorded_runs, 1)
    needed = 8 * n * ((steps + 1) * (_ARRAYS_PER_RUN * kept + 3) + 2 * substeps * steps)
    if needed > MEMORY_LIMIT:
        raise ScenarioError(
            f"simulation.duration = {duration:g} s at dt = {dt:g} s is {steps + 1} samples: the "
            f"run needs {needed / 2**30:.1f} GiB, above the {MEMORY_LIMIT / 2**30:.0f} GiB "
            "sfsmc allows; shorten the duration or lengthen dt"
        )


def prepare_loop(
    plant: Robot | Plant,
    reference: Reference,
    disturbance: Disturbance,
    *,
    dt: float,
    substeps: int,
    duration: float,
    runs: int = 1,
    recorded_runs: int | None = None,
) -> LoopGrid:
    """Check the settings and sizes, then evaluate the reference and disturbance on the grid.

    ``recorded_runs`` is how many runs keep their trajectories (default all ``runs``); a run
    that would need more than :data:`MEMORY_LIMIT` bytes is refused here, before any work.

    Raises:
        ScenarioError: A bad setting, a size mismatch, a reference that is not finite, a run
            too long for memory.
    """
    steps = SimulationSettings(dt=dt, substeps=substeps, duration=duration).steps
    n = plant.nv
    if reference.n != n or disturbance.n != n:
        raise ScenarioError(
            f"reference has {reference.n} joints and disturbance {disturbance.n}; the robot has {n}"
        )
    check_memory(
        n,
        dt=dt,
        substeps=substeps,
        duration=duration,
        recorded_runs=(runs if recorded_runs is None else recorded_runs),
    )
    t = np.arange(steps + 1) * dt
    q_d, v_d, a_d = (np.asarray(x, dtype=float) for x in reference.evaluate(t))
    bad = ~np.all(np.isfinite(q_d) & np.isfinite(v_d) & np.isfinite(a_d), axis=1)
    if bad.any():
        raise ScenarioError(f"the reference is not finite at t = {t[np.argmax(bad)]:.4g} s")
    h = dt / substeps
    d = np.asarray(disturbance(np.arange(2 * substeps * steps + 1) * (h / 2)), dtype=float)
    references = np.ascontiguousarray(np.stack([q_d, v_d, a_d], axis=1))
    return LoopGrid(t, references, np.ascontiguousarray(d.reshape(-1, n)), dt, substeps)


def effort_box(plant: Robot | Plant, effort_limits: bool) -> np.ndarray:
    """The torque limit the command is clipped to: the URDF's efforts, or none [N m]."""
    check_flag("effort_limits", effort_limits, "whether the URDF's effort limits clip the command")
    return (
        np.asarray(plant.effort_limit, dtype=float) if effort_limits else np.full(plant.nv, np.inf)
    )


def warn_if_the_law_ignores_the_box(controller, limit: np.ndarray) -> None:
    """Warn when the loop clips torques the implicit law does not know are limited.

    The law's time-delay estimate then reads the clipped part as uncertainty and adds it back
    each sample: the command winds up (readings item 27). The law must saturate into the box
    itself (``design(..., effort=...)``, which ``track`` and ``certify`` do).
    """
    if getattr(controller, "discretization", None) != "implicit":
        return
    known = np.asarray(getattr(controller, "effort", np.inf), dtype=float)
    if np.any(np.isfinite(limit) & (known > limit)):
        warnings.warn(
            "the loop clips the torque to the effort limits but the implicit law's effort box "
            "is wider: its time-delay estimate winds up; design it with effort=the limits",
            SfsmcWarning,
            stacklevel=3,
        )


def plant_acceleration(plant: Robot | Plant, model: pin.Model | None = None) -> Acceleration:
    """(q, v, tau) -> q_ddot of the true plant: ABA straight on the model (the hot path);
    ``model`` replaces the robot's true model (a plant with a payload or added armature)."""
    if isinstance(plant, Robot):
        configuration = plant.configuration
        if model is None:
            model, data = plant.model, plant.data
        else:
            data = model.createData()
        if not plant.has_continuous_joints:
            return functools.partial(pin.aba, model, data)
        return lambda q, v, tau: pin.aba(model, data, configuration(q), v, tau)
    return plant.forward_dynamics


def nominal_plant_step(plant: Robot | Plant):
    """The nominal model's compiled plant step (the observer's ABA in C), or None (a
    closed-form plant, the compiled step off or unavailable)."""
    from .plant_step import enabled, native_plant

    if not isinstance(plant, Robot) or not enabled():
        return None
    return native_plant(plant.nominal_model, plant.configuration)


def nominal_acceleration(plant: Robot | Plant, backend: str = "auto") -> Acceleration | None:
    """(q, v, tau) -> q_ddot of the nominal model (the observer's, ``[sensing] velocity =
    "observer"``), for states (n,) or (B, n); None for a closed-form plant (it has no nominal
    model to run)."""
    if not isinstance(plant, Robot):
        return None
    nominal = Dynamics(plant.nominal_model, backend)
    configuration = plant.configuration
    return lambda q, v, tau: nominal.aba(configuration(q), v, tau)


class Integrator:
    """The plant from one sample to the next: ``substeps`` classical RK4 steps under the held
    torque, on states of one shape, (n,) or (B, n), advanced in place.

    Each step is the textbook RK4 of (q_dot, v_dot) = (v, ABA(q, v, tau + d(t))), with d at the
    step's start, middle and end; the stage arithmetic is :mod:`sfsmc.control.sfsmc_step`'
    (compiled) on one buffer holding the state and the three stages, around one ABA call per stage.
    ``q`` and ``v`` are views of its state: a loop that advances them (``advance(k, integrator.q,
    integrator.v, tau)``) saves copying the state in and out every sample.
    """

    def __init__(self, acceleration: Acceleration, grid: LoopGrid, shape: tuple[int, ...]):
        self.acceleration, self.grid = acceleration, grid
        self._state = np.zeros((8, int(np.prod(shape))))
        self._rows = tuple(row.reshape(shape) for row in self._state)  # views, made once
        self.q, self.v = self._rows[:2]  # the state: a loop may work on these in place

    def advance(self, k: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        """Integrate from sample k to k + 1, overwriting ``q`` and ``v``."""
        grid, acceleration, h = self.grid, self.acceleration, self.grid.h
        state, stage, combine = self._state, rk4.rk4_stage, rk4.rk4_combine
        q1, v1, q2, v2, q3, v3, q4, v4 = self._rows
        own = q is q1
        if not own:
            q1[...], v1[...] = q, v
        rows = 2 * grid.substeps
        d = grid.d[rows * k : rows * (k + 1) + 1]  # at every half step of this sample
        torque = tau + d if q.ndim == 1 else tau[None] + d[:, None]
        for i in range(0, rows, 2):
            a1 = acceleration(q1, v1, torque[i])
            stage(state, a1, 0.5 * h, 2)
            a2 = acceleration(q2, v2, torque[i + 1])
            stage(state, a2, 0.5 * h, 3)
            a3 = acceleration(q3, v3, torque[i + 1])
            stage(state, a3, h, 4)
            a4 = acceleration(q4, v4, torque[i + 2])
            combine(state, a1, a2, a3, a4, h)
        if not own:
            q[...], v[...] = q1, v1


class NativeIntegrator:
    """:class:`Integrator`'s sample for one state (n,), run by the compiled step
    (:mod:`sfsmc.simulation.plant_step`): the same RK4 arithmetic in the same order around the same
    ABA, so the same numbers, at one C call a sample instead of 4 ``substeps`` ABA calls and their
    stage arithmetic from Python.

    ``q`` and ``v`` are views of the state it advances: a loop that works on them directly
    (as :func:`simulate` does) saves copying the state in and out every sample.
    """

    def __init__(self, plant, grid: LoopGrid):
        n = grid.d.shape[1]
        self._state, self._tau = np.zeros((2, n)), np.zeros(n)
        self.q, self.v = self._state
        plant.bind(self._state, self._tau, grid.d, grid.substeps, grid.h)
        self._step = plant.step

    def advance(self, k: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        """Integrate from sample k to k + 1, overwriting ``q`` and ``v``."""
        if q is not self.q:
            self.q[...], self.v[...] = q, v
        if tau is not self._tau:
            self._tau[...] = tau
        self._step(k)
        if q is not self.q:
            q[...], v[...] = self.q, self.v


class NativeBatchIntegrator:
    """B runs with the plant's effects, each on its own compiled plant
    (:mod:`sfsmc.simulation.plant_step`, its own actuator state): one C call a run and sample,
    where the Python step would solve each run's held joints in numpy at every RK4 stage."""

    def __init__(self, plants, grid: LoopGrid, shape: tuple[int, ...], lagged: bool):
        n = shape[-1]
        self.plants, self.grid, self.lagged = plants, grid, lagged
        self.q, self.v = np.zeros(shape), np.zeros(shape)
        self._states = [np.zeros((2, n)) for _ in plants]
        self._torques = [np.zeros(n) for _ in plants]

    def advance(self, k: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        """Integrate from sample k to k + 1, overwriting ``q`` and ``v`` (B, n)."""
        grid = self.grid
        rows = 2 * grid.substeps
        d = np.ascontiguousarray(grid.d[rows * k : rows * (k + 1) + 1])
        for b, plant in enumerate(self.plants):
            state, torque = self._states[b], self._torques[b]
            state[0], state[1] = q[b], v[b]
            torque[...] = tau[b]
            if k == 0 and self.lagged:  # the actuator starts at the first command
                plant.actuator[...] = torque
            plant.advance(state, torque, d, grid.substeps, grid.h)
            q[b], v[b] = state[0], state[1]


def native_batch_integrator(robot: Robot, effects: PlantEffects, models, grid, shape):
    """:class:`NativeBatchIntegrator` on ``models`` (one a run), or None where the compiled step
    is unavailable (the Python step then runs)."""
    from .plant_step import enabled, native_plant

    if not enabled():
        return None
    plants = []
    for model in models:
        plant = native_plant(model, robot.configuration)
        if plant is None:
            return None
        plant.set_effects(effects.coulomb, effects.viscous, effects.lag)
        plants.append(plant)
    return NativeBatchIntegrator(plants, grid, shape, bool(np.any(effects.lag)))


def integrator_for(plant: Robot | Plant, grid: LoopGrid, effects: PlantEffects | None = None):
    """The integrator of one run: compiled where it can be (:mod:`sfsmc.simulation.plant_step`),
    else Python; with ``effects`` (``[plant]``), the plant they declare: MuJoCo's
    (:mod:`sfsmc.simulation.mujoco_plant`), or Pinocchio's with its payload, armature, friction,
    damping and lag (:mod:`sfsmc.simulation.effects`), compiled where it can be."""
    if effects is not None and effects.settings.engine == "mujoco":
        from .mujoco_plant import MujocoIntegrator

        return MujocoIntegrator(plant, effects, grid, runs=1)
    if not isinstance(plant, Robot):  # a closed-form plant (the paper's pendulum)
        return Integrator(plant_acceleration(plant), grid, (plant.nv,))
    model = plant.model if effects is None else effects.model
    if grid.d.flags.c_contiguous:
        from .plant_step import enabled, native_plant

        compiled = native_plant(model, plant.configuration) if enabled() else None
        if compiled is not None:
            if effects is not None and effects.dynamic:
                compiled.set_effects(effects.coulomb, effects.viscous, effects.lag)
            return NativeIntegrator(compiled, grid)
    if effects is not None and effects.dynamic:
        return effect_integrator(plant, effects, grid, (plant.nv,))
    return Integrator(
        plant_acceleration(plant, None if effects is None else model), grid, (plant.nv,)
    )


def effect_integrator(
    robot: Robot,
    effects: PlantEffects,
    grid: LoopGrid,
    shape,
    acceleration: Acceleration | None = None,
    models=None,
):
    """The Python step with the plant's effects (:class:`sfsmc.simulation.effects.EffectIntegrator`)
    for one run or a batch; ``models`` (one a run) replaces the effects' plant model (certify's
    mass draws)."""
    from .effects import EffectIntegrator

    model = effects.model
    data = model.createData()
    configuration = robot.configuration
    if acceleration is None:
        acceleration = plant_acceleration(robot, model)
    datas: dict[int, Any] = {}

    def minverse(run: int, q: np.ndarray) -> np.ndarray:
        own = model if models is None else models[run]
        own_data = data if models is None else datas.setdefault(id(own), own.createData())
        upper = pin.computeMinverse(own, own_data, configuration(q))
        return np.triu(upper) + np.triu(upper, 1).T

    return EffectIntegrator(acceleration, minverse, grid, shape, effects)


def resolve_plant(
    robot: Robot | Plant, plant: PlantSettings | PlantEffects | None
) -> PlantEffects | None:
    """The plant's effects on ``robot``, or None for the default plant (the robot's true model
    on Pinocchio, the path every run took before ``[plant]``)."""
    if plant is None or isinstance(plant, PlantEffects):
        return plant
    if plant.is_default:
        return None
    if not isinstance(robot, Robot):
        raise ScenarioError(f"[plant] needs a URDF robot; {robot!r} is a closed-form plant")
    return plant_effects(robot, plant)


@njit(cache=True)
def clip_into(x: np.ndarray, limit: np.ndarray, out: np.ndarray) -> bool:
    """out = clip(x, -limit, limit) for one state (n,) and limits (n,), inf for none; whether
    every x was finite. One call for what np.clip and np.isfinite would cost more than the
    arithmetic on a 7-vector."""
    finite = True
    for i in range(x.size):
        if not math.isfinite(x[i]):
            finite = False
        out[i] = min(max(x[i], -limit[i]), limit[i])
    return finite


@njit(cache=True)
def diverged_rows(
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    error_limit: np.ndarray,
    speed_limit: float,
    out: np.ndarray,
) -> bool:
    """Flag each row whose q or v is not finite, |v_i| > speed_limit or |q_i - q_d,i| >
    error_limit_i; any flagged? (error_limit: length n; q_d: length n for every row, or the
    rows' own, B n.)"""
    n = error_limit.shape[0]
    per_row = q_d.shape[0] != n
    found = False
    for row in range(q.shape[0] // n):
        bad = False
        for j in range(n):
            i = row * n + j
            if (
                not (math.isfinite(q[i]) and math.isfinite(v[i]))
                or abs(v[i]) > speed_limit
                or abs(q[i] - q_d[i if per_row else j]) > error_limit[j]
            ):
                bad = True
        out[row] = bad
        found = found or bad
    return found


def error_limits(plant: Robot | Plant) -> np.ndarray:
    """|e_i| beyond which a run has run away [rad or m]: a bounded joint's whole range plus half
    a turn (a prismatic joint's: twice its stroke); none for a continuous joint, whose error the
    law wraps (a continuous joint may turn for ever; its speed is still checked).

    No position in the limits is that far from any reference inside them, so an error this
    large is a controller that lost the joint (or a joint spinning off), not a transient; every
    state inside the limits is below it (readings item 37).
    """
    if not isinstance(plant, Robot):
        return np.full(plant.nv, np.inf)
    span = plant.upper - plant.lower
    limit = np.where(plant.prismatic, 2 * span, span + np.pi)
    return np.where(plant.continuous, np.inf, limit)


def tracking_error(q: np.ndarray, q_d: np.ndarray, plant: Robot | Plant) -> np.ndarray:
    """e = q - q_d, wrapped into [-pi, pi) on continuous joints as the law wraps it."""
    e = q - q_d
    continuous = getattr(plant, "continuous", None)
    if continuous is None or not np.any(continuous):
        return e
    return np.where(continuous, (e + np.pi) % (2 * np.pi) - np.pi, e)


def diverged(
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    error_limit: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Rows (or the one state) that diverged: q or v not finite, a velocity above
    :data:`DIVERGENCE_VELOCITY`, or an error above ``error_limit`` (:func:`error_limits`).

    Returns a bool array of the rows (shape (B,), or (1,) for one state), ``out`` if given.
    """
    n = q.shape[-1]
    out = np.empty(q.size // n, dtype=bool) if out is None else out
    diverged_rows(q.reshape(-1), v.reshape(-1), q_d, error_limit, DIVERGENCE_VELOCITY, out)
    return out


def divergence_reason(
    joint_names: Sequence[str],
    time: float,
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    error_limit: np.ndarray,
) -> str:
    """The one line that says when, where and how a state (n,) diverged."""
    finite = np.isfinite(q) & np.isfinite(v)
    fast = np.abs(np.where(finite, v, 0.0)) > DIVERGENCE_VELOCITY
    far = np.abs(np.where(finite, q - q_d, 0.0)) > error_limit
    joint = int(np.argmax(~finite | fast | far))
    name = joint_names[joint]
    if far[joint] and not fast[joint]:
        return (
            f"the closed loop diverged at t = {time:.4f} s: joint '{name}' ran away, "
            f"{abs(q[joint] - q_d[joint]):.4g} from the reference (more than its range plus "
            f"half a turn, {error_limit[joint]:.4g})"
        )
    value = f"{v[joint]:.4g}" if np.isfinite(v[joint]) else "non-finite"
    return (
        f"the closed loop diverged at t = {time:.4f} s: joint '{name}' "
        f"velocity {value} (limit {DIVERGENCE_VELOCITY:g})"
    )


def state_vector(name: str, value: Any, n: int) -> np.ndarray:
    """An initial position or velocity as n finite numbers; anything else refused."""
    try:
        vector = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name} = {value!r} must be {n} numbers") from None
    if vector.shape != (n,):
        raise ScenarioError(f"{name} has {vector.size} entries but the robot has {n} joints")
    if not np.all(np.isfinite(vector)):
        raise ScenarioError(f"{name} = {vector.tolist()} must be finite")
    return vector


def simulate(
    robot: Robot | Plant,
    controller: Controller,
    reference: Reference,
    disturbance: Disturbance,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    *,
    dt: float = 1e-3,
    substeps: int = DEFAULT_SUBSTEPS,
    duration: float = 10.0,
    effort_limits: bool = False,
    progress: Callable[[int], None] | None = None,
    sensing: SensingSettings | None = None,
    plant: PlantSettings | PlantEffects | None = None,
) -> SimulationResult:
    """Run the closed loop for ``duration`` seconds.

    Args:
        robot: Its true model is the plant (or any :class:`sfsmc.model.plant.Plant`).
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
        sensing: What the controller measures (:class:`sfsmc.simulation.sensing.SensingSettings`, a
            differentiator gain resolved, its noise stream ``sensing.stream``); None or the
            identity: the true state, bit for bit.
        plant: The plant integrated (``[plant]``, :class:`sfsmc.plant_settings.PlantSettings`:
            MuJoCo, friction, damping, armature, lag, payload); None or the default: the
            robot's true model on Pinocchio, bit for bit as without it.

    Raises:
        SimulationError: The state or the torque became non-finite or a velocity exceeded
            1e4 rad/s; the message gives the time and the joint, and ``error.result`` holds
            the samples before (None when the first command already failed).
    """
    grid = prepare_loop(robot, reference, disturbance, dt=dt, substeps=substeps, duration=duration)
    n, steps = robot.nv, grid.steps
    q = state_vector("initial_state.q", q0, n)
    v = state_vector("initial_state.v", np.zeros(n) if v0 is None else v0, n)
    sensor = None
    if sensing is not None and not sensing.is_identity:
        sensor = Sensor(
            sensing,
            dt,
            n,
            acceleration=nominal_acceleration(robot),
            observer_plant=nominal_plant_step(robot) if sensing.velocity == "observer" else None,
        )
        sensor.reset(q, v)
        seen = np.empty((2, steps + 1, n))
        q_seen, v_seen = seen  # what the controller reads: views, filled row by row
    limit = effort_box(robot, effort_limits)
    warn_if_the_law_ignores_the_box(controller, limit)
    effects = resolve_plant(robot, plant)
    stepper = integrator_for(robot, grid, effects)
    stepper.q[...], stepper.v[...] = q, v
    q, v = stepper.q, stepper.v  # advanced in place, not copied in and out each sample
    unstable, error_limit = np.zeros(1, dtype=bool), error_limits(robot)
    q_d, references = np.ascontiguousarray(grid.q_d), grid.references
    qs, vs = np.empty((steps + 1, n)), np.empty((steps + 1, n))
    taus, commanded = np.empty((steps + 1, n)), np.empty((steps + 1, n))
    sliding = np.full((steps + 1, n), np.nan)
    law_saturated = None

    def record(rows: int) -> SimulationResult:
        """The run's first ``rows`` samples (all of them, or those before a divergence)."""
        part = slice(0, rows)
        return SimulationResult(
            t=grid.t[part],
            q=qs[part],
            v=vs[part],
            q_d=grid.q_d[part],
            v_d=grid.v_d[part],
            a_d=grid.a_d[part],
            tau=taus[part],
            tau_commanded=commanded[part],
            e=tracking_error(qs[part], grid.q_d[part], robot),
            S=sliding[part],
            disturbance=grid.disturbance_at_samples[part],
            joint_names=robot.joint_names,
            dt=dt,
            substeps=substeps,
            controller=repr(controller),
            law_saturated=None if law_saturated is None else law_saturated[part],
            q_measured=None if sensor is None else q_seen[part],
            v_measured=None if sensor is None else v_seen[part],
        )

    sample = None  # one run's measurement after the first sample: one compiled call
    controller.reset()
    for k in range(steps + 1):
        time = grid.t[k]
        if sensor is None:
            command = np.asarray(controller(time, q, v, references[k]), dtype=float)
        else:  # the controller sees the measurements only
            if sample is not None:
                sample(k)  # writes rows k of q_seen and v_seen
            else:
                q_seen[k], v_seen[k] = sensor.measure(q, v, taus[k - 1] if k else None)
                if k == 0:
                    sample = sensor.bind_run(q, v, taus, seen)
            command = controller(time, q_seen[k], v_seen[k], references[k])
            command = np.asarray(command, dtype=float)
        tau = taus[k]  # the applied torque, recorded where it is made (limit inf: a copy)
        if command.shape != (n,) or not clip_into(command, limit, tau):
            raise SimulationError(
                f"{controller!r} returned a non-finite or mis-shaped torque at t = {time:.4f} s"
                f" (shape {command.shape})",
                result=record(k) if k > 0 else None,
            )
        qs[k], vs[k], commanded[k] = q, v, command
        diagnostics = controller.diagnostics()
        S = diagnostics.get("S")
        if S is not None:
            sliding[k] = S
        saturated = diagnostics.get("saturated")
        if saturated is not None:
            if law_saturated is None:
                law_saturated = np.zeros(steps + 1, dtype=bool)
            law_saturated[k] = saturated
        if k == steps:
            break
        stepper.advance(k, q, v, tau)
        diverged_rows(q, v, q_d[k + 1], error_limit, DIVERGENCE_VELOCITY, unstable)
        if unstable[0]:  # diverged(), without its wrapper: this is the hot path
            raise SimulationError(
                divergence_reason(robot.joint_names, time + dt, q, v, q_d[k + 1], error_limit),
                result=record(k + 1),
            )
        if (k + 1) % 100 == 0:
            check_interrupt()  # a Ctrl-C swallowed in a finaliser stops the run here
            if progress is not None:
                progress(k + 1)
    return record(steps + 1)
