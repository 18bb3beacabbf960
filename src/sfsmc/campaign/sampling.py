"""The samples of a campaign: initial states (scrambled Sobol) and plant draws (mass factors)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..exceptions import ScenarioError


def sample_initial_states(
    robot,
    count: int,
    seed: int,
    velocity_range: float | Sequence[float],
    position_range: float | None = None,
    center: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` initial states: positions within the joint limits, velocities in +-range.

    One scrambled Sobol sequence of dimension 2n (seeded): the first n coordinates scaled into
    :func:`sfsmc.model.bounds.sampling_box` (the limits, a range wider than a turn cut to one turn)
    [rad or m], or, with ``position_range``, into ``center`` +- position_range clipped into
    that box; the last n into [-velocity_range, velocity_range] [rad/s or m/s].
    """
    from scipy.stats import qmc

    from ..model.bounds import sampling_box

    n = robot.nv
    speed = _velocity_range(velocity_range, n)
    lower, upper = sampling_box(robot)
    if position_range is not None:
        if not (math.isfinite(position_range) and position_range > 0):
            raise ScenarioError(f"--position-range = {position_range} must be > 0 [rad]")
        middle = np.zeros(n) if center is None else np.asarray(center, dtype=float)
        lower = np.clip(middle - position_range, lower, upper)
        upper = np.clip(middle + position_range, lower, upper)
    sampler = qmc.Sobol(d=2 * n, scramble=True, seed=seed)
    unit = sampler.random_base2(max(1, math.ceil(math.log2(count))))[:count]
    return lower + unit[:, :n] * (upper - lower), (2.0 * unit[:, n:] - 1.0) * speed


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
