"""The samples of a campaign: initial states (scrambled Sobol) and plant draws (mass factors)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..cases.plan import reference_box
from ..exceptions import ScenarioError

#: Initial velocities of a joint without a URDF velocity limit [rad/s or m/s].
FALLBACK_VELOCITY = 1.0
#: A start must be able to stop before its limit on this share of the joint's deceleration
#: authority (:func:`stoppable_velocities`).
STOP_SHARE = 0.5


def sample_initial_states(
    robot,
    count: int,
    seed: int,
    velocity_range: float | Sequence[float] | None = None,
    position_range: float | None = None,
    center: np.ndarray | None = None,
    reference_starts: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``count`` initial states anywhere the robot allows, and the references' starts.

    One scrambled Sobol sequence (seeded) of dimension 2n, or 3n with ``reference_starts``:
    the first n coordinates scaled into the joint limits (the whole range of a bounded joint,
    one turn of a continuous one) [rad or m], or, with ``position_range``, into ``center`` +-
    position_range clipped into the limits; the next n into +- each joint's URDF velocity limit
    (``velocity_range`` None; :data:`FALLBACK_VELOCITY` where the URDF gives none), or into
    +- ``velocity_range`` [rad/s or m/s], and then no faster towards a limit than the joint
    can stop before it (:func:`stoppable_velocities`); the last n, if asked, into the limits
    shrunk as the default move's are (:func:`sfsmc.cases.plan.reference_box`): where each
    run's reference starts (readings item 37).
    """
    from scipy.stats import qmc

    n = robot.nv
    if velocity_range is None:
        limit = np.asarray(robot.velocity_limit, dtype=float)
        speed = np.where(np.isfinite(limit), limit, FALLBACK_VELOCITY)
    else:
        speed = _velocity_range(velocity_range, n)
    lower, upper = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    box_lower, box_upper = lower, upper
    if position_range is not None:
        if not (math.isfinite(position_range) and position_range > 0):
            raise ScenarioError(f"--position-range = {position_range} must be > 0 [rad]")
        middle = np.zeros(n) if center is None else np.asarray(center, dtype=float)
        lower = np.clip(middle - position_range, box_lower, box_upper)
        upper = np.clip(middle + position_range, box_lower, box_upper)
    dimensions = 3 * n if reference_starts else 2 * n
    sampler = qmc.Sobol(d=dimensions, scramble=True, seed=seed)
    unit = sampler.random_base2(max(1, math.ceil(math.log2(count))))[:count]
    q0 = lower + unit[:, :n] * (upper - lower)
    v0 = stoppable_velocities(robot, q0, (2.0 * unit[:, n : 2 * n] - 1.0) * speed)
    starts = None
    if reference_starts:  # inside the limits, as the default move is
        inner_lower, inner_upper = reference_box(robot)
        starts = inner_lower + unit[:, 2 * n :] * (inner_upper - inner_lower)
    return q0, v0, starts


def stoppable_velocities(robot, q0: np.ndarray, v0: np.ndarray) -> np.ndarray:
    """``v0`` with each joint's speed towards the limit it moves to capped at sqrt(2 a d)
    [rad/s or m/s]: d the distance to that limit, a = :data:`STOP_SHARE` (effort_i - |g_i(q0)|)
    (M^-1(q0))_ii, a share of the deceleration the effort left over from holding the arm
    against gravity could give the joint with every other joint free (an upper bound).

    A start faster than sqrt(2 a d) at the full share passes the limit whatever any
    controller commands (UR5's elbow 0.6 mrad from its limit at 2.23 rad/s needs 9.7 mrad to
    stop): it is not a state the robot allows. Half of it leaves room for the other joints and
    the braking itself (capped at the full authority without gravity, the law passed that
    limit by 1.8 mrad; at half, it stayed within 0.74 mrad; xArm7's shoulder, 0.21 rad from
    its limit at 2 rad/s with most of its 50 N m holding the arm up, passed it by 0.23 rad
    before gravity was counted). The law itself knows no limits and brakes at its reaching
    law's pace, so a start a few mm from a limit at speed can still pass it: the verdict says
    so (readings item 37). Joints without an effort limit or a bounded range are left as drawn.
    """
    lower, upper = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    effort = np.asarray(robot.effort_limit, dtype=float)
    capped = np.array(v0, dtype=float)
    for k, (q, v) in enumerate(zip(q0, capped, strict=True)):
        spare = np.maximum(effort - np.abs(robot.gravity_torque(q)), 0.0)
        authority = STOP_SHARE * spare * np.diag(np.linalg.inv(robot.mass_matrix(q)))
        room = np.where(v > 0, upper - q, q - lower)
        limit = np.sqrt(2.0 * authority * np.maximum(room, 0.0))
        bounded = np.isfinite(limit)
        capped[k, bounded] = np.clip(v[bounded], -limit[bounded], limit[bounded])
    return capped


def sample_mass_factors(count: int, seed: int, mass_range: Sequence[float]) -> np.ndarray:
    """Factors on the true link masses and inertias: 1 (the URDF), then uniform in the range."""
    low, high = _mass_range(mass_range)
    rng = np.random.default_rng([seed, 1])
    return np.concatenate(([1.0], rng.uniform(low, high, count - 1)))


def _velocity_range(value: float | Sequence[float], n: int) -> np.ndarray:
    try:
        speed = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise ScenarioError(
            f"--velocity-range = {value!r} must be one number or {n} numbers [rad/s]"
        ) from None
    if not np.all(np.isfinite(speed) & (speed >= 0)):
        raise ScenarioError(f"--velocity-range = {value!r} must be finite and >= 0 [rad/s]")
    return speed


def _mass_range(value: Sequence[float]) -> tuple[float, float]:
    try:
        low, high = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ScenarioError(f"--mass-range = {value!r} must be two numbers LOW HIGH") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= 1.0 <= high):
        raise ScenarioError(
            f"--mass-range = {low:g} {high:g} must satisfy 0 < LOW <= 1 <= HIGH (around the URDF)"
        )
    return low, high


def sample_plant_draws(base, count: int, seed: int, plant_range: Sequence[float]) -> list:
    """``count`` plants: draw 0 the one declared (``[plant]`` / ``--plant``), draws 1..K-1 each
    declared effect scaled by its own factor uniform in ``plant_range`` (friction, damping,
    armature and lag one factor for all joints; the payload's mass, not its offset).

    Raises:
        ScenarioError: More than one draw of a plant with no effect declared, or a bad range.
    """
    low, high = _plant_range(plant_range)
    if count > 1 and base.is_nominal:
        raise ScenarioError(
            f"--plant-draws = {count} samples the declared plant effects, and none is declared: "
            "give them with --plant or [plant] (coulomb_friction, viscous_friction, damping, "
            "armature, actuator_lag, payload)"
        )
    rng = np.random.default_rng([seed, 2])
    draws = [base]
    for _ in range(count - 1):
        draws.append(base.scaled({key: float(rng.uniform(low, high)) for key in base.declared()}))
    return draws


def _plant_range(value: Sequence[float]) -> tuple[float, float]:
    try:
        low, high = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ScenarioError(f"--plant-range = {value!r} must be two numbers LOW HIGH") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
        raise ScenarioError(f"--plant-range = {low:g} {high:g} must satisfy 0 <= LOW <= HIGH")
    return low, high
