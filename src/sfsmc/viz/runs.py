"""Run directories: the robot and trajectory of a ``sfsmc track`` or ``compare`` run, checked,
served and played.

Every way a run directory can be unreadable (no ``summary.json``, one that is empty, not JSON
or holds a field of the wrong kind; a trajectory that is missing, empty, truncated, corrupted,
or whose arrays do not fit together) is refused with one line naming the file and the problem
(:class:`~sfsmc.exceptions.RunFileError`, :class:`~sfsmc.exceptions.MissingFileError`).
"""

from __future__ import annotations

import json
import math
import time
import warnings
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import MissingFileError, RobotNotFoundError, RunFileError, ScenarioError
from .animation import _check_result, check_playback
from .live import LiveViewer

if TYPE_CHECKING:
    from ..model.robot import Robot
    from ..simulation.results import SimulationResult

#: Keys of ``summary.json``'s ``robot_source`` (written by ``track`` and ``compare``).
ROBOT_SOURCE_KEYS = (
    "name",
    "urdf",
    "srdf",
    "lock",
    "keep",
    "gravity",
    "package_dirs",
    "files_sha256",
)


@dataclass(frozen=True)
class Run:
    """One trajectory of a run directory, ready to play.

    Attributes:
        robot: The robot, rebuilt as the run had it.
        result: The trajectory.
        case: The label of the case or controller played; None for a run of one case.
        cases: Every case (``track``) or controller (``compare``) label the run holds.
        kind: ``"controller"`` for a ``compare`` run, else ``"case"``.
    """

    robot: Robot
    result: SimulationResult
    case: str | None
    cases: tuple[str, ...]
    kind: str

    def playing(self) -> str | None:
        """One line saying what plays, for a run of several cases or controllers; else None."""
        if len(self.cases) < 2:
            return None
        index = self.cases.index(self.case) + 1
        return (
            f"playing {self.kind} '{self.case}' ({index} of {len(self.cases)}: "
            f"{', '.join(self.cases)}); --case LABEL plays another"
        )

    def label(self) -> str:
        """What the page shows: the robot, and the case or controller when there are several."""
        if len(self.cases) < 2:
            return self.robot.name
        index = self.cases.index(self.case) + 1
        return f"{self.robot.name}: {self.kind} {self.case} ({index} of {len(self.cases)})"


def open_run(run_dir: str | Path, case: str | None = None) -> Run:
    """The robot and one trajectory of a ``sfsmc track`` or ``compare`` run directory.

    The robot is rebuilt as the run had it: from ``summary.json``'s ``robot_source`` (the
    resolved URDF, SRDF, locked joints and gravity) when the run records one; else (older
    runs) from the scenario file when the run came from one, else from the recorded URDF or
    robot name, with the joints not in ``joints`` locked. A run of several cases (``track``
    with variants) or controllers (``compare``) plays ``case``, default the first.

    Raises:
        MissingFileError: No such run directory, summary.json or trajectory, or a robot file
            that has gone.
        RunFileError: A summary.json or trajectory that cannot be read (the message names the
            file and the problem).
        ScenarioError: No such case, or joints that differ from the robot's.
    """
    run_dir = Path(run_dir)
    summary_file = run_dir / "summary.json"
    summary = read_summary(summary_file, run_dir)
    compared = "controllers" in summary  # a `sfsmc compare` run: one trajectory per controller
    key = "controllers" if compared else "cases"
    table = summary.get(key, {})
    if not isinstance(table, dict):
        raise RunFileError(f"{summary_file}: '{key}' must be an object, not {_kind(table)}")
    cases = tuple(str(label) for label in table)
    if case is not None and case not in cases:
        listed = ", ".join(cases) if cases else "none: the run has a single case"
        raise ScenarioError(f"{run_dir}: no case {case!r} (cases: {listed})")
    chosen = case or (cases[0] if cases else None)
    if compared:
        if not cases:
            raise RunFileError(f"{summary_file}: 'controllers' is empty; nothing to play")
        if summary.get("robot") is None and summary.get("robot_source") is None:
            raise ScenarioError(f"{run_dir}: plant '{summary.get('plant')}' has no URDF to draw")
        trajectory = run_dir / f"trajectory-{chosen}.npz"
    else:
        trajectory = run_dir / "trajectory.npz"
        if len(cases) > 1 or not trajectory.exists():
            trajectory = run_dir / (chosen or "") / "trajectory.npz"
    if not trajectory.is_file():
        raise MissingFileError(f"{trajectory}: no such trajectory (the run is incomplete)")
    result = load_trajectory(trajectory)
    robot = _run_robot(summary, summary_file)
    _check_result(robot, result)
    return Run(robot, result, chosen, cases, "controller" if compared else "case")


def load_run(run_dir: str | Path, case: str | None = None) -> tuple[Robot, SimulationResult]:
    """``(robot, trajectory)`` of a run directory; see :func:`open_run`."""
    run = open_run(run_dir, case)
    return run.robot, run.result


def read_summary(path: Path, run_dir: Path | None = None) -> dict[str, Any]:
    """``summary.json`` as a dict, or one line naming the file and what is wrong with it.

    Raises:
        MissingFileError: No such file (``run_dir`` is then not a run directory).
        RunFileError: Empty, not UTF-8, not JSON, or not a JSON object.
    """
    if not path.is_file():
        where = run_dir if run_dir is not None else path.parent
        if not Path(where).exists():
            raise MissingFileError(f"{where}: not a run directory (no such folder)")
        raise MissingFileError(f"{where}: not a run directory (no summary.json)")
    try:
        data = path.read_bytes()
    except OSError as error:
        raise RunFileError(f"{path}: cannot be read ({error.strerror or error})") from None
    if not data.strip():
        raise RunFileError(f"{path}: empty file (the run was not written completely)")
    try:
        summary = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise RunFileError(f"{path}: not UTF-8 text (corrupted)") from None
    except json.JSONDecodeError as error:
        raise RunFileError(
            f"{path}: not valid JSON ({error.msg} at line {error.lineno} column {error.colno})"
        ) from None
    if not isinstance(summary, dict):
        raise RunFileError(f"{path}: holds {_kind(summary)}, not a JSON object")
    return summary


def load_trajectory(path: Path) -> SimulationResult:
    """A ``trajectory.npz``, checked: arrays present, shapes that fit, finite positions.

    Raises:
        RunFileError: Empty, truncated, corrupted, an array missing, or arrays that do not fit.
    """
    from ..simulation.results import SimulationResult

    try:
        size = path.stat().st_size
    except OSError as error:
        raise RunFileError(f"{path}: cannot be read ({error.strerror or error})") from None
    if size == 0:
        raise RunFileError(f"{path}: empty file (the run was not written completely)")
    with path.open("rb") as handle:
        if handle.read(4) != b"PK\x03\x04":
            raise RunFileError(f"{path}: not an .npz archive (corrupted, or not a trajectory)")
    try:
        result = SimulationResult.load(path)
    except KeyError as error:
        name = str(error.args[0]).split(" ")[0].strip("'\"") if error.args else "?"
        raise RunFileError(f"{path}: no array '{name}' (not a sfsmc trajectory)") from None
    except (zipfile.BadZipFile, zlib.error, EOFError) as error:
        raise RunFileError(f"{path}: truncated or corrupted ({_reason(error)})") from None
    except (OSError, ValueError, TypeError) as error:
        raise RunFileError(f"{path}: not a readable trajectory ({_reason(error)})") from None
    _check_trajectory(path, result)
    return result


def _check_trajectory(path: Path, result: SimulationResult) -> None:
    t = np.asarray(result.t)
    n = len(result.joint_names)
    if t.ndim != 1 or len(t) == 0:
        raise RunFileError(f"{path}: t has shape {t.shape}; want one time per sample")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise RunFileError(f"{path}: t must be finite and increasing [s]")
    for name in ("q", "q_d"):
        values = np.asarray(getattr(result, name))
        if values.shape != (len(t), n):
            raise RunFileError(
                f"{path}: {name} has shape {values.shape}; want ({len(t)}, {n}) "
                f"(one row per sample, one column per joint)"
            )
        bad = ~np.all(np.isfinite(values), axis=1)
        if np.any(bad):
            first = float(t[np.argmax(bad)])
            raise RunFileError(f"{path}: {name} is not finite from t = {first:g} s on")


def _reason(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _kind(value: Any) -> str:
    return {
        list: "a list",
        str: "a string",
        int: "a number",
        float: "a number",
        bool: "a boolean",
        dict: "an object",
    }.get(type(value), "null" if value is None else type(value).__name__)


def _run_robot(summary: dict[str, Any], summary_file: Path) -> Robot:
    """The run's robot: from ``robot_source`` when recorded, else as older runs allow."""
    from ..cases.scenario import load_scenario
    from ..model.robot import load_robot

    if summary.get("robot_source") is not None:
        return _robot_from_source(summary["robot_source"], summary_file)
    resolved = summary.get("scenario") or {}
    if not isinstance(resolved, dict):
        raise RunFileError(f"{summary_file}: 'scenario' must be an object, not {_kind(resolved)}")
    joints = summary.get("joints", [])
    if not (isinstance(joints, list) and all(isinstance(j, str) for j in joints)):
        raise RunFileError(f"{summary_file}: 'joints' must be a list of joint names")
    scenario_file = resolved.get("scenario")
    if isinstance(scenario_file, str) and Path(scenario_file).is_file():
        robot = load_scenario(scenario_file).load_robot()
        if not joints or list(robot.joint_names) == joints:
            return robot
    source = resolved.get("urdf") or summary.get("robot")
    if source is None:
        raise RunFileError(f"{summary_file}: names no robot ('robot_source' or 'robot')")
    if not isinstance(source, str):
        raise RunFileError(f"{summary_file}: 'robot' must be a string, not {_kind(source)}")
    try:
        robot = load_robot(source)
    except RobotNotFoundError as error:
        raise RobotNotFoundError(
            f"{summary_file}: {error}; the run records no robot_source (it predates it), "
            "so a robot from a folder or URDF path cannot be found again: re-run it"
        ) from None
    if joints and list(robot.joint_names) != joints:
        with warnings.catch_warnings():  # only the joints' names are read from this one
            warnings.simplefilter("ignore")
            every = load_robot(source, lock=[]).joint_names
        robot = load_robot(source, lock=[n for n in every if n not in joints])
    return robot


def _robot_from_source(spec: Any, summary_file: Path) -> Robot:
    """The robot of ``summary.json``'s ``robot_source`` object (see :data:`ROBOT_SOURCE_KEYS`)."""
    from ..model.robot import load_robot
    from ..model.sources import RobotSource

    where = f"{summary_file}: robot_source"
    if not isinstance(spec, dict):
        raise RunFileError(f"{where} must be an object, not {_kind(spec)}")
    missing = [k for k in ("name", "urdf") if k not in spec]
    if missing:
        raise RunFileError(f"{where} has no '{missing[0]}'")

    def text(key: str, optional: bool = False) -> str | None:
        value = spec.get(key)
        if value is None and optional:
            return None
        if not isinstance(value, str) or not value:
            raise RunFileError(f"{where}.{key} = {value!r} must be a non-empty string")
        return value

    def names(key: str) -> list[str]:
        value = spec.get(key, [])
        if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            raise RunFileError(f"{where}.{key} = {value!r} must be a list of strings")
        return value

    def existing(key: str, optional: bool = False) -> Path | None:
        value = text(key, optional)
        if value is None:
            return None
        path = Path(value)
        if not path.is_file():
            raise MissingFileError(
                f"{where}.{key} = '{value}' does not exist (moved since the run was made?)"
            )
        return path

    gravity = spec.get("gravity")
    if gravity is not None and not (
        isinstance(gravity, list)
        and len(gravity) == 3
        and all(isinstance(g, int | float) and not isinstance(g, bool) for g in gravity)
        and all(math.isfinite(g) for g in gravity)
    ):
        raise RunFileError(f"{where}.gravity = {gravity!r} must be 3 finite numbers [m/s^2]")
    source = RobotSource(
        name=text("name") or "",
        urdf=existing("urdf") or Path(),
        srdf=existing("srdf", optional=True),
        package_dirs=tuple(Path(p) for p in names("package_dirs")),
    )
    _check_unchanged(spec.get("files_sha256"), source, where)
    return load_robot(source, gravity=gravity, lock=names("lock"), keep=names("keep"))


def _check_unchanged(recorded: Any, source, where: str) -> None:
    """Refuse to draw a robot whose URDF or SRDF is no longer the file the run was made with.

    Runs record the files' sha256 (``robot_source.files_sha256``); a run made before they did
    is drawn from the files as they are.

    Raises:
        RunFileError: A recorded digest that is not a string, or a file that changed.
    """
    from ..model.robot import file_digest

    if recorded is None:
        return
    if not isinstance(recorded, dict):
        raise RunFileError(f"{where}.files_sha256 must be an object, not {_kind(recorded)}")
    for key, path in (("urdf", source.urdf), ("srdf", source.srdf)):
        wanted = recorded.get(key)
        if wanted is None or path is None:
            continue
        if not isinstance(wanted, str):
            raise RunFileError(f"{where}.files_sha256.{key} must be a string")
        if file_digest(path) != wanted:
            raise RunFileError(
                f"{path}: changed since the run was made (its sha256 is not the one "
                f"{where}.files_sha256.{key} records): this run's robot is not the file's now; "
                "restore the file, or run again"
            )


def view_run(
    run_dir: Path | Run,
    *,
    speed: float = 1.0,
    fps: float = 30.0,
    open_browser: bool = False,
    hold: float | None = None,
    case: str | None = None,
) -> str:
    """Serve a run directory in Meshcat and play it; block, then stop the server.

    Prints the URL, and for a run of several cases or controllers which one plays.

    Args:
        run_dir: A ``sfsmc track`` or ``compare`` run directory, or a :class:`Run`.
        speed: Simulated seconds per second of playback [-].
        fps: Animation frames per second of playback [1/s].
        open_browser: Open the page in the default browser.
        hold: Seconds to keep serving [s]; None until Ctrl-C.
        case: Which case or controller of a run with several (default the first).

    Returns:
        The URL that was served.
    """
    import sys

    check_playback(speed, fps)
    run = run_dir if isinstance(run_dir, Run) else open_run(run_dir, case)
    with LiveViewer(run.robot) as viewer:
        viewer.show_run(run.result, speed=speed, fps=fps)
        until = "Ctrl-C to stop" if hold is None else f"for {hold:g} s"
        if run.playing():
            print(f"sfsmc view: {run.playing()}", flush=True, file=sys.stdout)
        print(f"sfsmc view: {viewer.url}  ({until})", flush=True, file=sys.stdout)
        if open_browser:
            import webbrowser

            webbrowser.open(viewer.url, new=2)
        try:
            if hold is None:
                while True:
                    time.sleep(3600)
            else:
                time.sleep(max(0.0, hold))
        except KeyboardInterrupt:
            pass
        return viewer.url
