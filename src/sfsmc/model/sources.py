"""Where robots come from: a URDF path, a folder under ``robots/``, or an example-robot-data name.

:func:`resolve_robot` turns what the user typed into a :class:`RobotSource` (the URDF, the SRDF
with rotor parameters if any, the folders that ``package://`` mesh paths resolve against, and
the defaults a robot folder's ``robot.toml`` carries). Loading the model is
:func:`sfsmc.model.robot.load_robot`'s job.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.metadata
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..exceptions import MissingFileError, RobotNotFoundError, ScenarioError
from .urdf_checks import is_mjcf


@dataclass(frozen=True)
class RobotSource:
    """Everything needed to build a robot's Pinocchio model.

    Attributes:
        name: Short name shown to the user (``paper_2dof``, ``ur5``, or the URDF's stem).
        urdf: The URDF file.
        srdf: An SRDF whose ``<rotor_params>`` fill ``model.armature``, or None.
        package_dirs: Folders that ``package://`` URIs are resolved against (meshes).
        defaults: The robot folder's ``robot.toml`` settings (``gravity``, ``uncertainty``, ...).
        description: One line on what the robot is.
        mjcf: ``urdf`` is a MuJoCo XML (MJCF) file, not a URDF: Pinocchio's MJCF parser builds
            the law's model and MuJoCo's reads it for the MuJoCo plant (rotor inertias are the
            file's joint ``armature``; no SRDF).
    """

    name: str
    urdf: Path
    srdf: Path | None = None
    package_dirs: tuple[Path, ...] = ()
    defaults: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    mjcf: bool = False


@dataclass(frozen=True)
class ExampleRobot:
    """One example-robot-data robot: its URDF (and SRDF) relative to the package's robots/."""

    urdf: str
    srdf: str | None = None
    description: str = ""
    defaults: dict[str, Any] = field(default_factory=dict)  # as a folder's robot.toml


#: The example-robot-data robots sfsmc knows by name (fixed-base arms and pendulums).
EXAMPLE_ROBOTS: dict[str, ExampleRobot] = {
    "double_pendulum": ExampleRobot(
        "double_pendulum_description/urdf/double_pendulum.urdf",
        description="Double pendulum (joint limits written as [0, 0]: treated as a full turn)",
        defaults={"empty_range": "full_turn"},
    ),
    "double_pendulum_continuous": ExampleRobot(
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
        description="Double pendulum with continuous joints",
    ),
    "kinova": ExampleRobot(
        "kinova_description/robots/kinova.urdf",
        "kinova_description/srdf/kinova.srdf",
        "Kinova Jaco2 6-DOF arm (continuous joints)",
    ),
    "panda": ExampleRobot(
        "panda_description/urdf/panda.urdf",
        "panda_description/srdf/panda.srdf",
        "Franka Emika Panda 7-DOF arm (fingers locked by default)",
    ),
    "so100": ExampleRobot("so_arm_description/urdf/so100.urdf", description="SO-100 arm"),
    "so101": ExampleRobot("so_arm_description/urdf/so101.urdf", description="SO-101 arm"),
    "talos_left_arm": ExampleRobot(
        "talos_data/robots/talos_left_arm.urdf", description="Left arm of PAL's TALOS"
    ),
    "ur3": ExampleRobot(
        "ur_description/urdf/ur3_robot.urdf", description="Universal Robots UR3 6-DOF arm"
    ),
    "ur5": ExampleRobot(
        "ur_description/urdf/ur5_robot.urdf",
        "ur_description/srdf/ur5.srdf",
        "Universal Robots UR5 6-DOF arm",
    ),
    "ur10": ExampleRobot(
        "ur_description/urdf/ur10_robot.urdf", description="Universal Robots UR10 6-DOF arm"
    ),
    "xarm7": ExampleRobot(
        "xarm_description/urdf/xarm7.urdf",
        "xarm_description/srdf/xarm7.srdf",
        "UFACTORY xArm7 7-DOF arm",
    ),
    "z1": ExampleRobot(
        "z1_description/urdf/z1.urdf",
        "z1_description/srdf/z1.srdf",
        "Unitree Z1 6-DOF arm (gripper locked by default)",
    ),
}


#: The keys of a robot folder's ``robot.toml``.
FOLDER_KEYS = (
    "description",
    "urdf",
    "srdf",
    "gravity",
    "uncertainty",
    "effort_limits",
    "empty_range",  # "lock" (default) or "full_turn": how revolute limits lower = upper read
)


@functools.cache
def example_robot_data_share() -> Path:
    """The ``share/example-robot-data`` folder (its ``robots/`` lives inside).

    example-robot-data 6 ships its files under ``cmeel.prefix/share/example-robot-data`` and no
    Python loader, so the folder is found from the installed distribution's file list.
    """
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError:
        raise RobotNotFoundError(
            "example-robot-data is not installed (pip install example-robot-data)"
        ) from None
    for entry in files:
        parts = entry.parts
        if "example-robot-data" in parts and "robots" in parts and parts[-1].endswith(".urdf"):
            index = parts.index("example-robot-data")
            located = Path(entry.locate()).resolve()
            return located.parents[len(parts) - index - 2]
    raise RobotNotFoundError("example-robot-data is installed but ships no robots/ folder")


def robot_folders() -> list[Path]:
    """Folders searched for robot folders by name, first match wins.

    ``./robots`` (the user's own), then the robots bundled with the installed package, then the
    source tree's ``robots/`` (editable installs).
    """
    package = Path(__file__).resolve().parents[1]  # src/sfsmc, or site-packages/sfsmc
    candidates = [Path.cwd() / "robots", package / "data" / "robots", package.parents[1] / "robots"]
    unique: list[Path] = []
    for folder in candidates:
        if folder.is_dir() and folder.resolve() not in [u.resolve() for u in unique]:
            unique.append(folder)
    return unique


def known_robot_names() -> list[str]:
    """Every robot name :func:`resolve_robot` accepts without a path."""
    names = set(EXAMPLE_ROBOTS)
    for folder in robot_folders():
        names.update(p.name for p in folder.iterdir() if p.is_dir() and _folder_urdf(p, False))
    return sorted(names)


def resolve_robot(robot: str | Path, srdf: str | Path | None = None) -> RobotSource:
    """Find the robot the user named.

    Args:
        robot: A URDF or MJCF (MuJoCo XML) file, a robot folder (holding ``robot.toml``, a
            single ``*.urdf``, or else a single MJCF ``*.xml``), the name of a folder under
            ``robots/``, or an example-robot-data name (``ur5``, ...).
        srdf: An SRDF with ``<rotor_params>`` to use instead of the one found beside the URDF.

    Raises:
        RobotNotFoundError: Nothing matches; the message lists the known names.
        MissingFileError: ``srdf`` does not exist.
    """
    text = str(robot)
    path = Path(text).expanduser()
    # a folder that holds no robot does not hide the robot of that name: `sfsmc track ur5
    # --out ur5` then `sfsmc certify ur5` in the same place certifies UR5
    not_a_robot = path.is_dir() and not holds_robot(path) and _named(text)
    if path.is_file():
        source = _from_urdf_file(path)
    elif path.is_dir() and not not_a_robot:
        source = _from_folder(path)
    elif text in EXAMPLE_ROBOTS:
        source = _from_example(text)
    else:
        source = None
        for folder in robot_folders():
            if (folder / text).is_dir():
                source = _from_folder(folder / text)
                break
        if source is None:
            if text.endswith((".urdf", ".xml")) or "/" in text:
                raise MissingFileError(f"{text}: no such URDF or MJCF file or robot folder")
            raise RobotNotFoundError(
                f"unknown robot '{text}': give a URDF path, a robot folder, or one of "
                + ", ".join(known_robot_names())
            )
    if srdf is not None:
        srdf_path = Path(srdf).expanduser()
        if not srdf_path.is_file():
            raise MissingFileError(f"{srdf_path}: no such SRDF file")
        if source.mjcf:
            raise ScenarioError(
                f"{srdf_path}: an MJCF robot takes its rotor inertias from its joints' "
                "armature, not from an SRDF"
            )
        source = RobotSource(
            source.name,
            source.urdf,
            srdf_path,
            source.package_dirs,
            source.defaults,
            source.description,
        )
    return source


def holds_robot(folder: Path) -> bool:
    """Whether ``folder`` is a robot folder (``robot.toml``, one URDF, or one MJCF file)."""
    return (folder / "robot.toml").is_file() or _folder_urdf(folder, strict=False) is not None


def _named(text: str) -> bool:
    """``text`` is a bare name of a known robot (no path separator)."""
    if "/" in text or "\\" in text:
        return False
    return text in EXAMPLE_ROBOTS or any((f / text).is_dir() for f in robot_folders())


def _from_urdf_file(path: Path) -> RobotSource:
    if is_mjcf(path):
        return RobotSource(name=path.stem, urdf=path.resolve(), mjcf=True)
    beside = path.with_suffix(".srdf")
    return RobotSource(
        name=path.stem,
        urdf=path.resolve(),
        srdf=beside.resolve() if beside.is_file() else None,
        package_dirs=_package_dirs_for(path),
    )


def _folder_urdf(folder: Path, strict: bool = True) -> Path | None:
    urdfs = sorted(folder.glob("*.urdf"))
    if len(urdfs) == 1:
        return urdfs[0]
    mjcfs = [p for p in sorted(folder.glob("*.xml")) if is_mjcf(p)]
    if not urdfs and len(mjcfs) == 1:
        return mjcfs[0]
    if strict:
        found = ", ".join(p.name for p in urdfs) or "none"
        raise RobotNotFoundError(
            f"{folder}: a robot folder needs robot.toml or exactly one *.urdf (found {found})"
        )
    return None


def _from_folder(folder: Path) -> RobotSource:
    config_path = folder / "robot.toml"
    defaults: dict[str, Any] = {}
    if config_path.is_file():
        try:
            defaults = tomllib.loads(config_path.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
            raise ScenarioError(f"{config_path}: not valid TOML: {error}") from None
    unknown = sorted(set(defaults) - set(FOLDER_KEYS))
    if unknown:
        raise ScenarioError(
            f"{config_path}: unknown key '{unknown[0]}' (accepted: {', '.join(FOLDER_KEYS)})"
        )
    if not isinstance(defaults.get("effort_limits", False), bool):
        raise ScenarioError(f"{config_path}: effort_limits must be true or false")
    urdf_name = defaults.pop("urdf", None)
    urdf = folder / urdf_name if urdf_name else _folder_urdf(folder)
    if not urdf.is_file():
        raise MissingFileError(f"{config_path}: urdf = '{urdf_name}' does not exist")
    srdf_name = defaults.pop("srdf", None)
    if srdf_name:
        srdf = folder / srdf_name
        if not srdf.is_file():
            raise MissingFileError(f"{config_path}: srdf = '{srdf_name}' does not exist")
    else:
        srdf = urdf.with_suffix(".srdf") if urdf.with_suffix(".srdf").is_file() else None
    description = str(defaults.pop("description", ""))
    mjcf = is_mjcf(urdf)
    return RobotSource(
        name=folder.resolve().name,
        urdf=urdf.resolve(),
        srdf=srdf.resolve() if srdf and not mjcf else None,
        package_dirs=_package_dirs_for(urdf),
        defaults=defaults,
        description=description,
        mjcf=mjcf,
    )


def _from_example(name: str) -> RobotSource:
    entry = EXAMPLE_ROBOTS[name]
    share = example_robot_data_share()
    urdf = share / "robots" / entry.urdf
    if not urdf.is_file():
        raise RobotNotFoundError(f"{name}: example-robot-data has no {entry.urdf}")
    srdf = share / "robots" / entry.srdf if entry.srdf else None
    return RobotSource(
        name=name,
        urdf=urdf,
        srdf=srdf if srdf and srdf.is_file() else None,
        package_dirs=(share.parent,),
        defaults=dict(entry.defaults),
        description=entry.description,
    )


def _package_dirs_for(urdf: Path) -> tuple[Path, ...]:
    """Folders for ``package://`` URIs: the URDF's own ancestors and example-robot-data."""
    dirs = [p for p in urdf.resolve().parents][:3]
    with contextlib.suppress(RobotNotFoundError):
        dirs.append(example_robot_data_share().parent)
    return tuple(dirs)
