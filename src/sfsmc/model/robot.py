"""A robot as sfsmc sees it: a true and a nominal Pinocchio model in joint coordinates.

:class:`Robot` keeps the true plant (what the simulator integrates) and the nominal model (what
a controller may know) apart, and converts at its edge between the user's coordinates, joint
positions of length ``nv``, and Pinocchio's configuration vector of length ``nq`` (a continuous
joint is stored by Pinocchio as ``(cos, sin)``). All rigid-body work is Pinocchio's: M(q) by
CRBA, C(q, v) by ``computeCoriolisMatrix``, g(q) and C(q, v) v + g(q) by RNEA, forward dynamics
by ABA.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import tempfile
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from ..exceptions import ModelFileError, ScenarioError, SfsmcWarning
from .sources import RobotSource, resolve_robot
from .uncertainty import Uncertainty, scale_link_inertias
from .urdf_checks import CheckedUrdf, check_srdf, read_mjcf, read_urdf

#: Gravity when neither the scenario nor the robot folder sets one [m/s^2].
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)

#: A prismatic joint's travel above this is no physical range (a URDF's "unlimited" 1e308) [m].
MAX_PRISMATIC_TRAVEL = 1e3

#: Joints locked unless ``keep`` names them: grippers and fingers are not arm joints.
DEFAULT_LOCK_PATTERN = re.compile(r"finger|gripper", re.IGNORECASE)


@dataclass(frozen=True)
class JointInfo:
    """One controlled joint, in the user's coordinates.

    Attributes:
        name: URDF joint name.
        kind: ``revolute``, ``continuous`` or ``prismatic``.
        lower, upper: Position limits [rad or m]; a continuous joint spans one turn.
        effort: Effort limit [N m or N]; ``inf`` when the URDF gives 0 ("no limit given").
        velocity: Velocity limit [rad/s or m/s]; ``inf`` when the URDF gives 0.
        attached_to_base: The joint's parent is the fixed base, so it cannot change M(q).
    """

    name: str
    kind: str
    lower: float
    upper: float
    effort: float
    velocity: float
    attached_to_base: bool


@dataclass(frozen=True)
class JointUnits:
    """The units of each joint's position, velocity and effort: a revolute or continuous joint's
    rad, rad/s, N m; a prismatic joint's m, m/s, N."""

    prismatic: tuple[bool, ...]

    @property
    def mixed(self) -> bool:
        return any(self.prismatic) and not all(self.prismatic)

    def position(self, j: int | None = None) -> str:
        return self._pick(j, "rad", "m", "rad or m")

    def velocity(self, j: int | None = None) -> str:
        return self._pick(j, "rad/s", "m/s", "rad/s or m/s")

    def effort(self, j: int | None = None) -> str:
        return self._pick(j, "N m", "N", "N m or N")

    def _pick(self, j: int | None, rotary: str, linear: str, both: str) -> str:
        if j is not None:
            return linear if self.prismatic[j] else rotary
        if not any(self.prismatic):
            return rotary
        return linear if all(self.prismatic) else both

    def vector(self, values, kind: str = "position", fmt: str = ".3g") -> str:
        """``[v1, v2, ...] unit``, or each value with its own unit when the kinds are mixed."""
        pick = getattr(self, kind)
        if self.mixed:
            return "[" + ", ".join(f"{x:{fmt}} {pick(j)}" for j, x in enumerate(values)) + "]"
        return "[" + ", ".join(format(x, fmt) for x in values) + "] " + pick()


class Robot:
    """True and nominal Pinocchio models of a fixed-base robot, in joint coordinates.

    Build one with :func:`load_robot`. Every method takes joint positions ``q`` of length
    :attr:`nv` and velocities ``v`` of length :attr:`nv`; ``nominal=True`` evaluates the
    controller's nominal model instead of the true plant.
    """

    def __init__(
        self,
        source: RobotSource,
        model: pin.Model,
        nominal_model: pin.Model,
        joints: Sequence[JointInfo],
        locked: Sequence[str],
        uncertainty: Uncertainty,
        urdf_xml: str = "",
    ) -> None:
        self.source = source
        self.urdf_xml = urdf_xml  # the checked URDF text the true model was built from
        self.name = source.name
        self.model = model
        self.data = model.createData()
        self.nominal_model = nominal_model
        self.nominal_data = nominal_model.createData()
        self.joints = tuple(joints)
        self.locked_joints = tuple(n.removesuffix("__locked") for n in locked)
        self._locked_internal = tuple(locked)
        self.uncertainty = uncertainty
        self.nv = model.nv
        self.nq = model.nq
        self.lower = np.array([j.lower for j in self.joints])
        self.upper = np.array([j.upper for j in self.joints])
        self.effort_limit = np.array([j.effort for j in self.joints])
        self.velocity_limit = np.array([j.velocity for j in self.joints])
        kinds = np.array([j.kind for j in self.joints])
        self.prismatic, self.continuous = kinds == "prismatic", kinds == "continuous"
        # what the delta-ball, the tolerance and the error of a joint scale by: 1 for a
        # revolute joint, a prismatic joint's stroke over one turn [m per rad], at most 1 m
        stroke = np.where(self.prismatic, self.upper - self.lower, 2 * np.pi)
        self.joint_scale = np.where(self.prismatic, np.minimum(stroke / (2 * np.pi), 1.0), 1.0)
        self._build_coordinate_maps()

    # -- coordinates -------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def units(self) -> JointUnits:
        """Per joint: the position, velocity and effort units (rad, rad/s, N m or m, m/s, N)."""
        return JointUnits(tuple(bool(x) for x in self.prismatic))

    @property
    def gravity(self) -> np.ndarray:
        """Gravity acceleration in the world frame [m/s^2]."""
        return np.array(self.model.gravity.linear)

    def _build_coordinate_maps(self) -> None:
        plain_q, plain_v, cos_q, sin_q, unbounded_v = [], [], [], [], []
        for jid in range(1, self.model.njoints):
            joint = self.model.joints[jid]
            if joint.nq == joint.nv:
                plain_q.extend(range(joint.idx_q, joint.idx_q + joint.nq))
                plain_v.extend(range(joint.idx_v, joint.idx_v + joint.nv))
            else:  # unbounded revolute: q = (cos theta, sin theta), v = theta_dot
                cos_q.append(joint.idx_q)
                sin_q.append(joint.idx_q + 1)
                unbounded_v.append(joint.idx_v)
        self._plain_q, self._plain_v = np.array(plain_q, int), np.array(plain_v, int)
        self._cos_q, self._sin_q = np.array(cos_q, int), np.array(sin_q, int)
        self._unbounded_v = np.array(unbounded_v, int)
        self.has_continuous_joints = bool(cos_q)

    def configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration (length nq) of joint positions ``q`` (length nv)."""
        q = np.asarray(q, dtype=float)
        if not self.has_continuous_joints:
            return q
        config = np.empty((*q.shape[:-1], self.nq))
        config[..., self._plain_q] = q[..., self._plain_v]
        angles = q[..., self._unbounded_v]
        config[..., self._cos_q] = np.cos(angles)
        config[..., self._sin_q] = np.sin(angles)
        return config

    def joint_positions(self, config: np.ndarray) -> np.ndarray:
        """Joint positions (length nv) of a Pinocchio configuration (length nq)."""
        config = np.asarray(config, dtype=float)
        if not self.has_continuous_joints:
            return config
        q = np.empty((*config.shape[:-1], self.nv))
        q[..., self._plain_v] = config[..., self._plain_q]
        q[..., self._unbounded_v] = np.arctan2(config[..., self._sin_q], config[..., self._cos_q])
        return q

    def neutral(self) -> np.ndarray:
        """The neutral pose (all zeros), clipped into the joint limits."""
        return np.clip(np.zeros(self.nv), self.lower, self.upper)

    # -- dynamics ----------------------------------------------------------------------------
    def _pick(self, nominal: bool) -> tuple[pin.Model, pin.Data]:
        return (self.nominal_model, self.nominal_data) if nominal else (self.model, self.data)

    def _vector(self, name: str, value: np.ndarray, unit: str) -> np.ndarray:
        """``value`` as nv finite numbers, or a one-line error naming it (not Pinocchio's)."""
        try:
            vector = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(f"{self.name}: {name} must be {self.nv} numbers [{unit}]") from None
        if vector.shape != (self.nv,):
            raise ScenarioError(
                f"{self.name}: {name} has shape {vector.shape}, the robot has nv = {self.nv} "
                f"joints ({', '.join(self.joint_names)})"
            )
        if not np.all(np.isfinite(vector)):
            raise ScenarioError(f"{self.name}: {name} = {vector.tolist()} must be finite [{unit}]")
        return vector

    def mass_matrix(self, q: np.ndarray, nominal: bool = False) -> np.ndarray:
        """Inertia matrix M(q) [kg m^2] by CRBA (eq 1), symmetric, a copy."""
        model, data = self._pick(nominal)
        upper = pin.crba(model, data, self.configuration(self._vector("q", q, "rad")))
        return np.triu(upper) + np.triu(upper, 1).T

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray, nominal: bool = False) -> np.ndarray:
        """Coriolis matrix C(q, v) with M_dot - 2C skew-symmetric (readings item 8), a copy."""
        model, data = self._pick(nominal)
        q, v = self._vector("q", q, "rad"), self._vector("v", v, "rad/s")
        return pin.computeCoriolisMatrix(model, data, self.configuration(q), v).copy()

    def gravity_torque(self, q: np.ndarray, nominal: bool = False) -> np.ndarray:
        """Gravity torque g(q) [N m] by RNEA."""
        model, data = self._pick(nominal)
        config = self.configuration(self._vector("q", q, "rad"))
        return pin.computeGeneralizedGravity(model, data, config).copy()

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray, nominal: bool = False) -> np.ndarray:
        """C(q, v) v + g(q) [N m] by one RNEA call."""
        model, data = self._pick(nominal)
        q, v = self._vector("q", q, "rad"), self._vector("v", v, "rad/s")
        return pin.nonLinearEffects(model, data, self.configuration(q), v).copy()

    def inverse_dynamics(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, nominal: bool = False
    ) -> np.ndarray:
        """Torque M(q) a + C(q, v) v + g(q) [N m] by RNEA."""
        model, data = self._pick(nominal)
        q, v = self._vector("q", q, "rad"), self._vector("v", v, "rad/s")
        a = self._vector("a", a, "rad/s^2")
        return pin.rnea(model, data, self.configuration(q), v, a).copy()

    def forward_dynamics(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, nominal: bool = False
    ) -> np.ndarray:
        """Joint acceleration M^-1 (tau - C v - g) [rad/s^2] by ABA."""
        model, data = self._pick(nominal)
        q, v = self._vector("q", q, "rad"), self._vector("v", v, "rad/s")
        tau = self._vector("tau", tau, "N m")
        return pin.aba(model, data, self.configuration(q), v, tau).copy()

    def visual_model(self) -> tuple[pin.Model, pin.GeometryModel]:
        """The true kinematic model with its URDF visual geometry, joints locked as here.

        Mesh ``package://`` paths resolve against :attr:`RobotSource.package_dirs`. The
        returned model has the same joints, in the same order, as :attr:`model`.

        Raises:
            ModelFileError: A visual mesh that cannot be found or read (named).
        """
        if self.source.mjcf:
            full = pin.buildModelFromMJCF(str(self.source.urdf))
            with _captured_stderr():
                geometry = pin.buildGeomFromMJCF(
                    full, str(self.source.urdf), pin.GeometryType.VISUAL
                )
        else:
            full = pin.buildModelFromXML(self.urdf_xml)
            dirs = [str(p) for p in self.source.package_dirs]
            with _captured_stderr():
                try:
                    geometry = pin.buildGeomFromUrdfString(
                        full, self.urdf_xml, pin.GeometryType.VISUAL, package_dirs=dirs
                    )
                except (RuntimeError, ValueError) as error:  # a mesh that cannot be found or read
                    reason = " ".join(str(error).split()).rstrip(".")
                    raise ModelFileError(
                        f"{self.source.urdf}: {reason}: drawing the robot needs every visual mesh "
                        f"(looked up in {', '.join(dirs) or 'no package folder'})"
                    ) from None
        if not self._locked_internal:
            return full, geometry
        reference = _lock_reference(full)
        ids = [full.getJointId(n) for n in self._locked_internal]
        model, geometry = pin.buildReducedModel(full, geometry, ids, reference)
        return model, geometry

    def file_digests(self) -> dict[str, str | None]:
        """sha256 of every file this robot was built from: the URDF, the SRDF, a nominal URDF
        (``[uncertainty] nominal_urdf``); None for a file it has not.

        A run and a campaign record them, so that a robot file edited afterwards is noticed
        (``sfsmc view`` of the run, ``certify --resume``) instead of silently mixed in.
        """
        nominal = self.uncertainty.nominal_urdf
        return {
            "urdf": file_digest(self.source.urdf),
            "srdf": file_digest(self.source.srdf) if self.source.srdf else None,
            "nominal_urdf": file_digest(nominal) if nominal is not None else None,
        }

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nv={self.nv}, joints={list(self.joint_names)})"


def file_digest(path: str | Path) -> str:
    """sha256 of a file's bytes (hex), or ``"missing"`` when it cannot be read."""
    import hashlib

    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "missing"


# -- loading -----------------------------------------------------------------------------------
def load_robot(
    robot: str | Path | RobotSource,
    *,
    srdf: str | Path | None = None,
    gravity: Sequence[float] | None = None,
    lock: Iterable[str] | None = None,
    keep: Iterable[str] = (),
    uncertainty: Uncertainty | None = None,
) -> Robot:
    """Load a robot's true and nominal models.

    Args:
        robot: A URDF path, a robot folder, a name under ``robots/`` or an example-robot-data
            name (see :func:`sfsmc.model.sources.resolve_robot`), or a resolved
            :class:`RobotSource`.
        srdf: SRDF whose ``<rotor_params>`` fill ``model.armature`` (default: found beside).
        gravity: Gravity vector [m/s^2]; default the robot folder's, else (0, 0, -9.81).
        lock: Joints to lock at their neutral position; default every joint whose name contains
            "finger" or "gripper".
        keep: Joints not to lock even if ``lock`` (or the default) names them.
        uncertainty: How the nominal model is made; default the robot folder's, else the
            paper's 0.8 x every link's mass and inertia.

    Raises:
        RobotNotFoundError, MissingFileError, ModelFileError, ScenarioError: Bad input, with a
            one-line message naming the file, joint or parameter.
    """
    source = robot if isinstance(robot, RobotSource) else resolve_robot(robot, srdf)
    if source.mjcf:
        return _load_mjcf_robot(source, gravity, lock, keep, uncertainty)
    checked = read_urdf(source.urdf)
    srdf_text = check_srdf(source.srdf) if source.srdf is not None else None
    gravity_vector = _gravity(gravity, source)
    if uncertainty is None:
        spec = source.defaults.get("uncertainty")
        uncertainty = (
            Uncertainty.from_mapping(spec, source.urdf.parent, source=f"{source.name} defaults")
            if spec is not None
            else Uncertainty()
        )

    full = _build_model(checked.xml, source.urdf, source.srdf, srdf_text)
    movable = [full.names[j] for j in range(1, full.njoints)]
    locked = _joints_to_lock(movable, lock, keep, source.urdf)
    locked = _lock_empty_ranges(checked, source, movable, locked, keep)
    _check_mimics(checked, movable, locked, lock, keep, source.urdf)
    if len(locked) == len(movable):
        raise ModelFileError(f"{source.urdf}: every joint is locked; nothing left to control")
    checked, locked = _rename_clashing_locked_joints(checked, locked)
    if locked != [n for n in movable if n in locked]:  # renamed: rebuild from the new text
        full = _build_model(checked.xml, source.urdf, source.srdf, srdf_text)
    model, joints = _reduce(full, locked, checked, source.urdf)
    model.gravity.linear = gravity_vector

    nominal_model = _nominal_model(checked, source, srdf_text, uncertainty, locked, model)
    nominal_model.gravity.linear = gravity_vector
    return Robot(source, model, nominal_model, joints, locked, uncertainty, checked.xml)


def _load_mjcf_robot(
    source: RobotSource,
    gravity: Sequence[float] | None,
    lock: Iterable[str] | None,
    keep: Iterable[str],
    uncertainty: Uncertainty | None,
) -> Robot:
    """:func:`load_robot` for a MuJoCo XML file: checked as a URDF is
    (:func:`sfsmc.model.urdf_checks.read_mjcf`), built by Pinocchio's MJCF parser (rotor
    inertias: the joints' ``armature``; effort limits: ``actuatorfrcrange``), locked joints
    welded at 0 clipped into their range, the nominal model the true one's link masses and
    inertias scaled by one factor (a per-link table needs a URDF), or a second MJCF file."""
    checked = read_mjcf(source.urdf)
    gravity_vector = _gravity(gravity, source)
    if uncertainty is None:
        spec = source.defaults.get("uncertainty")
        uncertainty = (
            Uncertainty.from_mapping(spec, source.urdf.parent, source=f"{source.name} defaults")
            if spec is not None
            else Uncertainty()
        )
    if isinstance(uncertainty.mass_scale, Mapping) and uncertainty.nominal_urdf is None:
        raise ScenarioError(
            f"{source.urdf}: uncertainty.mass_scale per link needs a URDF; an MJCF robot takes "
            "one factor for every link, or nominal_urdf = another MJCF file"
        )
    full = _build_mjcf_model(source.urdf)
    movable = [full.names[j] for j in range(1, full.njoints)]
    locked = _joints_to_lock(movable, lock, keep, source.urdf)
    if len(locked) == len(movable):
        raise ModelFileError(f"{source.urdf}: every joint is locked; nothing left to control")
    model, joints = _reduce(full, locked, checked, source.urdf)
    model.gravity.linear = gravity_vector
    if uncertainty.nominal_urdf is not None:
        read_mjcf(uncertainty.nominal_urdf)
        nominal_full = _build_mjcf_model(Path(uncertainty.nominal_urdf))
        if list(nominal_full.names) != list(full.names):
            raise ModelFileError(
                f"{uncertainty.nominal_urdf}: the nominal model's joints "
                f"{list(nominal_full.names)[1:]} differ from the true model's {movable}"
            )
        nominal_model = _locked_model(nominal_full, locked)
    else:
        nominal_model = _locked_model(full, locked)
        factor = float(uncertainty.mass_scale)
        for i in range(1, nominal_model.njoints):
            body = nominal_model.inertias[i]
            nominal_model.inertias[i] = pin.Inertia(
                body.mass * factor, body.lever.copy(), body.inertia * factor
            )
    nominal_model.lowerPositionLimit = model.lowerPositionLimit.copy()
    nominal_model.upperPositionLimit = model.upperPositionLimit.copy()
    nominal_model.gravity.linear = gravity_vector
    return Robot(source, model, nominal_model, joints, locked, uncertainty, checked.xml)


def _build_mjcf_model(path: Path) -> pin.Model:
    """Pinocchio's model of an MJCF file; its refusal as one line naming the file."""
    with _captured_stderr() as stderr:
        try:
            model = pin.buildModelFromMJCF(str(path))
        except (RuntimeError, ValueError) as error:
            model, failure = None, str(error)
    if model is None:
        lines = [line.strip() for line in failure.splitlines() if line.strip()]
        reason = lines[-1].removeprefix("message:").strip() if lines else "refused"
        if not reason and stderr and stderr[0].strip():
            reason = stderr[0].strip().splitlines()[-1]
        raise ModelFileError(f"{path}: Pinocchio could not build a model from the MJCF: {reason}")
    return model


def _gravity(gravity: Sequence[float] | None, source: RobotSource) -> np.ndarray:
    where = "gravity"
    if gravity is None:
        gravity = source.defaults.get("gravity", DEFAULT_GRAVITY)
        where = f"{source.name} robot.toml gravity" if "gravity" in source.defaults else where
    try:
        vector = np.array(gravity, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{where} = {gravity!r} must be three numbers [m/s^2]") from None
    if vector.shape != (3,) or not np.all(np.isfinite(vector)):
        raise ScenarioError(f"{where} = {gravity!r} must be three finite numbers [m/s^2]")
    return vector


@contextlib.contextmanager
def _captured_stderr():
    """Collect what C++ code writes to file descriptor 2 (Pinocchio's URDF diagnostics)."""
    captured: list[str] = []
    with tempfile.TemporaryFile(mode="w+b") as sink:
        saved = os.dup(2)
        try:
            os.dup2(sink.fileno(), 2)
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            captured.append(sink.read().decode("utf-8", "replace"))


def _build_model(xml: str, urdf: Path, srdf: Path | None, srdf_text: str | None) -> pin.Model:
    with _captured_stderr() as stderr:
        try:
            model = pin.buildModelFromXML(xml)
        except (RuntimeError, ValueError) as error:
            model, failure = None, str(error)
    if model is None:
        reason = stderr[0].strip().splitlines()[-1] if stderr and stderr[0].strip() else failure
        raise ModelFileError(f"{urdf}: Pinocchio could not build a model: {reason}")
    if srdf is not None and srdf_text is not None and "<rotor_params" in srdf_text:
        names = set(model.names)
        parser = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True)
        for joint in etree.fromstring(srdf_text.encode(), parser).iter("joint"):
            parent = joint.getparent()
            if (
                parent is not None
                and parent.tag == "rotor_params"
                and (joint.get("name") not in names)
            ):
                raise ModelFileError(
                    f"{srdf}: rotor_params names joint '{joint.get('name')}', which {urdf.name} "
                    "does not have"
                )
        # loadRotorParameters *adds* to the armature: call it once, on a fresh model.
        with _captured_stderr():
            pin.loadRotorParameters(model, str(srdf), False)
    return model


def _joints_to_lock(
    movable: list[str], lock: Iterable[str] | None, keep: Iterable[str], urdf: Path
) -> list[str]:
    keep = list(keep)
    for name in [*(lock or []), *keep]:
        if name not in movable:
            raise ScenarioError(
                f"{urdf.name}: no movable joint '{name}' to lock or keep "
                f"(joints: {', '.join(movable)})"
            )
    chosen = (
        list(lock) if lock is not None else [n for n in movable if DEFAULT_LOCK_PATTERN.search(n)]
    )
    return [n for n in movable if n in chosen and n not in keep]


#: How a robot folder's ``robot.toml`` (or sfsmc's list of known robots) reads revolute limits
#: written as lower == upper: ``lock`` (the default: a joint that cannot move is part of the
#: structure) or ``full_turn`` (its exporter wrote [0, 0] for "no limit given").
EMPTY_RANGE_READINGS = ("lock", "full_turn")


def _lock_empty_ranges(
    checked: CheckedUrdf,
    source: RobotSource,
    movable: list[str],
    locked: list[str],
    keep: Iterable[str],
) -> list[str]:
    """``locked`` with every revolute joint whose limits are lower == upper, said in one line.

    Such a joint cannot move, so it is welded where its limits hold it. A robot whose folder
    sets ``empty_range = "full_turn"`` (example-robot-data's double pendulum) keeps them as
    full turns instead (:func:`_reduce` says so). A joint kept explicitly is refused: it has no
    range to control.
    """
    reading = source.defaults.get("empty_range", "lock")
    if reading not in EMPTY_RANGE_READINGS:
        raise ScenarioError(
            f"{source.name}: empty_range = {reading!r} must be one of "
            f"{', '.join(EMPTY_RANGE_READINGS)}"
        )
    empty = [n for n in checked.empty_range_joints if n in movable and n not in locked]
    if not empty or reading == "full_turn":
        return locked
    kept = [n for n in empty if n in set(keep)]
    if kept:
        raise ModelFileError(
            f"{source.urdf}: joint '{kept[0]}' is kept but its limits are lower = upper: it "
            "cannot move (give its range, or make it continuous)"
        )
    names = ", ".join(f"'{n}'" for n in empty)
    warnings.warn(
        f"{source.urdf.name}: revolute joint{'s' if len(empty) > 1 else ''} {names} "
        f"{'have' if len(empty) > 1 else 'has'} limits lower = upper, so cannot move: locked "
        "there (give a range, or make it continuous, to control it)",
        SfsmcWarning,
        stacklevel=3,
    )
    return [n for n in movable if n in locked or n in empty]


def _check_mimics(
    checked: CheckedUrdf,
    movable: list[str],
    locked: list[str],
    lock: Iterable[str] | None,
    keep: Iterable[str],
    urdf: Path,
) -> None:
    """Never drive a ``<mimic>`` joint as an independent joint unless the user asks.

    sfsmc drives every kept joint independently; Pinocchio's model of a mimic joint (one that
    follows another) is not one the law or the compiled step handle. So a mimic joint that only
    the default locking rule would leave driven is refused: lock it (with the joint it follows),
    or keep it explicitly (``--keep``, or a ``--lock`` list that leaves it out) to drive it on
    its own, which is then said in one line, as is a mimic joint welded while its leader moves.
    """
    chosen = set(keep) | (set(movable) - set(lock) if lock is not None else set())
    for follower, leader in checked.mimics.items():
        if follower not in movable:
            continue
        if follower not in locked and follower not in chosen:
            raise ModelFileError(
                f"{urdf}: joint '{follower}' mimics '{leader}' (<mimic>) and would be driven as "
                f"an independent joint; lock it with its leader (--lock {follower} --lock "
                f"{leader}), or --keep {follower} to drive it on its own"
            )
        if follower not in locked:
            what = f"'{follower}' mimics '{leader}' but is kept: driven on its own"
        elif leader in movable and leader not in locked:
            what = f"'{follower}' mimics '{leader}' but is locked while '{leader}' moves"
        else:
            continue
        warnings.warn(
            f"{urdf.name}: {what}; the <mimic> coupling is not modelled",
            SfsmcWarning,
            stacklevel=4,
        )


def _rename_clashing_locked_joints(
    checked: CheckedUrdf, locked: list[str]
) -> tuple[CheckedUrdf, list[str]]:
    """Rename locked joints that share a link's name (SO-100's "gripper").

    Pinocchio's buildReducedModel looks frames up by name and refuses a joint frame and a body
    frame of the same name; a locked joint's name is never shown to the user, so rename it.
    """
    parser = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True)
    root = etree.fromstring(checked.xml.encode("utf-8"), parser)
    link_names = {link.get("name") for link in root.iter("link")}
    clashes = [n for n in locked if n in link_names]
    if not clashes:
        return checked, locked
    renamed = {n: f"{n}__locked" for n in clashes}
    for joint in root.iter("joint"):
        if joint.get("name") in renamed:
            joint.set("name", renamed[joint.get("name")])
        mimic = joint.find("mimic")
        if mimic is not None and mimic.get("joint") in renamed:
            mimic.set("joint", renamed[mimic.get("joint")])
    xml = etree.tostring(root, encoding="unicode")
    types = {renamed.get(k, k): v for k, v in checked.joint_types.items()}
    return (
        CheckedUrdf(checked.path, xml, types, checked.empty_range_joints, checked.mimics),
        [renamed.get(n, n) for n in locked],
    )


def _locked_model(full: pin.Model, locked: list[str]) -> pin.Model:
    """The model with ``locked`` joints welded at their neutral position clipped into limits."""
    if not locked:
        return full.copy()
    reference = _lock_reference(full)
    return pin.buildReducedModel(full, [full.getJointId(n) for n in locked], reference)


def _lock_reference(full: pin.Model) -> np.ndarray:
    """Where locked joints are welded: the neutral configuration clipped into the limits."""
    reference = pin.neutral(full)
    for joint in full.joints[1:]:
        if joint.nq == joint.nv:
            span = slice(joint.idx_q, joint.idx_q + joint.nq)
            reference[span] = np.clip(
                reference[span], full.lowerPositionLimit[span], full.upperPositionLimit[span]
            )
    return reference


def _reduce(
    full: pin.Model, locked: list[str], checked: CheckedUrdf, urdf: Path
) -> tuple[pin.Model, list[JointInfo]]:
    """Lock joints at their neutral position clipped into limits; describe the kept joints."""
    model = _locked_model(full, locked)
    joints = []
    for jid in range(1, model.njoints):
        joint, name = model.joints[jid], model.names[jid]
        kind = checked.joint_types.get(name)
        if joint.nv != 1 or kind is None:
            raise ModelFileError(
                f"{urdf}: joint '{name}' ({joint.shortname()}) is not a 1-DOF revolute, "
                "continuous or prismatic joint"
            )
        if joint.nq == 2:
            kind, lower, upper = "continuous", -math.pi, math.pi
        elif name in checked.empty_range_joints:  # robot.toml: empty_range = "full_turn"
            warnings.warn(
                f"{urdf.name}: revolute joint '{name}' has limits [0, 0] (no range given); "
                "treated as a full turn [-pi, pi]",
                SfsmcWarning,
                stacklevel=4,
            )
            lower, upper = -math.pi, math.pi
            model.lowerPositionLimit[joint.idx_q] = lower
            model.upperPositionLimit[joint.idx_q] = upper
        else:
            lower = float(model.lowerPositionLimit[joint.idx_q])
            upper = float(model.upperPositionLimit[joint.idx_q])
            if kind == "prismatic" and not upper - lower <= MAX_PRISMATIC_TRAVEL:
                raise ModelFileError(
                    f"{urdf}: prismatic joint '{name}' has limits [{lower:g}, {upper:g}] m, "
                    f"no physical travel (at most {MAX_PRISMATIC_TRAVEL:g} m): its M(q) cannot "
                    "be sampled; give its real travel, or lock it"
                )
        effort = float(model.effortLimit[joint.idx_v])
        velocity = float(model.velocityLimit[joint.idx_v])
        joints.append(
            JointInfo(
                name=name,
                kind=kind,
                lower=lower,
                upper=upper,
                effort=effort if effort > 0 else math.inf,
                velocity=velocity if velocity > 0 else math.inf,
                attached_to_base=model.parents[jid] == 0,
            )
        )
    unlimited = [j.name for j in joints if not math.isfinite(j.effort)]
    if unlimited:  # said, not silently taken: a joint with 0 N m could not move at all
        names = ", ".join(f"'{n}'" for n in unlimited)
        warnings.warn(
            f"{urdf.name}: joint{'s' if len(unlimited) > 1 else ''} {names} give"
            f"{'' if len(unlimited) > 1 else 's'} effort = 0: read as no effort limit given, "
            "so the command there is never clipped (write the real limit to have it clipped)",
            SfsmcWarning,
            stacklevel=4,
        )
    return model, joints


def _nominal_model(
    checked: CheckedUrdf,
    source: RobotSource,
    srdf_text: str | None,
    uncertainty: Uncertainty,
    locked: list[str],
    true_model: pin.Model,
) -> pin.Model:
    if uncertainty.nominal_urdf is not None:
        xml, urdf = read_urdf(uncertainty.nominal_urdf).xml, uncertainty.nominal_urdf
    else:
        xml, urdf = scale_link_inertias(checked.xml, uncertainty.mass_scale), source.urdf
    if uncertainty.nominal_urdf is not None:
        original = [n.removesuffix("__locked") for n in locked]
        xml = _rename_clashing_locked_joints(CheckedUrdf(urdf, xml, {}, ()), original)[0].xml
    full = _build_model(xml, urdf, source.srdf, srdf_text)
    missing = [n for n in locked if n not in full.names]
    if missing:
        raise ModelFileError(f"{urdf}: the nominal model has no joint '{missing[0]}' to lock")
    model = _locked_model(full, locked)
    if list(model.names) != list(true_model.names):
        raise ModelFileError(
            f"{urdf}: the nominal model's joints {list(model.names)[1:]} differ from the true "
            f"model's {list(true_model.names)[1:]}"
        )
    model.lowerPositionLimit = true_model.lowerPositionLimit.copy()
    model.upperPositionLimit = true_model.upperPositionLimit.copy()
    return model
