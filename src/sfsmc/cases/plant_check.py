"""What the design assumes of the plant, against the plant ``[plant]`` declares.

The design's bounds are sampled between the URDF's rigid bodies (the "true" model) and the
law's nominal model, nothing else: sigma (eqs 27-28, or max ||I - M_hat M^-1|| in the
inertia-shaped form, readings item 14) and a0, a1 of eq 29,
``a0 = sigma (G_M + d_M) + G_m + d_M``, ``a1 = sigma C_M + C_m``, so the switching gain w of
eq 44 covers the model error and the declared disturbance bound d_M. An effect of ``[plant]``
the URDF does not have (friction, damping, armature, a payload) is uncertainty the bounds did
not see: :func:`plant_warnings` measures each against the room the design left for it and says
so when it exceeds it. The actuator lag is refused by the design itself above its measured
limit (:func:`sfsmc.control.actuator_lag.check_actuator_lag`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..control.design import Design
from ..model.bounds import sampling_box
from ..model.robot import Robot
from ..plant_settings import PlantSettings

#: Joint positions sampled for the payload's and armature's effect on g and sigma.
SAMPLES = 256


def friction_bound(robot: Robot, settings: PlantSettings) -> float:
    """||F_c|| + ||(F_v + b) v_lim|| [N m]: the friction and damping torque at the URDF's
    velocity limits (joints without one: at rest)."""
    names = robot.joint_names
    coulomb = settings.per_joint("coulomb_friction", names)
    viscous = settings.per_joint("viscous_friction", names) + settings.per_joint("damping", names)
    speed = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, 0.0)
    return float(np.linalg.norm(coulomb) + np.linalg.norm(viscous * speed))


def rigid_body_changes(robot: Robot, settings: PlantSettings, seed: int = 0) -> tuple[float, float]:
    """(max ||g_p(q) - g(q)|| [N m], max ||I - M_hat(q) M_p(q)^-1||) over sampled q: the extra
    gravity torque of the payload, and the model-error sigma of the plant with its payload and
    armature against the law's nominal model."""
    from scipy.stats import qmc

    from ..simulation.effects import plant_model

    model = plant_model(robot, settings)
    if model is robot.model:
        return 0.0, 0.0
    data = model.createData()
    lower, upper = sampling_box(robot)
    unit = qmc.Sobol(robot.nv, scramble=True, seed=seed).random(SAMPLES)
    gravity, sigma = 0.0, 0.0
    for q in lower + unit * (upper - lower):
        config = robot.configuration(q)
        g_p = pin.computeGeneralizedGravity(model, data, config)
        gravity = max(gravity, float(np.linalg.norm(g_p - robot.gravity_torque(q))))
        m_p = pin.crba(model, data, config)
        m_p = np.triu(m_p) + np.triu(m_p, 1).T
        error = np.eye(robot.nv) - robot.mass_matrix(q, nominal=True) @ np.linalg.inv(m_p)
        sigma = max(sigma, float(np.linalg.norm(error, 2)))
    return gravity, sigma


def plant_warnings(robot: Robot, design: Design, settings: PlantSettings) -> tuple[str, ...]:
    """One line for each declared effect the design's w or sigma does not cover."""
    if settings.is_nominal:
        return ()
    warnings = []
    room = max(0.0, design.a0 - design.uncertainty.a0)  # a0 above what eq 29 needs
    friction = friction_bound(robot, settings)
    gravity, sigma = rigid_body_changes(robot, settings)
    unmodelled = friction + gravity
    if unmodelled > room:
        parts = []
        if friction > 0:
            parts.append(f"friction and damping up to {friction:.4g} N m (at the velocity limits)")
        if gravity > 0:
            parts.append(f"the payload's gravity up to {gravity:.4g} N m")
        warnings.append(
            f"plant: {' and '.join(parts)} lie outside the design's a0 = {design.a0:.4g} N m, "
            f"which covers the URDF-vs-nominal model error and the disturbance bound d_M = "
            f"{design.uncertainty.d_M:.4g} N m only (eq 29; room left {room:.4g} N m): the law "
            "meets them as unmodelled uncertainty, outside eq 44's guarantee (docs/plants.md)"
        )
    if sigma > design.sigma:
        which = " and ".join(k for k in ("payload", "armature") if k in settings.declared())
        warnings.append(
            f"plant: the {which} raise max ||I - M_hat M_p^-1|| to {sigma:.4g}, "
            f"above the design's sigma = {design.sigma:.4g} (sampled without them, eq 28): "
            "the bounds did not see this plant (docs/plants.md)"
        )
    return tuple(warnings)
