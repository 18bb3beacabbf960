"""The motion of a run in Meshcat: frame times, the robot, its ghost, the paths, the animation.

A run plays sampled at ``fps`` frames per second of wall time, ``speed`` seconds of simulated
time per second; the reference q_d(t) moves a transparent ghost of the robot beside it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import ScenarioError
from .compact import TrackAnimation
from .drawing import Node, RobotDrawing
from .scene import (
    ACTUAL_TRACE_RGB,
    GHOST_PATH,
    GHOST_RGBA,
    REFERENCE_TRACE_RGB,
    ROBOT_PATH,
    TRACE_PATH,
    TRACE_POINTS,
    _place_camera,
)

if TYPE_CHECKING:
    from ..model.robot import Robot
    from ..simulation.results import SimulationResult


def check_playback(speed: float, fps: float) -> None:
    """Refuse a non-positive or non-finite ``speed`` [-] or ``fps`` [1/s]."""
    for name, value in (("speed", speed), ("fps", fps)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ScenarioError(f"--{name} = {value!r} must be a number > 0")


def frame_times(result: SimulationResult, speed: float, fps: float) -> np.ndarray:
    """Simulated times [s] of the animation frames: frame k shows t = k speed / fps."""
    check_playback(speed, fps)
    duration = float(result.t[-1] - result.t[0])
    count = math.floor(duration * fps / speed + 1e-9) + 1
    return result.t[0] + np.arange(count) * (speed / fps)


def sample(result: SimulationResult, signal: str, times: np.ndarray) -> np.ndarray:
    """``result.<signal>`` (q or q_d) linearly interpolated at ``times`` [s]."""
    values = getattr(result, signal)
    return np.column_stack([np.interp(times, result.t, values[:, j]) for j in range(result.n)])


def _check_result(robot: Robot, result: SimulationResult) -> None:
    if tuple(result.joint_names) != tuple(robot.joint_names):
        raise ScenarioError(
            f"the run's joints {list(result.joint_names)} are not {robot.name}'s "
            f"{list(robot.joint_names)}"
        )


def _compose(
    vis: Any,
    drawing: RobotDrawing,
    result: SimulationResult,
    *,
    speed: float,
    fps: float,
    draw_robot: bool = True,
    nodes: list[Node] | None = None,
) -> dict[str, Any]:
    """Draw the robot (unless given ``nodes``), its ghost, the paths and the animation."""
    import meshcat.geometry as mg

    times = frame_times(result, speed, fps)
    q, q_d = sample(result, "q", times), sample(result, "q_d", times)
    animated: list[tuple[list[Node], np.ndarray]] = []
    if draw_robot:
        if nodes is None:
            nodes = drawing.draw(vis, ROBOT_PATH)
        shares = getattr(vis.window, "shares_meshes", False)
        ghost = drawing.draw(vis, GHOST_PATH, GHOST_RGBA, share_from=ROBOT_PATH if shares else None)
        animated = [(nodes, q), (ghost, q_d)]
        for group, positions in animated:
            for node, matrix in zip(group, drawing.transforms(group, positions[0]), strict=True):
                vis[node.path].set_transform(matrix)
    stride = max(1, len(result.t) // TRACE_POINTS)
    for name, signal, rgb in (
        ("actual", "q", ACTUAL_TRACE_RGB),
        ("reference", "q_d", REFERENCE_TRACE_RGB),
    ):
        points = drawing.tip_path(getattr(result, signal)[::stride]).astype(np.float32)
        color = int(rgb[0] * 255) * 65536 + int(rgb[1] * 255) * 256 + int(rgb[2] * 255)
        vis[f"{TRACE_PATH}/{name}"].set_object(
            mg.Line(mg.PointsGeometry(points.T), mg.LineBasicMaterial(color=color, linewidth=2))
        )
    _place_camera(vis, drawing.extent(np.vstack([q[:: max(1, len(q) // 50)], q_d[-1:]])))

    animation = TrackAnimation(fps)
    for group, positions in animated:
        poses = [drawing.transforms(group, config, False) for config in positions]
        for i, node in enumerate(group):
            matrices = np.array([frame[i] for frame in poses])
            animation.add(vis[node.path].path.lower(), matrices[:, :3, 3], _quaternions(matrices))
    if animated:
        vis.set_animation(animation, play=True, repetitions=1)
    return {
        "robot": drawing.robot.name,
        "speed": speed,
        "fps": fps,
        "frames": len(times),
        "t0": float(times[0]),
        "nodes": [n.path for group, _ in animated for n in group],
    }


def _quaternions(matrices: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w), three.js's order, of the rotations of 4x4 ``matrices``."""
    import pinocchio as pin

    return np.array([pin.Quaternion(m[:3, :3]).coeffs() for m in matrices])
