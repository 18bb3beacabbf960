"""The MuJoCo plant: the robot's own file through MuJoCo's parser, its dynamics and its RK4.

MuJoCo shares no rigid-body code with Pinocchio (its own URDF and MJCF parsers, its
composite-rigid-body M(q), recursive Newton-Euler bias, sparse LDL^T forward dynamics, its RK4),
so a law that tracks on it tracks on an engine nobody here wrote. ``[plant] engine = "mujoco"``
builds it as follows; with no effect declared it then agrees with the Pinocchio plant to
round-off (M, bias and ABA to 1e-14, tests/simulation/test_mujoco.py; an open-loop replay to
1e-9 rad over 2 s, tests/simulation/test_mujoco_plant.py):

- the URDF's visuals, collisions and materials are stripped (only inertials matter; MuJoCo's
  compiler would otherwise load every mesh); an MJCF file is read as MuJoCo reads it, meshes
  resolved against its own folder;
- locked joints become fixed joints whose origin absorbs the lock position (0 clipped into the
  joint's limits, as :class:`sfsmc.model.robot.Robot` locks them), ``<mimic>`` tags are dropped;
- compiler: ``fusestatic`` off (MuJoCo's bodies stay the URDF's links one to one),
  ``balanceinertia`` off and ``boundmass`` 0 (both would alter inertias), ``inertiafromgeom``
  off for a URDF, ``boundinertia`` = :data:`BOUND_INERTIA` only where a moving link is a point
  mass (the paper's arm), which MuJoCo would refuse;
- joint armature = rotor mass x gear_ratio^2 from the SRDF's ``<rotor_params>`` (what
  ``pinocchio.loadRotorParameters`` adds), plus ``[plant] armature``;
- joint limits, contacts and every other constraint off (the Pinocchio plant has none), gravity
  the robot's, MuJoCo's RK4 at the plant step dt / substeps (it must divide dt);
- the effects through MuJoCo's own elements: ``frictionloss`` (Coulomb friction, a soft
  constraint: the only constraint left on, with ``solreffriction`` = 2 plant steps, MuJoCo's
  stiffest advised), ``damping`` (F_v + b), ``armature``, a ``general`` actuator with
  ``dyntype = "filter"`` (the first-order lag, its state integrated by the same RK4), and the
  payload as a point mass on a jointless child body of its link;
- the command is applied as joint torques (``qfrc_applied``, or the lag actuators' ``ctrl``),
  held over the sample; the disturbance d(t) is added at every RK4 stage at the stage's time,
  through MuJoCo's control callback (``mjcb_control``, which its RK4 calls at each stage), as
  the Pinocchio plant adds it. Held over a whole plant step instead (its Simpson mean), eq 72's
  100 Hz term moved the default cases' IAE by 1.4 % (UR5, Panda): at 1e-5 rad the IAE *is* that
  term's within-sample residue.

Joints are matched by name *and* order: a MuJoCo model whose moving joints differ from the
robot's, or come in another order, is an error, never silently reordered.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from lxml import etree
from scipy.spatial.transform import Rotation

from ..exceptions import ModelFileError, ScenarioError
from ..model.robot import Robot
from .effects import PlantEffects, payload_frame

#: MuJoCo's mjMINVAL: it refuses a moving body with a principal inertia below this [kg m^2].
MJ_MINVAL = 1e-15

#: ``compiler.boundinertia`` for robots with point masses [kg m^2]. The paper's arm is two
#: point masses (zero inertia about their centres) on moving links, which MuJoCo refuses. The
#: bound raises each principal inertia below it to it, so it moves M(q) by at most 1e-14 per
#: such body: below 1e-14 relative to the paper arm's M (diagonal >= 5 kg m^2 from the rotors).
#: It is set only when a moving link needs it: it also gives every massless frame (UR5's
#: ``tool0``, ``ee_link``, ...) that rotational inertia, which moved M by 6e-14 (UR5) to
#: 4e-13 (UR3) relative, against 3e-15 without it.
BOUND_INERTIA = 1e-14

#: The payload's body in the MuJoCo model (a point mass welded to its link).
PAYLOAD_BODY = "sfsmc_payload"

_PARSER = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True)

#: Held while MuJoCo's process-wide control callback is set for one sample.
_CALLBACK = threading.Lock()


def require_mujoco():
    """The ``mujoco`` module, or one line saying how to install it (an extra, not a runtime
    dependency: nothing but ``engine = "mujoco"`` needs it)."""
    try:
        import mujoco
    except ImportError:
        raise ScenarioError(
            'plant.engine = "mujoco" needs MuJoCo, which is an extra: pip install "sfsmc[mujoco]"'
        ) from None
    return mujoco


# -- the URDF MuJoCo reads ----------------------------------------------------------------------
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
    """The robot's URDF with geometry stripped and its locked joints made fixed."""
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


# -- the model ----------------------------------------------------------------------------------
@dataclass
class MujocoModel:
    """A compiled MuJoCo model of a robot, with the maps between the two.

    Attributes:
        model: MuJoCo's model.
        qpos_index, dof_index: For each robot joint (robot order), its address in ``qpos`` and
            in every dof-indexed array (``qvel``, ``qfrc_*``, rows of M).
        lagged: The robot joints (indices) driven through a first-order actuator;
            actuator_index: their actuators, in the same order; act_index: the actuators'
            addresses in ``act``.
        source: The text MuJoCo compiled (the stripped URDF), or the MJCF file's path.
    """

    model: Any
    qpos_index: np.ndarray
    dof_index: np.ndarray
    lagged: np.ndarray
    actuator_index: np.ndarray
    act_index: np.ndarray
    source: str

    def data(self):
        import mujoco

        return mujoco.MjData(self.model)


def mujoco_spec(robot: Robot):
    """MuJoCo's spec of the robot's file, with the compiler settings of the module docstring."""
    mujoco = require_mujoco()
    if robot.source.mjcf:
        spec = mujoco.MjSpec.from_file(str(robot.source.urdf))
        source = str(robot.source.urdf)
        _weld_mjcf_joints(spec, robot)
    else:
        source = mujoco_urdf(robot)
        spec = mujoco.MjSpec.from_string(source)
        compiler = spec.compiler
        compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        compiler.boundinertia = BOUND_INERTIA if has_point_mass(source) else 0.0
    compiler = spec.compiler
    compiler.fusestatic = False
    compiler.discardvisual = True
    compiler.balanceinertia = False
    compiler.boundmass = 0.0
    return spec, source


def _weld_mjcf_joints(spec, robot: Robot) -> None:
    """Remove the robot's locked joints from an MJCF spec: the body then sits at the joint's
    reference position, which is where the robot locks it when 0 lies in the joint's range."""
    for joint in list(spec.joints):
        if joint.name not in robot.locked_joints:
            continue
        low, high = (float(x) for x in joint.range)
        if joint.limited and not low <= 0.0 <= high:
            raise ModelFileError(
                f"{robot.source.urdf}: locked joint '{joint.name}' has range [{low:g}, {high:g}] "
                "without 0; the MuJoCo plant welds MJCF joints at 0 only (keep it, or lock "
                "another)"
            )
        spec.delete(joint)


def build_mujoco_model(
    robot: Robot,
    effects: PlantEffects | None = None,
    timestep: float = 1e-4,
    mass_factor: float = 1.0,
) -> MujocoModel:
    """Compile the MuJoCo plant of ``robot`` with ``effects`` (module docstring).

    ``mass_factor`` scales every link's mass and inertia (certify's mass draws; the payload is
    not scaled, as on the Pinocchio plant).

    Raises:
        ModelFileError: MuJoCo refuses the file, or its moving joints differ from the robot's in
            name or order.
        ScenarioError: MuJoCo is not installed, or the payload's link is not in the model.
    """
    mujoco = require_mujoco()
    spec, source = mujoco_spec(robot)
    names = robot.joint_names
    n = robot.nv
    zero = np.zeros(n)
    coulomb = zero if effects is None else effects.coulomb
    viscous = zero if effects is None else effects.viscous
    lag = zero if effects is None else effects.lag
    extra = zero if effects is None else effects.settings.per_joint("armature", names)
    rotors = rotor_armature(robot.source.srdf.read_text()) if robot.source.srdf is not None else {}
    index = {name: i for i, name in enumerate(names)}
    mjcf = robot.source.mjcf
    for joint in spec.joints:
        i = index.get(joint.name)
        joint.damping = np.zeros_like(joint.damping)  # polynomial coefficients in MuJoCo 4
        joint.stiffness = np.zeros_like(joint.stiffness)
        joint.springdamper = np.zeros_like(joint.springdamper)
        joint.frictionloss = 0.0
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        base = float(joint.armature) if mjcf else rotors.get(joint.name, 0.0)
        joint.armature = base + (extra[i] if i is not None else 0.0)
        if i is None:
            continue
        damping = np.zeros_like(joint.damping)
        damping[0] = viscous[i]
        joint.damping = damping
        joint.frictionloss = float(coulomb[i])
        joint.solref_friction = [2.0 * timestep, 1.0]
    for actuator in list(spec.actuators):  # the file's own actuators: the plant has none
        spec.delete(actuator)
    lagged = np.flatnonzero(lag > 0)
    for i in lagged:
        actuator = spec.add_actuator()
        actuator.name = f"sfsmc_lag_{names[i]}"
        actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
        actuator.target = names[i]
        actuator.dyntype = mujoco.mjtDyn.mjDYN_FILTER
        dynprm = np.zeros_like(actuator.dynprm)
        dynprm[0] = lag[i]
        actuator.dynprm = dynprm
        actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        gainprm = np.zeros_like(actuator.gainprm)
        gainprm[0] = 1.0
        actuator.gainprm = gainprm
        actuator.biastype = mujoco.mjtBias.mjBIAS_NONE
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE
        gear = np.zeros_like(actuator.gear)
        gear[0] = 1.0
        actuator.gear = gear
    if effects is not None and effects.settings.payload > 0:
        link, _, _ = payload_frame(robot, effects.settings.payload_link)
        body = spec.body(link)
        if body is None:
            raise ScenarioError(f"plant.payload_link = '{link}': MuJoCo's model has no such body")
        payload = body.add_body()
        payload.name = PAYLOAD_BODY
        payload.pos = np.zeros(3)  # the link's frame; the mass at the offset in it
        payload.ipos = np.asarray(effects.settings.payload_offset, dtype=float)
        payload.iquat = np.array([1.0, 0.0, 0.0, 0.0])
        payload.mass = float(effects.settings.payload)
        payload.inertia = np.zeros(3)
        payload.explicitinertial = True
    spec.option.gravity = robot.gravity
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    disabled = mujoco.mjtDisableBit.mjDSBL_CONTACT
    if not np.any(coulomb > 0):  # friction loss is the only constraint the plant keeps
        disabled |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    spec.option.disableflags |= disabled
    try:
        model = spec.compile()
    except ValueError as error:
        where = robot.source.urdf
        first = str(error).strip().splitlines()[0] if str(error).strip() else "refused"
        raise ModelFileError(f"{where}: MuJoCo could not compile the plant: {first}") from None
    if mass_factor != 1.0:
        payload_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PAYLOAD_BODY)
        bodies = [b for b in range(1, model.nbody) if b != payload_id]
        model.body_mass[bodies] *= mass_factor
        model.body_inertia[bodies] *= mass_factor
        mujoco.mj_setConst(model, mujoco.MjData(model))
    qpos, dofs = _joint_maps(mujoco, model, robot)
    actuators = np.array(
        [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"sfsmc_lag_{names[i]}")
            for i in lagged
        ],
        dtype=int,
    )
    acts = np.array([model.actuator_actadr[a] for a in actuators], dtype=int)
    return MujocoModel(model, qpos, dofs, lagged, actuators, acts, source)


def _joint_maps(mujoco, model, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """qpos and dof addresses of the robot's joints; a name or order mismatch is an error."""
    one_dof = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    kinds = [int(model.jnt_type[j]) for j in range(model.njnt)]
    label = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    moving = [name for name, kind in zip(label, kinds, strict=True) if kind in one_dof]
    others = [name for name, kind in zip(label, kinds, strict=True) if kind not in one_dof]
    where = robot.source.urdf
    expected = list(robot.joint_names)
    if others:
        raise ModelFileError(
            f"{where}: MuJoCo's model has a free or ball joint '{others[0]}'; the plant "
            "moves only the robot's 1-DOF joints"
        )
    if set(moving) != set(expected):
        missing = sorted(set(expected) - set(moving)) or sorted(set(moving) - set(expected))
        raise ModelFileError(
            f"{where}: MuJoCo's moving joints {moving} differ from the robot's {expected} "
            f"(joint '{missing[0]}'); the two models must have the same joints"
        )
    if moving != expected:
        raise ModelFileError(
            f"{where}: MuJoCo orders the joints {moving}, the robot {expected}: a joint-order "
            "mismatch between the two models is refused, not silently reordered"
        )
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in expected]
    return np.array([model.jnt_qposadr[j] for j in jids]), np.array(
        [model.jnt_dofadr[j] for j in jids]
    )


# -- the step -----------------------------------------------------------------------------------
class MujocoIntegrator:
    """The MuJoCo plant from one sample to the next, for one run (states (n,)) or B runs
    ((B, n), one ``MjData`` each): ``substeps`` MuJoCo RK4 steps of dt / substeps under the held
    command, the disturbance held per step at its midpoint value.

    The loop's state arrays are loaded into MuJoCo at every sample and read back after it, so a
    batch may park a diverged run on the reference as with the other plants.
    """

    def __init__(
        self,
        robot: Robot,
        effects: PlantEffects | None,
        grid,
        runs: int = 1,
        mass_factor: float = 1.0,
    ) -> None:
        import mujoco

        self._step = mujoco.mj_step
        self.grid = grid
        self.built = build_mujoco_model(robot, effects, grid.h, mass_factor)
        self.model = self.built.model
        self.datas = [self.built.data() for _ in range(runs)]
        shape = (robot.nv,) if runs == 1 else (runs, robot.nv)
        self.q, self.v = np.zeros(shape), np.zeros(shape)
        free = np.ones(robot.nv, dtype=bool)
        free[self.built.lagged] = False
        self._free, self._held, self._half = free, np.zeros(robot.nv), grid.h / 2

    def _stage(self, model, data) -> None:
        """MuJoCo's control callback, called at every RK4 stage: the held command plus d at
        the stage's time (the grid holds d at every half plant step)."""
        row = round(data.time / self._half)
        data.qfrc_applied[self.built.dof_index] = self._held + self.grid.d[row]

    def advance(self, k: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        """Integrate from sample k to k + 1, overwriting ``q`` and ``v``."""
        import mujoco

        q2, v2 = q.reshape(len(self.datas), -1), v.reshape(len(self.datas), -1)
        command = np.broadcast_to(tau, q2.shape) if tau.ndim == 1 else tau.reshape(q2.shape)
        start = k * self.grid.dt
        # the callback is process-wide: one sample at a time holds it (threads take turns)
        with _CALLBACK:
            self._advance(mujoco, k, start, q2, v2, command)

    def _advance(self, mujoco, k, start, q2, v2, command) -> None:
        built, model, step = self.built, self.model, self._step
        qpos, dofs, lagged = built.qpos_index, built.dof_index, built.lagged
        mujoco.set_mjcb_control(self._stage)
        try:
            for b, data in enumerate(self.datas):
                data.qpos[qpos] = q2[b]
                data.qvel[dofs] = v2[b]
                data.time = start
                if len(lagged):
                    data.ctrl[built.actuator_index] = command[b, lagged]
                    if k == 0:  # the actuator starts at the first command
                        data.act[built.act_index] = command[b, lagged]
                self._held = np.where(self._free, command[b], 0.0)
                for _ in range(self.grid.substeps):
                    step(model, data)
                q2[b] = data.qpos[qpos]
                v2[b] = data.qvel[dofs]
        finally:
            mujoco.set_mjcb_control(None)
