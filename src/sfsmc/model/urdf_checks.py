"""Read a URDF safely and check it describes a fixed-base arm sfsmc can control.

Pinocchio accepts several broken models without a word (a link with two parents, NaN or
negative masses, floating joints) and reports a malformed file only as "does not contain a
valid URDF model". So every URDF passes through here first: the XML is parsed with entity
expansion, DTD loading and network access all off (a DOCTYPE that declares entities is refused
outright), then its structure is read from lxml's tree and checked rule by rule (yourdfpy, used
before, imports trimesh and networkx: about a second for what a walk over the tree does). Each
failure is a :class:`~sfsmc.exceptions.ModelFileError` whose one-line message names the file and
the joint, link or rule at fault.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

from ..exceptions import MissingFileError, ModelFileError

#: Joint types whose motion sfsmc controls (a "continuous" joint is a revolute joint without
#: limits; fixed joints are welded by Pinocchio).
CONTROLLED_TYPES = ("revolute", "continuous", "prismatic")

_MAX_URDF_BYTES = 50 * 1024 * 1024

# Refused before the parser sees them, so no entity is ever expanded (no entity bomb, no file
# read through an external entity).
_ENTITY_DECLARATION = re.compile(r"<!ENTITY", re.IGNORECASE)
_EXTERNAL_DTD = re.compile(r"<!DOCTYPE[^\[>]*\b(SYSTEM|PUBLIC)\b", re.IGNORECASE)


@dataclass(frozen=True)
class CheckedUrdf:
    """The text of a URDF that passed every check, and what the checks learned.

    Attributes:
        path: The file.
        xml: Its text, safe to hand to Pinocchio.
        joint_types: Movable joint name -> URDF type, in file order.
        empty_range_joints: Revolute joints written with ``lower == upper``: they cannot move,
            so :func:`sfsmc.model.robot.load_robot` locks them (or, for a robot whose folder
            says its exporter meant "no limit given", treats them as a full turn).
        mimics: Movable joints written with ``<mimic joint=..>`` -> the joint they follow.
    """

    path: Path
    xml: str
    joint_types: dict[str, str]
    empty_range_joints: tuple[str, ...]
    mimics: dict[str, str] = field(default_factory=dict)


def read_urdf(path: str | Path) -> CheckedUrdf:
    """Read and check the URDF at ``path``.

    Raises:
        MissingFileError: The file does not exist.
        ModelFileError: The file is empty, binary, not well-formed XML, declares DTD entities,
            or breaks one of the structural rules of :func:`check_structure`.
    """
    path = Path(path)
    text = _read_text(path, "URDF")
    root = _parse_safely(path, text)
    if root.tag != "robot":
        raise ModelFileError(f"{path}: root element is <{root.tag}>, a URDF needs <robot>")
    return check_structure(path, text, root)


def _read_text(path: Path, kind: str) -> str:
    if not path.exists():
        raise MissingFileError(f"{path}: no such {kind} file")
    if not path.is_file():
        raise ModelFileError(f"{path}: is not a file")
    size = path.stat().st_size
    if size == 0:
        raise ModelFileError(f"{path}: the {kind} file is empty")
    if size > _MAX_URDF_BYTES:
        raise ModelFileError(f"{path}: {size} bytes is too large for a {kind} file")
    data = path.read_bytes()
    if b"\x00" in data:
        raise ModelFileError(f"{path}: is a binary file, not a {kind} (XML) file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ModelFileError(
            f"{path}: is not UTF-8 text (byte {error.start}); a {kind} file is XML"
        ) from None


def _parse_safely(path: Path, text: str) -> etree._Element:
    """Parse XML without expanding entities, loading DTDs or touching the network."""
    if _ENTITY_DECLARATION.search(text) or _EXTERNAL_DTD.search(text):
        raise ModelFileError(
            f"{path}: the DOCTYPE declares entities or an external DTD; sfsmc never expands "
            "XML entities (remove the DOCTYPE)"
        )
    parser = etree.XMLParser(
        resolve_entities=False,
        load_dtd=False,
        no_network=True,
        dtd_validation=False,
        huge_tree=False,
        remove_comments=True,
    )
    try:
        tree = etree.parse(io.BytesIO(text.encode("utf-8")), parser)
    except etree.XMLSyntaxError as error:
        message = str(error).splitlines()[0] if str(error) else "not well-formed"
        raise ModelFileError(f"{path}: malformed XML: {message}") from None
    dtd = tree.docinfo.internalDTD
    if dtd is not None and (list(dtd.iterentities()) or dtd.system_url):
        raise ModelFileError(
            f"{path}: the DOCTYPE declares entities or an external DTD; sfsmc never expands "
            "XML entities (remove the DOCTYPE)"
        )
    return tree.getroot()


def check_srdf(path: str | Path) -> str:
    """Read an SRDF with the same safety rules as a URDF and return its text."""
    path = Path(path)
    text = _read_text(path, "SRDF")
    root = _parse_safely(path, text)
    if root.tag != "robot":
        raise ModelFileError(f"{path}: root element is <{root.tag}>, an SRDF needs <robot>")
    for joint in root.iter("joint"):
        if joint.getparent() is not None and joint.getparent().tag == "rotor_params":
            for attribute in ("mass", "gear_ratio"):
                raw = joint.get(attribute)
                value = _float_or_none(raw)
                if value is None or not math.isfinite(value) or value < 0:
                    raise ModelFileError(
                        f"{path}: rotor_params joint '{joint.get('name')}' has {attribute}="
                        f"{raw!r}; it must be a finite number >= 0"
                    )
    return text


def _float_or_none(raw: str | None) -> float | None:
    try:
        return float(raw) if raw is not None else None
    except ValueError:
        return None


def check_structure(path: Path, text: str, root: etree._Element | None = None) -> CheckedUrdf:
    """Check the kinematic tree, the joint types, limits and origins, and the inertias.

    Rules: link and joint names unique; every joint's parent and child links exist; no link has
    two parents; exactly one root link (a tree, no loops); no floating or planar joints (sfsmc
    controls fixed-base arms); every revolute and prismatic joint has ``lower`` and ``upper``
    limits with ``lower <= upper`` (a prismatic joint needs ``lower < upper``); every origin
    and axis finite (an axis not zero); every mass and inertia entry finite, masses in
    [0, :data:`MAX_LINK_MASS`] kg, inertia entries at most :data:`MAX_LINK_INERTIA` kg m^2 and
    tensors positive semi-definite. The file is read with lxml (``root`` when the caller parsed
    it already), as URDF's specification defines each element.
    """
    if root is None:
        root = _parse_safely(path, text)
    links: dict[str, etree._Element] = {}
    for link in root.findall("link"):
        name = _name(path, link, "link")
        if name in links:
            raise ModelFileError(f"{path}: link '{name}' is defined twice")
        links[name] = link
    if not links:
        raise ModelFileError(f"{path}: the URDF has no links")

    parent_of: dict[str, str] = {}
    joint_types: dict[str, str] = {}
    empty_range: list[str] = []
    mimics: dict[str, str] = {}
    seen_joints: set[str] = set()
    for joint in root.findall("joint"):
        name = _name(path, joint, "joint")
        if name in seen_joints:
            raise ModelFileError(f"{path}: joint '{name}' is defined twice")
        seen_joints.add(name)
        kind = joint.get("type")
        ends = {}
        for role in ("parent", "child"):
            element = joint.find(role)
            link_name = element.get("link") if element is not None else None
            if link_name is None:
                raise ModelFileError(f"{path}: joint '{name}' has no <{role} link=..>")
            if link_name not in links:
                raise ModelFileError(
                    f"{path}: joint '{name}' names {role} link '{link_name}', which is not defined"
                )
            ends[role] = link_name
        child = ends["child"]
        if child in parent_of:
            raise ModelFileError(
                f"{path}: link '{child}' has two parents (joints "
                f"'{parent_of[child]}' and '{name}'); a URDF must be a tree"
            )
        parent_of[child] = name
        if kind in ("floating", "planar"):
            raise ModelFileError(
                f"{path}: joint '{name}' is {kind}; sfsmc controls fixed-base arms only "
                "(revolute, continuous, prismatic and fixed joints)"
            )
        if kind not in (*CONTROLLED_TYPES, "fixed"):
            raise ModelFileError(f"{path}: joint '{name}' has unknown type '{kind}'")
        _check_origin(path, joint.find("origin"), f"joint '{name}'")
        if kind != "fixed":
            _check_axis(path, name, joint.find("axis"))
        if kind in ("revolute", "prismatic") and _has_empty_range(
            path, name, kind, joint.find("limit")
        ):
            empty_range.append(name)
        if kind != "fixed":
            joint_types[name] = kind
            mimic = joint.find("mimic")
            if mimic is not None:
                mimics[name] = str(mimic.get("joint"))

    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        detail = "none (the joints form a loop)" if not roots else ", ".join(roots)
        raise ModelFileError(f"{path}: a URDF needs exactly one root link, found {detail}")
    for name, link in links.items():
        _check_inertial(path, name, link.find("inertial"))
    if not joint_types:
        raise ModelFileError(f"{path}: the URDF has no movable joint")
    return CheckedUrdf(path, text, joint_types, tuple(empty_range), mimics)


def _name(path: Path, element: etree._Element, kind: str) -> str:
    name = element.get("name")
    if not name:
        raise ModelFileError(f"{path}: a <{kind}> at line {element.sourceline} has no name")
    return name


def _numbers(path: Path, raw: str | None, count: int, what: str, default: str) -> np.ndarray:
    """``count`` numbers written as "a b c", or one line naming the element and the value."""
    text = default if raw is None else raw
    try:
        values = np.array([float(x) for x in text.split()], dtype=float)
    except ValueError:
        values = np.array([])
    if values.shape != (count,):
        raise ModelFileError(f"{path}: {what} = '{text}' is not {count} numbers")
    if not np.all(np.isfinite(values)):
        raise ModelFileError(f"{path}: {what} = '{text}' must be finite")
    return values


def _check_origin(path: Path, origin: etree._Element | None, owner: str) -> None:
    """A joint's or an inertial's ``<origin xyz rpy>``: three finite numbers each."""
    if origin is None:
        return
    _numbers(path, origin.get("xyz"), 3, f"{owner} origin xyz", "0 0 0")
    _numbers(path, origin.get("rpy"), 3, f"{owner} origin rpy", "0 0 0")


def _check_axis(path: Path, name: str, axis: etree._Element | None) -> None:
    if axis is None:
        return
    values = _numbers(path, axis.get("xyz"), 3, f"joint '{name}' axis xyz", "1 0 0")
    if not np.any(values):
        raise ModelFileError(
            f"{path}: joint '{name}' has axis xyz = '0 0 0'; an axis needs a direction"
        )


def _limit_value(path: Path, name: str, limit: etree._Element, key: str) -> float | None:
    raw = limit.get(key)
    if raw is None:
        return None
    try:
        return float(raw)
    except ValueError:
        raise ModelFileError(f"{path}: joint '{name}' has {key} = '{raw}', not a number") from None


def _has_empty_range(path: Path, name: str, kind: str, limit: etree._Element | None) -> bool:
    lower = upper = None
    if limit is not None:
        lower = _limit_value(path, name, limit, "lower")
        upper = _limit_value(path, name, limit, "upper")
    if lower is None or upper is None:
        raise ModelFileError(
            f"{path}: {kind} joint '{name}' has no position limits; give "
            "<limit lower=.. upper=..>" + (" or make it continuous" if kind == "revolute" else "")
        )
    if not (math.isfinite(lower) and math.isfinite(upper)) or lower > upper:
        raise ModelFileError(
            f"{path}: {kind} joint '{name}' has limits [{lower}, {upper}]; they must be finite "
            "with lower <= upper"
        )
    if lower == upper:
        if kind == "prismatic":
            raise ModelFileError(
                f"{path}: prismatic joint '{name}' has an empty range [{lower}, {upper}]"
            )
        return True
    return False


#: The heaviest link, and the largest inertia entry, sfsmc accepts: above any manipulator's (an
#: industrial arm's heaviest link is about a tonne), so a larger value is a unit or typing slip.
MAX_LINK_MASS = 1e5  # [kg]
MAX_LINK_INERTIA = 1e5  # [kg m^2]

_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _check_inertial(path: Path, name: str, inertial: etree._Element | None) -> None:
    if inertial is None:
        return
    element = inertial.find("mass")
    raw = element.get("value") if element is not None else None
    try:
        mass = float(raw) if raw is not None else None
    except ValueError:
        mass = None
    if mass is None or not math.isfinite(mass) or mass < 0:
        shown = "missing" if raw is None else raw
        raise ModelFileError(
            f"{path}: link '{name}' has mass {shown}; a mass must be finite and >= 0"
        )
    if mass > MAX_LINK_MASS:
        raise ModelFileError(
            f"{path}: link '{name}' has mass {mass:g} kg, out of range: sfsmc accepts link "
            f"masses up to {MAX_LINK_MASS:g} kg (a unit or typing slip?)"
        )
    tensor = inertial.find("inertia")
    entries = {}
    for key in _INERTIA_KEYS:
        raw = tensor.get(key) if tensor is not None else None
        try:
            entries[key] = 0.0 if raw is None else float(raw)
        except ValueError:
            raise ModelFileError(
                f"{path}: link '{name}' has inertia {key} = '{raw}', not a number"
            ) from None
    values = np.array(list(entries.values()))
    if not np.all(np.isfinite(values)):
        raise ModelFileError(f"{path}: link '{name}' has a non-finite inertia entry")
    if np.abs(values).max() > MAX_LINK_INERTIA:
        key = _INERTIA_KEYS[int(np.argmax(np.abs(values)))]
        raise ModelFileError(
            f"{path}: link '{name}' has inertia {key} = {entries[key]:g} kg m^2, out of range: "
            f"sfsmc accepts entries up to {MAX_LINK_INERTIA:g} kg m^2"
        )
    e = entries
    inertia = np.array(
        [
            [e["ixx"], e["ixy"], e["ixz"]],
            [e["ixy"], e["iyy"], e["iyz"]],
            [e["ixz"], e["iyz"], e["izz"]],
        ]
    )
    smallest = float(np.linalg.eigvalsh(inertia)[0])
    if smallest < -1e-9 * max(1.0, float(np.abs(inertia).max())):
        raise ModelFileError(
            f"{path}: link '{name}' has an inertia tensor that is not positive "
            f"semi-definite (smallest eigenvalue {smallest:.3g} kg m^2)"
        )
    origin = inertial.find("origin")
    if origin is not None:
        for key in ("xyz", "rpy"):
            try:
                _numbers(path, origin.get(key), 3, f"link '{name}' inertial origin {key}", "0 0 0")
            except ModelFileError:
                raise ModelFileError(
                    f"{path}: link '{name}' has a non-finite inertial origin"
                ) from None


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


#: MJCF joint types sfsmc controls, as the URDF's names (a hinge is revolute, a slide prismatic).
MJCF_JOINT_TYPES = {"hinge": "revolute", "slide": "prismatic"}


def read_mjcf(path: str | Path) -> CheckedUrdf:
    """Read and check a MuJoCo XML (MJCF) file with the rules a URDF passes.

    The XML is parsed with entities, DTDs and the network off, as a URDF is; then: the root is
    ``<mujoco>`` with a ``<worldbody>``; no ``<include>`` (give the included file: sfsmc checks
    one file); no free or ball joint (fixed-base arms only); joint and body names unique; every
    ``<inertial>`` mass finite and >= 0, its ``diaginertia`` finite and >= 0; a ``slide`` joint
    needs a ``range``, a ``hinge`` without one is treated as a full turn (as a URDF's ``[0, 0]``).

    Returns the checked text (``joint_types``: each hinge and slide as ``revolute`` or
    ``prismatic``), as :func:`read_urdf` does.

    Raises:
        MissingFileError, ModelFileError: One line naming the file and the element at fault.
    """
    path = Path(path)
    text = _read_text(path, "MJCF")
    root = _parse_safely(path, text)
    if root.tag != "mujoco":
        raise ModelFileError(f"{path}: root element is <{root.tag}>, an MJCF file needs <mujoco>")
    if root.find("worldbody") is None:
        raise ModelFileError(f"{path}: an MJCF file needs a <worldbody>")
    if next(root.iter("include"), None) is not None:
        raise ModelFileError(
            f"{path}: <include> is not followed; give sfsmc the MJCF file that holds the robot"
        )
    if next(root.iter("freejoint"), None) is not None:
        raise ModelFileError(f"{path}: a <freejoint>; sfsmc controls fixed-base arms only")
    joint_types: dict[str, str] = {}
    empty_range: list[str] = []
    bodies: set[str] = set()
    for body in root.iter("body"):
        name = body.get("name")
        if name is not None:
            if name in bodies:
                raise ModelFileError(f"{path}: body '{name}' is defined twice")
            bodies.add(name)
        inertial = body.find("inertial")
        if inertial is not None:
            _check_mjcf_inertial(path, name or "(unnamed)", inertial)
    for joint in root.find("worldbody").iter("joint"):
        name, kind = joint.get("name"), joint.get("type", "hinge")
        if name is None:
            raise ModelFileError(f"{path}: a <joint> has no name; sfsmc names joints")
        if name in joint_types:
            raise ModelFileError(f"{path}: joint '{name}' is defined twice")
        if kind not in MJCF_JOINT_TYPES:
            raise ModelFileError(
                f"{path}: joint '{name}' is {kind}; sfsmc controls fixed-base arms with hinge "
                "and slide joints only"
            )
        joint_types[name] = MJCF_JOINT_TYPES[kind]
        span = joint.get("range")
        if span is None or joint.get("limited") == "false":
            if kind == "slide":
                raise ModelFileError(f"{path}: slide joint '{name}' has no range; give range=")
            empty_range.append(name)
    if not joint_types:
        raise ModelFileError(f"{path}: the MJCF file has no hinge or slide joint")
    return CheckedUrdf(path, text, joint_types, tuple(empty_range))


def _check_mjcf_inertial(path: Path, body: str, inertial) -> None:
    numbers = {}
    for key in ("mass", "diaginertia", "fullinertia"):
        raw = inertial.get(key)
        if raw is None:
            continue
        try:
            numbers[key] = [float(x) for x in raw.split()]
        except ValueError:
            raise ModelFileError(f"{path}: body '{body}' has {key}={raw!r}: not numbers") from None
        if not all(math.isfinite(x) for x in numbers[key]):
            raise ModelFileError(f"{path}: body '{body}' has a non-finite {key}")
    if numbers.get("mass", [0.0])[0] < 0:
        raise ModelFileError(
            f"{path}: body '{body}' has mass {numbers['mass'][0]}; a mass must be finite and >= 0"
        )
    if any(x < 0 for x in numbers.get("diaginertia", [])):
        raise ModelFileError(f"{path}: body '{body}' has a negative diaginertia entry")


def is_mjcf(path: Path) -> bool:
    """A file whose root element is ``<mujoco>`` (read from its first bytes; the full safe
    parse is :func:`read_mjcf`)."""
    try:
        head = path.read_bytes()[:4096].decode("utf-8", "replace")
    except OSError:
        return False
    return re.search(r"<mujoco[\s>]", head) is not None
