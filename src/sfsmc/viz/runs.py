"""Run directories: the robot and trajectory of a ``sfsmc track`` run, served and played."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..exceptions import ScenarioError
from .animation import _check_result, check_playback
from .live import LiveViewer

if TYPE_CHECKING:
    from ..results import SimulationResult
    from ..robot import Robot


def load_run(run_dir: str | Path, case: str | None = None) -> tuple[Robot, SimulationResult]:
    """The robot and the trajectory of a ``sfsmc track`` (or ``compare``) run directory.

    The robot is rebuilt as the run had it: from the scenario file when the run came from
    one (same URDF, locks and gravity), else from the recorded URDF or robot name, with the
    joints not in ``summary.json``'s ``joints`` locked. A run of several cases plays ``case``
    (default: the first).

    Raises:
        MissingFileError, ScenarioError: No such run, no such case, joints that differ.
    """
    from ..exceptions import MissingFileError
    from ..results import SimulationResult

    run_dir = Path(run_dir)
    summary_file = run_dir / "summary.json"
    if not summary_file.is_file():
        raise MissingFileError(f"{run_dir}: not a run directory (no summary.json)")
    summary = json.loads(summary_file.read_text())
    compared = "controllers" in summary  # a `sfsmc compare` run: one trajectory per controller
    cases = list(summary.get("controllers" if compared else "cases", {}))
    if case is not None and case not in cases:
        raise ScenarioError(f"{run_dir}: no case {case!r} (cases: {', '.join(cases)})")
    if compared and summary.get("robot") is None:
        raise ScenarioError(f"{run_dir}: plant '{summary.get('plant')}' has no URDF to draw")
    trajectory = run_dir / "trajectory.npz"
    if compared:
        trajectory = run_dir / f"trajectory-{case or cases[0]}.npz"
    elif not trajectory.is_file():
        trajectory = run_dir / (case or (cases[0] if cases else "")) / "trajectory.npz"
    if not trajectory.is_file():
        raise MissingFileError(f"{run_dir}: no trajectory.npz")
    result = SimulationResult.load(trajectory)
    robot = _run_robot(summary, run_dir)
    _check_result(robot, result)
    return robot, result


def _run_robot(summary: dict[str, Any], run_dir: Path) -> Robot:
    from ..robot import load_robot
    from ..scenario import load_scenario

    resolved = summary.get("scenario") or {}
    joints = list(summary.get("joints", []))
    scenario_file = resolved.get("scenario")
    if scenario_file and Path(scenario_file).is_file():
        robot = load_scenario(scenario_file).load_robot()
        if not joints or list(robot.joint_names) == joints:
            return robot
    source = resolved.get("urdf") or summary.get("robot")
    if source is None:
        raise ScenarioError(f"{run_dir}/summary.json names no robot")
    robot = load_robot(source)
    if joints and list(robot.joint_names) != joints:
        every = load_robot(source, lock=[]).joint_names
        robot = load_robot(source, lock=[n for n in every if n not in joints])
    return robot


def view_run(
    run_dir: Path,
    *,
    speed: float = 1.0,
    fps: float = 30.0,
    open_browser: bool = False,
    hold: float | None = None,
    case: str | None = None,
) -> str:
    """Serve a run directory in Meshcat and play it; block, then stop the server.

    Args:
        run_dir: A ``sfsmc track`` run directory.
        speed: Simulated seconds per second of playback [-].
        fps: Animation frames per second of playback [1/s].
        open_browser: Open the page in the default browser.
        hold: Seconds to keep serving [s]; None until Ctrl-C.
        case: Which case of a run with variants (default the first).

    Returns:
        The URL that was served.
    """
    import sys

    check_playback(speed, fps)
    robot, result = load_run(run_dir, case)
    with LiveViewer(robot) as viewer:
        viewer.show_run(result, speed=speed, fps=fps)
        until = "Ctrl-C to stop" if hold is None else f"for {hold:g} s"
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
