"""A MuJoCo model of a :class:`sfsmc.model.robot.Robot`, built from the same URDF, for cross-checks.

The model is the product's MuJoCo plant with no effect (:mod:`sfsmc.simulation.mujoco_plant`,
where what this module learned now lives); here it is wrapped with the calls the tests make.

MuJoCo shares no rigid-body code with Pinocchio (its own URDF parser, composite-rigid-body
M(q), recursive Newton-Euler bias, sparse LDL^T forward dynamics), so agreement with it tests
the plant the project integrates. MuJoCo is made to see exactly the rigid bodies Pinocchio sees:

- visuals, collisions and materials are stripped from the URDF (only inertials matter, and
  MuJoCo's compiler would try to load every mesh);
- the Robot's locked joints become ``fixed`` joints whose origin absorbs the lock position
  (the neutral position 0 clipped into the joint's limits, as the Robot locks them), and
  ``<mimic>`` tags are dropped;
- compiler: ``fusestatic`` off (MuJoCo's URDF import turns it on and would merge the child of
  every fixed joint into its parent; unfused, MuJoCo's bodies are the URDF's links one to
  one, so each can be checked against its ``<inertial>``, and Pinocchio's own merging of
  fixed and locked links is tested rather than repeated), ``balanceinertia`` off and
  ``boundmass`` 0 (both would alter inertias), ``inertiafromgeom`` off (no mass from
  geometry), ``discardvisual`` on, ``boundinertia`` only for point masses (see
  :data:`BOUND_INERTIA`);
- joint armature = rotor mass x gear_ratio^2 from the SRDF's ``<rotor_params>`` (what
  ``pinocchio.loadRotorParameters`` adds), read from the SRDF here, not from Pinocchio;
- joint damping and frictionloss 0 (Pinocchio's ABA ignores the URDF's ``<dynamics>``), all
  constraints off (joint limits, friction loss: the Pinocchio plant has none), gravity the
  Robot's, the RK4 integrator.

Joints are matched between the engines by name, never by position.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sfsmc.model.robot import Robot
from sfsmc.simulation.mujoco_plant import (
    BOUND_INERTIA,
    MJ_MINVAL,
    build_mujoco_model,
    has_point_mass,
    link_inertias,
    mujoco_urdf,
    rotor_armature,
)

__all__ = [
    "BOUND_INERTIA",
    "MJ_MINVAL",
    "MujocoTwin",
    "build_twin",
    "has_point_mass",
    "link_inertias",
    "mujoco_urdf",
    "rotor_armature",
]


@dataclass
class MujocoTwin:
    """A compiled MuJoCo model of a Robot, with the joint maps between the two.

    Attributes:
        model, data: MuJoCo's model and data.
        qpos_index: For each Robot joint (Robot order), its address in ``data.qpos``.
        dof_index: For each Robot joint (Robot order), its address in ``data.qvel`` and every
            dof-indexed array (qfrc_*, qacc, rows and columns of M).
        urdf: The URDF text MuJoCo compiled.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    qpos_index: np.ndarray
    dof_index: np.ndarray
    urdf: str

    def set_state(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray | None = None) -> None:
        """Load joint positions [rad or m], velocities and applied torques [N m], Robot order."""
        self.data.qpos[:] = 0.0
        self.data.qvel[:] = 0.0
        self.data.qfrc_applied[:] = 0.0
        self.data.qpos[self.qpos_index] = q
        self.data.qvel[self.dof_index] = v
        if tau is not None:
            self.data.qfrc_applied[self.dof_index] = tau

    def dynamics(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M(q) [kg m^2], bias C(q, v) v + g(q) [N m] and qacc [rad/s^2], in Robot order."""
        self.set_state(q, v, tau)
        mujoco.mj_forward(self.model, self.data)
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, full)
        pick = np.ix_(self.dof_index, self.dof_index)
        return (
            full[pick],
            self.data.qfrc_bias[self.dof_index].copy(),
            self.data.qacc[self.dof_index].copy(),
        )


def build_twin(robot: Robot, timestep: float = 1e-4) -> MujocoTwin:
    """Compile the MuJoCo model of ``robot`` (the module docstring of
    :mod:`sfsmc.simulation.mujoco_plant` gives every setting)."""
    built = build_mujoco_model(robot, None, timestep)
    return MujocoTwin(built.model, built.data(), built.qpos_index, built.dof_index, built.source)
