"""A reference that starts where the robot is: jerk-limited motion through waypoints (ruckig).

``[reference] kind = "online"`` plans, from the measured initial state (q0, v0), a
time-optimal motion to each waypoint in turn within per-joint velocity, acceleration and jerk
limits, with the online trajectory generator `ruckig <https://ruckig.com>`_ (Berscheid and
Kroeger, "Jerk-limited real-time trajectory generation with arbitrary target states", RSS
2021). The joints are time-synchronized (all arrive together) and every segment ends at rest
(v = a = 0) on its waypoint.

Intermediate waypoints: the community version of ruckig computes a trajectory through
intermediate waypoints only via its cloud API (Ruckig Pro); sfsmc never calls it. We chain one
community trajectory per waypoint instead, each from rest at the previous waypoint (the first
from (q0, v0, a = 0)) to rest at the next: the robot stops at every waypoint, which is slower
than passing through them but stays within the same limits.

The result is a :class:`sfsmc.simulation.references.Reference`: jerk-bounded, so q_d, v_d and a_d
are continuous (C2, as the loops require). Before t0 it continues the initial state at constant
velocity (a = 0, so C2 at t0); after the last segment it holds the last waypoint.

Spec (``kind`` is required; a scalar is used for every joint)::

    [reference]
    kind = "online"
    waypoints = [[0.5, -1.0, 1.2, 0.0, 1.5, 0.0], [0.0, -1.5, 1.5, 0.0, 1.5, 0.0]]  # [rad]
    max_acceleration = 2.0          # [rad/s^2], > 0
    max_jerk = 20.0                 # [rad/s^3], > 0
    max_velocity = [1.0, 1.0, 1.5, 2.0, 2.0, 2.0]   # optional [rad/s]: default the URDF's
    t0 = 0.0                        # optional [s]: when the motion starts

Refused with one line: a waypoint outside a joint's limits (continuous joints are not
limited), a limit <= 0, a vector of the wrong length, a velocity limit above the URDF's, a joint
without a URDF velocity limit and no ``max_velocity``, and a plan whose first segment (carried
by the initial velocity) would leave a joint's limits.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import ScenarioError
from ..specs import as_vector, check_keys, check_kind, fmt, spec_scalar, spec_vector
from .references import Reference, Triple

if TYPE_CHECKING:
    from ..model.robot import Robot

__all__ = ["OnlineReference", "online_reference"]


def _import_ruckig():
    try:
        import ruckig
    except ImportError:  # pragma: no cover - ruckig is a dependency
        raise ScenarioError(
            "reference kind = 'online' needs the ruckig package (pip install ruckig)"
        ) from None
    return ruckig


@dataclass(frozen=True, eq=False)
class OnlineReference(Reference):
    """Time-optimal jerk-limited motion from (q0, v0) through ``waypoints``, stopping at each.

    Args:
        waypoints: Positions to reach in turn [rad or m], shape (m, n) (m >= 1).
        q0, v0: Initial position [rad] and velocity [rad/s], length n (initial acceleration 0).
        max_velocity, max_acceleration, max_jerk: Per-joint limits (> 0) [rad/s, rad/s^2,
            rad/s^3]. An initial |v0| above max_velocity is first braked (ruckig's brake
            profile), the only time the limit can be exceeded.
        t0: Start time of the motion [s].
        lower, upper: Optional position limits [rad]; the plan is refused if it leaves them
            (None, or +-inf entries: no limit).
    """

    waypoints: np.ndarray
    q0: np.ndarray
    v0: np.ndarray
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray
    t0: float = 0.0
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    _segments: tuple[Any, ...] = field(init=False, repr=False)
    _ends: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        ruckig = _import_ruckig()
        waypoints = np.atleast_2d(np.asarray(self.waypoints, dtype=float))
        n = waypoints.shape[1]
        vectors = {}
        for name in ("q0", "v0", "max_velocity", "max_acceleration", "max_jerk"):
            value = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,)).copy()
            vectors[name] = value
        for name in ("max_velocity", "max_acceleration", "max_jerk"):
            bad = ~(np.isfinite(vectors[name]) & (vectors[name] > 0))
            if bad.any():
                i = int(np.argmax(bad))
                raise ScenarioError(
                    f"OnlineReference.{name}[{i}] = {fmt(float(vectors[name][i]))} must be "
                    "finite and > 0"
                )
        if not (np.all(np.isfinite(waypoints)) and np.all(np.isfinite(vectors["q0"]))):
            raise ScenarioError("OnlineReference: the waypoints and q0 must be finite")
        if not np.all(np.isfinite(vectors["v0"])):
            raise ScenarioError("OnlineReference: v0 must be finite")
        for name, value in vectors.items():
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        waypoints.setflags(write=False)
        object.__setattr__(self, "waypoints", waypoints)
        object.__setattr__(self, "t0", float(self.t0))

        generator = ruckig.Ruckig(n)  # no waypoints: the community algorithm, computed locally
        segments, ends, start, velocity = [], [], self.q0, self.v0
        elapsed = self.t0
        for target in waypoints:
            segment = ruckig.InputParameter(n)
            segment.current_position = start.tolist()
            segment.current_velocity = velocity.tolist()
            segment.current_acceleration = [0.0] * n
            segment.target_position = target.tolist()
            segment.target_velocity = [0.0] * n
            segment.target_acceleration = [0.0] * n
            segment.max_velocity = self.max_velocity.tolist()
            segment.max_acceleration = self.max_acceleration.tolist()
            segment.max_jerk = self.max_jerk.tolist()
            trajectory = ruckig.Trajectory(n)
            try:
                result = generator.calculate(segment, trajectory)
            except (ruckig.RuckigError, RuntimeError, ValueError) as error:
                # invalid input, or a result code the binding's enum lacks (-101: a duration
                # beyond ruckig's range)
                reason = " ".join(str(error).replace("[ruckig]", "").split())
                raise ScenarioError(
                    f"OnlineReference: ruckig could not plan segment {len(segments)}: {reason}"
                ) from None
            if result not in (ruckig.Result.Working, ruckig.Result.Finished):
                raise ScenarioError(
                    f"OnlineReference: ruckig could not plan segment {len(segments)} ({result})"
                )
            self._check_limits(trajectory, len(segments))
            elapsed += trajectory.duration
            segments.append(trajectory)
            ends.append(elapsed)
            start, velocity = target, np.zeros(n)
        object.__setattr__(self, "_segments", tuple(segments))
        object.__setattr__(self, "_ends", np.array(ends))

    def _check_limits(self, trajectory: Any, index: int) -> None:
        if self.lower is None and self.upper is None:
            return
        n = self.n
        lower = np.full(n, -np.inf) if self.lower is None else np.asarray(self.lower, float)
        upper = np.full(n, np.inf) if self.upper is None else np.asarray(self.upper, float)
        for i, extrema in enumerate(trajectory.position_extrema):
            if extrema.min < lower[i] - 1e-12 or extrema.max > upper[i] + 1e-12:
                value, limit = (
                    (extrema.min, lower[i]) if extrema.min < lower[i] else (extrema.max, upper[i])
                )
                raise ScenarioError(
                    f"OnlineReference: segment {index} would take joint {i} to {value:.6g}, "
                    f"beyond its limit {limit:.6g} (the initial velocity carries it past the "
                    "waypoint)"
                )

    @property
    def n(self) -> int:
        return self.waypoints.shape[1]

    @property
    def duration(self) -> float:
        """Length of the whole motion [s] (from t0 to rest on the last waypoint)."""
        return float(self._ends[-1] - self.t0)

    @property
    def segment_ends(self) -> np.ndarray:
        """Times [s] at which the robot comes to rest on each waypoint."""
        return self._ends.copy()

    def _evaluate(self, t: np.ndarray) -> Triple:
        n = self.n
        q, v, a = np.empty((len(t), n)), np.empty((len(t), n)), np.zeros((len(t), n))
        before = t < self.t0
        q[before] = self.q0 + self.v0 * (t[before, None] - self.t0)
        v[before] = self.v0
        after = t >= self._ends[-1]
        q[after], v[after] = self.waypoints[-1], 0.0
        starts = np.concatenate([[self.t0], self._ends[:-1]])
        segment_of = np.searchsorted(self._ends, t, side="right")
        for k in np.flatnonzero(~before & ~after):
            segment = segment_of[k]
            position, velocity, acceleration = self._segments[segment].at_time(
                float(t[k] - starts[segment])
            )
            q[k], v[k], a[k] = position, velocity, acceleration
        return q, v, a


def online_reference(
    spec: Mapping[str, Any],
    q0: np.ndarray,
    v0: np.ndarray,
    robot: Robot,
    *,
    where: str = "reference",
) -> OnlineReference:
    """The ``kind = "online"`` reference of a TOML table (format in the module docstring).

    Args:
        spec: The ``[reference]`` table.
        q0, v0: The measured initial state [rad, rad/s], length nv: where the motion starts.
        robot: Its URDF gives the velocity limits (``model.velocityLimit``) and the joint
            limits the waypoints must respect.
        where: The table's name in error messages.

    Raises:
        ScenarioError: One line naming the key, its value and the rule broken.
    """
    check_kind(spec, where, ("online",))
    check_keys(spec, where, ["waypoints", "max_acceleration", "max_jerk"], ["max_velocity", "t0"])
    n, names = robot.nv, robot.joint_names
    q0 = _state(f"{where}: the initial position q0", q0, n)
    v0 = _state(f"{where}: the initial velocity v0", v0, n)
    waypoints = spec["waypoints"]
    if not isinstance(waypoints, list | tuple) or not waypoints:
        raise ScenarioError(f"{where}.waypoints = {fmt(waypoints)} must be a non-empty list")
    points = np.array([as_vector(p, f"{where}.waypoints[{k}]", n) for k, p in enumerate(waypoints)])
    bounded = np.array([joint.kind != "continuous" for joint in robot.joints])
    for k, point in enumerate(points):
        outside = bounded & ((point < robot.lower) | (point > robot.upper))
        if outside.any():
            i = int(np.argmax(outside))
            raise ScenarioError(
                f"{where}.waypoints[{k}][{i}] = {point[i]:.6g} is outside joint '{names[i]}' "
                f"limits [{robot.lower[i]:.6g}, {robot.upper[i]:.6g}]"
            )
    limits = {}
    for key, unit in (("max_acceleration", "rad/s^2"), ("max_jerk", "rad/s^3")):
        limits[key] = _positive(spec_vector(spec, key, where, n), f"{where}.{key}", unit)
    urdf = np.asarray(robot.model.velocityLimit, dtype=float)
    has_urdf = np.isfinite(urdf) & (urdf > 0)
    if "max_velocity" in spec:
        velocity = _positive(
            spec_vector(spec, "max_velocity", where, n), f"{where}.max_velocity", "rad/s"
        )
        above = has_urdf & (velocity > urdf)
        if above.any():
            i = int(np.argmax(above))
            raise ScenarioError(
                f"{where}.max_velocity[{i}] = {velocity[i]:.6g} exceeds joint '{names[i]}' URDF "
                f"velocity limit {urdf[i]:.6g} rad/s"
            )
    else:
        if not has_urdf.all():
            i = int(np.argmax(~has_urdf))
            raise ScenarioError(
                f"joint '{names[i]}' has no velocity limit in the URDF: give {where}.max_velocity"
            )
        velocity = urdf.copy()
    lower = np.where(bounded, robot.lower, -np.inf)
    upper = np.where(bounded, robot.upper, np.inf)
    try:
        return OnlineReference(
            waypoints=points,
            q0=q0,
            v0=v0,
            max_velocity=velocity,
            t0=spec_scalar(spec, "t0", where, 0.0),
            lower=lower,
            upper=upper,
            **limits,
        )
    except ScenarioError as error:
        message = str(error).replace("OnlineReference: ", f"{where}: ")
        for i, name in enumerate(names):
            message = message.replace(f"joint {i} ", f"joint '{name}' ")
        raise ScenarioError(message) from None


def _positive(values: np.ndarray, label: str, unit: str) -> np.ndarray:
    bad = ~(values > 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise ScenarioError(f"{label}[{i}] = {values[i]:.6g} must be > 0 [{unit}]")
    return values


def _state(label: str, value: Any, n: int) -> np.ndarray:
    """The initial q0 or v0 as a finite vector of n numbers."""
    try:
        vector = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ScenarioError(f"{label} = {fmt(value)} must be {n} numbers") from None
    if vector.shape != (n,) or not np.all(np.isfinite(vector)):
        raise ScenarioError(f"{label} = {fmt(vector)} must be {n} finite numbers (one per joint)")
    return vector
