"""A MuJoCo model of a :class:`sfsmc.model.robot.Robot`, built from the same URDF, for cross-checks.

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
from lxml import etree
from scipy.spatial.transform import Rotation

from sfsmc.model.robot import Robot

#: MuJoCo's mjMINVAL: it refuses a moving body with a principal inertia below this [kg m^2].
MJ_MINVAL = 1e-15

#: ``compiler.boundinertia`` for robots with point masses [kg m^2]. The paper's arm is two point
#: masses (zero inertia about their centres) on moving links, which MuJoCo refuses. The bound
#: raises each principal inertia below it to it, so it moves M(q) by at most 1e-14 per such
#: body: below 1e-14 relative to the paper arm's M (diagonal >= 5 kg m^2 from the rotors).
#: It is set only when a moving link needs it: it also gives every massless frame (UR5's
#: ``tool0``, ``ee_link``, ...) that rotational inertia, which moved M by 6e-14 (UR5) to
#: 4e-13 (UR3) relative, against 3e-15 without it.
BOUND_INERTIA = 1e-14

_PARSER = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True)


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


def rotor_armature(srdf_text: str) -> dict[str, float]:
    """Joint name -> armature = mass x gear_ratio^2 [kg m^2] from an SRDF's ``<rotor_params>``."""
    root = etree.fromstring(srdf_text.encode("utf-8"), _PARSER)
    armature: dict[str, float] = {}
    for params in root.iter("rotor_params"):
        for joint in params.iter("joint"):
            mass = float(joint.get("mass", "0"))
            gear = float(joint.get("gear_ratio", "1"))
            armature[joint.get("name")] = armature.get(joint.get("name"), 0.0) + mass * gear**2
    return armature


def mujoco_urdf(robot: Robot) -> str:
    """The Robot's URDF with geometry stripped and its locked joints made fixed."""
    root = etree.fromstring(robot.urdf_xml.encode("utf-8"), _PARSER)
    for tag in ("visual", "collision", "material"):
        for element in list(root.iter(tag)):
            element.getparent().remove(element)
    locked = set(robot.locked_joints)
    for joint in root.iter("joint"):
        if joint.getparent() is not root:
            continue
        name = joint.get("name")
        if name in locked or name.removesuffix("__locked") in locked:
            _weld(joint)
        for mimic in joint.findall("mimic"):
            joint.remove(mimic)
    return etree.tostring(root, encoding="unicode")


def link_inertias(urdf: str) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """Link name -> (mass [kg], centre of mass [m], inertia tensor at it [kg m^2]), link frame.

    Read from the URDF's ``<inertial>`` (the tensor rotated by the inertial ``rpy``); links
    without one are left out.
    """
    root = etree.fromstring(urdf.encode("utf-8"), _PARSER)
    result = {}
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        origin = inertial.find("origin")
        xyz = _vector(origin, "xyz")
        rotation = Rotation.from_euler("xyz", _vector(origin, "rpy")).as_matrix()
        entries = inertial.find("inertia")
        get = {k: float(entries.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        tensor = np.array(
            [
                [get["ixx"], get["ixy"], get["ixz"]],
                [get["ixy"], get["iyy"], get["iyz"]],
                [get["ixz"], get["iyz"], get["izz"]],
            ]
        )
        mass = float(inertial.find("mass").get("value"))
        result[link.get("name")] = (mass, xyz, rotation @ tensor @ rotation.T)
    return result


def has_point_mass(urdf: str) -> bool:
    """A link moved by a movable joint has a principal inertia below mjMINVAL."""
    root = etree.fromstring(urdf.encode("utf-8"), _PARSER)
    inertias = link_inertias(urdf)
    for joint in root.iter("joint"):
        if joint.getparent() is root and joint.get("type") != "fixed":
            child = joint.find("child").get("link")
            if child in inertias and np.linalg.eigvalsh(inertias[child][2]).min() < MJ_MINVAL:
                return True
    return False


def _vector(element: etree._Element | None, attribute: str) -> np.ndarray:
    text = element.get(attribute, "0 0 0") if element is not None else "0 0 0"
    return np.array([float(x) for x in text.split()])


def _weld(joint: etree._Element) -> None:
    """Make a movable joint fixed at 0 clipped into its limits, folding that into its origin."""
    kind = joint.get("type")
    limit = joint.find("limit")
    lower = float(limit.get("lower", "0")) if limit is not None else 0.0
    upper = float(limit.get("upper", "0")) if limit is not None else 0.0
    position = 0.0 if kind == "continuous" else min(max(0.0, lower), upper)
    origin = joint.find("origin")
    if origin is None:
        origin = etree.SubElement(joint, "origin")
    xyz, rpy = _vector(origin, "xyz"), _vector(origin, "rpy")
    axis_element = joint.find("axis")
    axis = _vector(axis_element, "xyz") if axis_element is not None else np.array([1.0, 0, 0])
    axis = axis / np.linalg.norm(axis)
    rotation = Rotation.from_euler("xyz", rpy)  # URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)
    if kind == "prismatic":
        xyz = xyz + rotation.apply(axis * position)
    else:
        rotation = rotation * Rotation.from_rotvec(axis * position)
    origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
    origin.set("rpy", " ".join(repr(float(x)) for x in rotation.as_euler("xyz")))
    joint.set("type", "fixed")
    for child in list(joint):
        if child.tag in ("axis", "limit", "dynamics", "mimic", "calibration", "safety_controller"):
            joint.remove(child)


def build_twin(robot: Robot, timestep: float = 1e-4) -> MujocoTwin:
    """Compile the MuJoCo model of ``robot`` (see the module docstring for every setting)."""
    urdf = mujoco_urdf(robot)
    spec = mujoco.MjSpec.from_string(urdf)
    compiler = spec.compiler
    compiler.fusestatic = False
    compiler.discardvisual = True
    compiler.balanceinertia = False
    compiler.boundmass = 0.0
    compiler.boundinertia = BOUND_INERTIA if has_point_mass(urdf) else 0.0
    compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    armature = (
        rotor_armature(robot.source.srdf.read_text()) if robot.source.srdf is not None else {}
    )
    for joint in spec.joints:
        joint.damping = np.zeros_like(joint.damping)  # polynomial coefficients in MuJoCo 4
        joint.stiffness = np.zeros_like(joint.stiffness)
        joint.springdamper = np.zeros_like(joint.springdamper)
        joint.frictionloss = 0.0
        joint.armature = armature.get(joint.name, 0.0)
    spec.option.gravity = robot.gravity
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    model = spec.compile()
    data = mujoco.MjData(model)
    qpos, dofs = [], []
    for name in robot.joint_names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise KeyError(f"MuJoCo model has no joint {name!r}")
        qpos.append(model.jnt_qposadr[jid])
        dofs.append(model.jnt_dofadr[jid])
    return MujocoTwin(model, data, np.array(qpos), np.array(dofs), urdf)
