"""The plant's effects on Pinocchio: the rigid bodies the plant has (payload, armature) and the
RK4 step that applies friction, damping and actuator lag (``[plant]``,
:class:`sfsmc.plant_settings.PlantSettings`).

The plant integrated is::

    M_p(q) q_ddot + C_p(q, q_dot) q_dot + g_p(q) = tau_a + d - (F_v + b) q_dot - F_c s,
    T tau_a_dot = tau - tau_a                          (with a lag; else tau_a = tau),

with M_p, C_p, g_p the URDF's rigid bodies plus the declared payload and armature (the law's
nominal model and the design's bounds have neither), and s in Sign(q_dot) the set-valued sign
of Coulomb friction. It is integrated by the loop's own classical RK4 (the same stages as
:class:`sfsmc.simulation.loop.Integrator`, the actuator state as a third row) with Coulomb
friction resolved once per RK4 step by a **stick/slip switch**:

- at the step's start, every joint with friction at rest (v_i = 0 exactly) is a candidate to
  stick; the friction torque that keeps the candidates at rest is solved for exactly,
  lambda = ((M^-1)_SS)^-1 a0_S with a0 the acceleration without it (ABA), and where a joint
  would need more than its friction level (|lambda_i| > F_c,i) the one that needs most is
  released to slide towards sign(lambda_i) and the rest solved again;
- in the step's four stages a held joint's acceleration is zero (its friction is the stage's
  lambda) and a sliding joint's friction is -F_c s_i with s_i frozen (its velocity's sign at
  the step's start, or its breakaway direction): the right-hand side is smooth within the step;
- a sliding joint whose velocity changed sign within the step has stopped in it: it ends the
  step at rest (v_i = 0), and the next step holds it or lets it slide the other way.

So a joint at rest under a torque below its friction level stays at rest exactly (its q
unchanged to the bit, no chatter of the plant itself), and a joint breaks away the step its
torque exceeds the level. A reversal costs O(h |a|) in velocity once (not every step).

:class:`EffectIntegrator` is the Python step (B runs or one); the compiled step
(:mod:`sfsmc.simulation.plant_step`) does the same in C++ for one run. Viscous damping and lag
give the same numbers in both to the bit; a held joint's solve (numpy's against Eigen's LDL^T)
to round-off.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..exceptions import ScenarioError
from ..model.robot import Robot
from ..plant_settings import PlantSettings


@dataclass(frozen=True, eq=False)
class PlantEffects:
    """:class:`PlantSettings` resolved on a robot: the plant's model and per-joint arrays.

    Attributes:
        settings: What was declared.
        model: The plant's rigid bodies: the robot's true model, armature added, payload
            attached (the same object as ``robot.model`` when there is neither).
        coulomb: F_c per joint [N m or N]; viscous: F_v + b per joint [N m s/rad or N s/m];
            lag: actuator time constants [s] (0: none).
    """

    settings: PlantSettings
    model: pin.Model
    coulomb: np.ndarray
    viscous: np.ndarray
    lag: np.ndarray

    @property
    def dynamic(self) -> bool:
        """Friction, damping or lag: the step itself changes (not only the model)."""
        return bool(np.any(self.coulomb) or np.any(self.viscous) or np.any(self.lag))


def plant_effects(
    robot: Robot, settings: PlantSettings, base: pin.Model | None = None
) -> PlantEffects:
    """The plant ``settings`` declare, on ``robot`` (or on ``base``, a model of the robot with
    its masses scaled, certify's draws); a bad length or link is one line."""
    names = robot.joint_names
    settings.check_joints(names)
    return PlantEffects(
        settings=settings,
        model=plant_model(robot, settings, base),
        coulomb=settings.per_joint("coulomb_friction", names),
        viscous=settings.per_joint("viscous_friction", names)
        + settings.per_joint("damping", names),
        lag=settings.per_joint("actuator_lag", names),
    )


def payload_frame(robot: Robot, link: str | None) -> tuple[str, int, pin.SE3]:
    """(link name, Pinocchio joint, placement of the link's frame in that joint's frame) of the
    payload's link; default the child link of the last moving joint.

    Raises:
        ScenarioError: ``link`` is not a link of the robot (the links listed).
    """
    model = robot.model
    bodies = [f for f in model.frames if f.type == pin.FrameType.BODY]
    if link is None:
        last = model.njoints - 1
        frame = next(f for f in bodies if f.parentJoint == last)
    else:
        found = [f for f in bodies if f.name == link]
        if not found:
            names = ", ".join(f.name for f in bodies)
            raise ScenarioError(
                f"plant.payload_link = '{link}' is not a link of {robot.name} ({names})"
            )
        frame = found[0]
    return frame.name, int(frame.parentJoint), frame.placement


def plant_model(robot: Robot, settings: PlantSettings, base: pin.Model | None = None) -> pin.Model:
    """The robot's true model (or ``base``) with the declared armature added and the payload
    attached."""
    base = robot.model if base is None else base
    extra = settings.per_joint("armature", robot.joint_names)
    if settings.payload == 0 and not np.any(extra):
        return base
    model = base.copy()
    model.armature = np.asarray(model.armature, dtype=float) + extra
    if settings.payload > 0:
        _, joint, placement = payload_frame(robot, settings.payload_link)
        point = pin.Inertia(
            float(settings.payload), np.asarray(settings.payload_offset, float), np.zeros((3, 3))
        )
        model.inertias[joint] = model.inertias[joint] + placement.act(point)
    return model


Minverse = Callable[[int, np.ndarray], np.ndarray]


class EffectIntegrator:
    """The plant with its effects from one sample to the next (module docstring), on states
    of one shape, (n,) or (B, n): ``substeps`` RK4 steps under the held command.

    Args:
        acceleration: (q, v, torque) -> ABA of the plant, for states of the given shape.
        minverse: (run, q) -> M^-1(q) (n, n) of that run's plant (Coulomb friction only).
        grid: The loop's grid (disturbance at every half RK4 step).
        shape: (n,) or (B, n).
        effects: The resolved effects.
    """

    def __init__(self, acceleration, minverse: Minverse, grid, shape, effects: PlantEffects):
        self.acceleration, self.minverse, self.grid = acceleration, minverse, grid
        self.effects = effects
        self.shape = tuple(shape)
        self.q, self.v = np.zeros(shape), np.zeros(shape)
        self.actuator = np.zeros(shape)  # the actuators' torque state [N m]
        self._lagged = effects.lag > 0

    def _stage(self, q, v, u, d, stuck, slip):
        """One stage's acceleration (B, n) and each run's held-joint friction need."""
        e = self.effects
        torque = u - e.viscous * v - e.coulomb * slip
        a = np.array(
            self.acceleration(
                q.reshape(self.shape), v.reshape(self.shape), (torque + d).reshape(self.shape)
            ),
            dtype=float,
        )
        a = a.reshape(q.shape)
        holds = {}
        for b in np.flatnonzero(stuck.any(axis=1)):
            rows = np.flatnonzero(stuck[b])
            minv = self.minverse(int(b), q[b])
            hold = np.linalg.solve(minv[np.ix_(rows, rows)], a[b, rows])
            a[b] -= minv[:, rows] @ hold
            a[b, rows] = 0.0
            holds[int(b)] = (rows, hold)
        return a, holds

    def _decide(self, q, v, u, d):
        """The stick/slip switch at a step's start; stage 1's acceleration with it."""
        coulomb = self.effects.coulomb
        friction = np.broadcast_to(coulomb > 0, q.shape)
        stuck = friction & (v == 0.0)
        slip = np.where(friction & ~stuck, np.sign(v), 0.0)
        while True:
            a, holds = self._stage(q, v, u, d, stuck, slip)
            released = False
            for b, (rows, hold) in holds.items():
                ratio = np.abs(hold) / coulomb[rows]
                worst = int(np.argmax(ratio))
                if ratio[worst] > 1.0:
                    joint = rows[worst]
                    stuck[b, joint] = False
                    slip[b, joint] = 1.0 if hold[worst] > 0 else -1.0
                    released = True
            if not released:
                return a, stuck, slip

    def advance(self, k: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        """Integrate from sample k to k + 1, overwriting ``q`` and ``v``."""
        grid, h = self.grid, self.grid.h
        runs = q.reshape(-1, q.shape[-1]).shape[0]
        n = q.shape[-1]
        q1, v1 = q.reshape(runs, n).copy(), v.reshape(runs, n).copy()
        command = np.broadcast_to(tau, (runs, n)) if tau.ndim == 1 else tau.reshape(runs, n)
        actuator = self.actuator.reshape(runs, n)
        if k == 0:  # the actuator starts at the first command
            actuator[...] = command
        lagged, lag = self._lagged, np.where(self._lagged, self.effects.lag, 1.0)
        u1 = np.where(lagged, actuator, command)
        rows = 2 * grid.substeps
        d = grid.d[rows * k : rows * (k + 1) + 1]
        half, sixth = 0.5 * h, h / 6.0

        def rate(u):
            return np.where(lagged, (command - u) / lag, 0.0)

        for i in range(0, rows, 2):
            a1, stuck, slip = self._decide(q1, v1, u1, d[i])
            du1 = rate(u1)
            q2, v2, u2 = q1 + half * v1, v1 + half * a1, u1 + half * du1
            a2, _ = self._stage(q2, v2, u2, d[i + 1], stuck, slip)
            du2 = rate(u2)
            q3, v3, u3 = q1 + half * v2, v1 + half * a2, u1 + half * du2
            a3, _ = self._stage(q3, v3, u3, d[i + 1], stuck, slip)
            du3 = rate(u3)
            q4, v4, u4 = q1 + h * v3, v1 + h * a3, u1 + h * du3
            a4, _ = self._stage(q4, v4, u4, d[i + 2], stuck, slip)
            du4 = rate(u4)
            q1 = q1 + sixth * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
            v1 = v1 + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            u1 = u1 + sixth * (du1 + 2.0 * du2 + 2.0 * du3 + du4)
            v1 = np.where((slip != 0.0) & (slip * v1 < 0.0), 0.0, v1)  # stopped within the step
        q[...], v[...] = q1.reshape(q.shape), v1.reshape(v.shape)
        actuator[...] = np.where(lagged, u1, actuator)
