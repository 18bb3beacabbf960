"""See a run move: Meshcat in the browser, live from a server or as one offline HTML file.

A robot is drawn from :meth:`sfsmc.robot.Robot.visual_model` (``package://`` meshes resolved,
locked joints welded): meshes and primitives through Pinocchio's ``MeshcatVisualizer``; a robot
without visual geometry gets its kinematics drawn instead (a ball at each joint, a rod from
each joint to the next, a small triad per joint frame). A stored run plays as a
``meshcat.animation.Animation`` sampled at ``fps`` frames per second of wall time, ``speed``
seconds of simulated time per second; the reference q_d(t) moves a transparent ghost of the
robot beside it, and the end-effector paths of the run (orange) and of the reference (green)
are drawn as lines.

- :func:`view_run` serves a run on 127.0.0.1 (:mod:`sfsmc.viz_server`) and plays it.
- :func:`export_html` writes one self-contained HTML file: Meshcat's viewer script and every
  scene command are inside it, so it plays from ``file://`` with no server and no network.
  (Meshcat's own ``static_html()`` asks a running server for the scene; this module records the
  commands itself and needs none.)
- :class:`LiveViewer` shows a robot at the poses it is given (``track --view``).

The page exposes Meshcat's ``viewer`` object and ``window.sfsmc`` (robot name, ``speed``,
``fps``, the animated node paths) for tests. Meshcat is imported only inside functions.
"""

from __future__ import annotations

import base64
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .controllers.controller import Controller, ReferenceSample
from .exceptions import ScenarioError

if TYPE_CHECKING:
    from .robot import Robot
    from .simulate import SimulationResult

#: Meshcat paths (under ``/meshcat``) of what this module draws.
ROOT = "sfsmc"
ROBOT_PATH = f"{ROOT}/robot"
GHOST_PATH = f"{ROOT}/reference"
TRACE_PATH = f"{ROOT}/trace"

#: Colours: the reference ghost (RGBA, transparent), the end-effector paths (RGB).
GHOST_RGBA = (0.15, 0.75, 0.3, 0.3)
ACTUAL_TRACE_RGB = (1.0, 0.55, 0.0)
REFERENCE_TRACE_RGB = (0.1, 0.65, 0.25)
SKELETON_RGBA = (0.35, 0.45, 0.65, 1.0)

#: Most points an end-effector path is drawn with.
TRACE_POINTS = 2000


@dataclass(frozen=True)
class Node:
    """One drawn object that moves with a joint.

    Attributes:
        path: Meshcat path under ``/meshcat``.
        joint: Pinocchio joint id it is attached to (0: the fixed base).
        offset: Its placement in the joint frame, a 4x4 homogeneous matrix [m].
        scale: Mesh scale along its axes (applied once; animations move, never rescale).
    """

    path: str
    joint: int
    offset: np.ndarray
    scale: np.ndarray


class RobotDrawing:
    """A robot's visual model and the Meshcat nodes drawn from it.

    Args:
        robot: The robot; its :meth:`~sfsmc.robot.Robot.visual_model` is drawn.
    """

    def __init__(self, robot: Robot) -> None:
        import pinocchio as pin

        self.robot = robot
        self.model, self.geometry = robot.visual_model()
        self.data = self.model.createData()
        if list(self.model.names)[1:] != list(robot.joint_names):
            raise ScenarioError(f"{robot.name}: the visual model's joints differ from the robot's")
        self._pin = pin

    @property
    def has_visuals(self) -> bool:
        return self.geometry.ngeoms > 0

    # -- kinematics --------------------------------------------------------------------------
    def _kinematics(self, q: np.ndarray) -> None:
        self._pin.forwardKinematics(self.model, self.data, self.robot.configuration(q))

    def transforms(self, nodes: Sequence[Node], q: np.ndarray, scaled: bool = True) -> list:
        """World placement (4x4) of each node at joint positions ``q`` [rad or m]."""
        self._kinematics(q)
        out = []
        for node in nodes:
            matrix = self.data.oMi[node.joint].homogeneous @ node.offset
            if scaled:
                matrix[:3, :3] = matrix[:3, :3] * node.scale
            out.append(matrix)
        return out

    def tip(self) -> tuple[int, np.ndarray]:
        """The end effector: (joint id, placement in its frame).

        The model's last frame; when that sits on its joint's origin (a link frame, as on the
        paper's arm), the farthest visual geometry origin of that joint instead, or, with no
        geometry, the centre of mass of the joint's body.
        """
        frame = self.model.frames[len(self.model.frames) - 1]
        offset = frame.placement.homogeneous
        if np.linalg.norm(offset[:3, 3]) < 1e-9:
            candidates = [
                g.placement.homogeneous
                for g in self.geometry.geometryObjects
                if g.parentJoint == frame.parentJoint
            ]
            if not candidates:
                candidates = [np.eye(4)]
                candidates[0][:3, 3] = self.model.inertias[frame.parentJoint].lever
            offset = max(candidates, key=lambda m: float(np.linalg.norm(m[:3, 3])))
        return frame.parentJoint, offset

    def tip_path(self, qs: np.ndarray) -> np.ndarray:
        """End-effector positions (k, 3) [m] along joint positions ``qs`` (k, nv)."""
        joint, offset = self.tip()
        points = np.empty((len(qs), 3))
        for i, q in enumerate(qs):
            self._kinematics(q)
            points[i] = (self.data.oMi[joint].homogeneous @ offset)[:3, 3]
        return points

    def extent(self, qs: np.ndarray) -> float:
        """Largest distance of a joint origin or the tip from the world origin [m]."""
        reach = 0.0
        for q in qs:
            self._kinematics(q)
            for placement in self.data.oMi:
                reach = max(reach, float(np.linalg.norm(placement.translation)))
        return max(reach, float(np.max(np.linalg.norm(self.tip_path(qs), axis=1))), 0.1)

    # -- drawing -----------------------------------------------------------------------------
    def draw(self, vis: Any, root: str, rgba: Sequence[float] | None = None) -> list[Node]:
        """Draw the robot under ``root``; ``rgba`` recolours it (a ghost when alpha < 1)."""
        if not self.has_visuals:
            return self._draw_skeleton(vis, root, rgba or SKELETON_RGBA)
        if rgba is None:
            return self._draw_visuals(vis, root)
        return self._draw_ghost(vis, root, rgba)

    def _draw_visuals(self, vis: Any, root: str) -> list[Node]:
        from pinocchio.visualize import MeshcatVisualizer

        loader = MeshcatVisualizer(self.model, self.geometry, self.geometry)
        loader.viewer = vis
        loader.viewerVisualGroupName = root
        nodes = []
        for obj in self.geometry.geometryObjects:
            loader.loadViewerGeometryObject(obj, self._pin.GeometryType.VISUAL)
            nodes.append(
                Node(
                    f"{root}/{obj.name}",
                    obj.parentJoint,
                    obj.placement.homogeneous,
                    np.asarray(obj.meshScale, float),
                )
            )
        return nodes

    def _draw_ghost(self, vis: Any, root: str, rgba: Sequence[float]) -> list[Node]:
        """Transparent copies; meshes as their triangles (a Collada file keeps its materials)."""
        import meshcat.geometry as mg
        from pinocchio.visualize import MeshcatVisualizer
        from pinocchio.visualize.meshcat_visualizer import loadMesh

        loader = MeshcatVisualizer(self.model, self.geometry, self.geometry)
        material = _material(rgba)
        nodes = []
        for obj in self.geometry.geometryObjects:
            shape = obj.geometry
            scale = np.ones(3)  # a mesh's triangles are loaded already scaled
            if hasattr(shape, "num_tris"):
                item = loadMesh(shape)
            else:
                item = loader.loadPrimitive(obj)
                scale = np.asarray(obj.meshScale, float)
            if item is None:
                continue
            path = f"{root}/{obj.name}"
            if isinstance(item, mg.Object):
                vis[path].set_object(item)
            else:
                vis[path].set_object(item, material)
            nodes.append(Node(path, obj.parentJoint, obj.placement.homogeneous, scale))
        return nodes

    def _draw_skeleton(self, vis: Any, root: str, rgba: Sequence[float]) -> list[Node]:
        """Balls at the joints, rods between them, triads on the joint frames."""
        import meshcat.geometry as mg

        model = self.model
        tip_joint, tip_offset = self.tip()
        ends: dict[int, list[tuple[str, np.ndarray]]] = {j: [] for j in range(model.njoints)}
        for child in range(1, model.njoints):
            ends[model.parents[child]].append(
                (model.names[child], model.jointPlacements[child].translation.copy())
            )
        ends[tip_joint].append(("tip", tip_offset[:3, 3].copy()))
        length = sum(float(np.linalg.norm(p)) for pairs in ends.values() for _, p in pairs)
        radius = max(0.01, 0.025 * length)
        material = _material(rgba)
        nodes = []
        for joint in range(model.njoints):
            name = model.names[joint]
            if joint > 0:
                path = f"{root}/skeleton/{name}"
                vis[path].set_object(mg.Sphere(radius), material)
                nodes.append(Node(path, joint, np.eye(4), np.ones(3)))
                path = f"{root}/skeleton/{name}_axes"
                vis[path].set_object(mg.triad(4 * radius))
                nodes.append(Node(path, joint, np.eye(4), np.ones(3)))
            for end, point in ends[joint]:
                span = float(np.linalg.norm(point))
                if span < 1e-9:
                    continue
                path = f"{root}/skeleton/{name}_to_{end}"
                vis[path].set_object(mg.Cylinder(span, 0.5 * radius), material)
                nodes.append(Node(path, joint, _rod(point), np.ones(3)))
        return nodes


def _material(rgba: Sequence[float]):
    import meshcat.geometry as mg

    red, green, blue, alpha = (float(x) for x in rgba)
    color = int(red * 255) * 65536 + int(green * 255) * 256 + int(blue * 255)
    if alpha < 1.0:
        return mg.MeshPhongMaterial(color=color, transparent=True, opacity=alpha)
    return mg.MeshPhongMaterial(color=color)


def _rod(point: np.ndarray) -> np.ndarray:
    """Placement of a Y-axis cylinder (three.js) centred between the origin and ``point``."""
    axis = point / np.linalg.norm(point)
    y = np.array([0.0, 1.0, 0.0])
    cross, dot = np.cross(y, axis), float(y @ axis)
    if np.linalg.norm(cross) < 1e-12:
        rotation = np.eye(3) if dot > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        skew = np.array(
            [[0, -cross[2], cross[1]], [cross[2], 0, -cross[0]], [-cross[1], cross[0], 0]]
        )
        rotation = np.eye(3) + skew + skew @ skew / (1.0 + dot)
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = rotation, point / 2
    return matrix


# -- windows: where meshcat's commands go ---------------------------------------------------
class _RecordingWindow:
    """A stand-in for meshcat's ViewerWindow that keeps the packed commands, in order."""

    web_url = ""

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command: Any) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower()))


class _ServerWindow:
    """A stand-in for meshcat's ViewerWindow talking to our :class:`MeshcatServer`."""

    def __init__(self, server: Any) -> None:
        self.server = server
        self.web_url = server.web_url

    def send(self, command: Any) -> None:
        import umsgpack

        data = command.lower()
        self.server.send(data["type"], data["path"], umsgpack.packb(data))


def _visualizer(window: Any):
    """A ``meshcat.Visualizer`` on ``window`` (it starts no server when given a window)."""
    import warnings

    with warnings.catch_warnings():  # meshcat imports pyzmq's deprecated zmq.eventloop.ioloop
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat

    return meshcat.Visualizer(window=window)


# -- the motion of a run ---------------------------------------------------------------------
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
    import meshcat.animation
    import meshcat.geometry as mg

    times = frame_times(result, speed, fps)
    q, q_d = sample(result, "q", times), sample(result, "q_d", times)
    animated: list[tuple[list[Node], np.ndarray]] = []
    if draw_robot:
        if nodes is None:
            nodes = drawing.draw(vis, ROBOT_PATH)
        ghost = drawing.draw(vis, GHOST_PATH, GHOST_RGBA)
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

    animation = meshcat.animation.Animation(default_framerate=fps)
    for group, positions in animated:
        for k, config in enumerate(positions):
            with animation.at_frame(vis, k) as frame:
                for node, matrix in zip(
                    group, drawing.transforms(group, config, False), strict=True
                ):
                    frame[node.path].set_transform(matrix)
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


def _place_camera(vis: Any, extent: float) -> None:
    """Look at the origin from the front (-y), right and above, far enough to frame the robot."""
    x, y, z = 0.8 * extent, -1.25 * extent, 0.6 * extent  # world coordinates, z up [m]
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])  # three.js


# -- run directories -------------------------------------------------------------------------
def load_run(run_dir: str | Path, case: str | None = None) -> tuple[Robot, SimulationResult]:
    """The robot and the trajectory of a ``sfsmc track`` (or ``compare``) run directory.

    The robot is rebuilt as the run had it: from the scenario file when the run came from
    one (same URDF, locks and gravity), else from the recorded URDF or robot name, with the
    joints not in ``summary.json``'s ``joints`` locked. A run of several cases plays ``case``
    (default: the first).

    Raises:
        MissingFileError, ScenarioError: No such run, no such case, joints that differ.
    """
    from .exceptions import MissingFileError
    from .simulate import SimulationResult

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
    from .robot import load_robot
    from .scenario import load_scenario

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


# -- the public entry points -----------------------------------------------------------------
class LiveViewer:
    """A robot in Meshcat, on a server of our own (127.0.0.1 only), moved by :meth:`update`.

    Use as a context manager; the server also stops when this process dies.

    Args:
        robot: The robot to draw.
        open_browser: Open the page in the default browser.
        timeout: Deadline for the server's start and each request [s].
    """

    def __init__(self, robot: Robot, *, open_browser: bool = False, timeout: float = 10.0) -> None:
        from .viz_server import MeshcatServer

        self.robot = robot
        self.server = MeshcatServer(timeout=timeout)
        try:
            self.vis = _visualizer(_ServerWindow(self.server))
            self.drawing = RobotDrawing(robot)
            self.nodes = self.drawing.draw(self.vis, ROBOT_PATH)
            q0 = robot.neutral()
            _place_camera(self.vis, self.drawing.extent(q0[None]))
            self.update(q0)
        except BaseException:
            self.server.close()
            raise
        if open_browser:
            import webbrowser

            webbrowser.open(self.url, new=2)

    @property
    def url(self) -> str:
        """The page showing the robot, ``http://127.0.0.1:PORT/static/``."""
        return self.server.web_url

    def update(self, q: np.ndarray) -> None:
        """Show the robot at joint positions ``q`` (length nv) [rad or m]."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.robot.nv,):
            raise ScenarioError(
                f"q has shape {q.shape}; {self.robot.name} has {self.robot.nv} joints"
            )
        for node, matrix in zip(self.nodes, self.drawing.transforms(self.nodes, q), strict=True):
            self.vis[node.path].set_transform(matrix)

    def show_run(self, result: SimulationResult, *, speed: float = 1.0, fps: float = 30.0) -> None:
        """Play a run: its animation, the reference ghost and the end-effector paths."""
        _check_result(self.robot, result)
        _compose(self.vis, self.drawing, result, speed=speed, fps=fps, nodes=self.nodes)

    def tap(self, controller: Controller, every: int = 33) -> Controller:
        """``controller`` wrapped so that every ``every``-th call shows its q here."""
        return _Tap(controller, self, every)

    def close(self) -> None:
        """Stop the server (idempotent)."""
        self.server.close()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"LiveViewer({self.robot.name!r}, {self.url})"


class _Tap(Controller):
    """Forwards every call to a controller; shows every ``every``-th state in a viewer."""

    def __init__(self, inner: Controller, viewer: LiveViewer, every: int) -> None:
        if every < 1:
            raise ScenarioError(f"every = {every} must be >= 1 (samples)")
        self.inner, self.viewer, self.every, self.calls = inner, viewer, every, 0

    def reset(self) -> None:
        self.calls = 0
        self.inner.reset()

    def __call__(
        self, t: float, q: np.ndarray, v: np.ndarray, reference: ReferenceSample
    ) -> np.ndarray:
        if self.calls % self.every == 0:
            self.viewer.update(q)
        self.calls += 1
        return self.inner(t, q, v, reference)

    def diagnostics(self) -> dict[str, np.ndarray]:
        return self.inner.diagnostics()

    def __repr__(self) -> str:
        return repr(self.inner)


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


def export_html(
    source: Path | SimulationResult,
    path: Path,
    *,
    robot: Robot | None = None,
    fps: float = 30.0,
    speed: float = 1.0,
    case: str | None = None,
    draw_robot: bool = True,
) -> Path:
    """Write one self-contained HTML file that plays a run offline.

    Args:
        source: A run directory, or a :class:`~sfsmc.simulate.SimulationResult` (then give
            ``robot``).
        path: The file to create; an existing file is never overwritten.
        robot: The robot of ``source`` when it is a result.
        fps: Animation frames per second of playback [1/s].
        speed: Simulated seconds per second of playback [-].
        case: Which case of a run directory with variants (default the first).
        draw_robot: False leaves the robot and its ghost out (to show a browser check fail).

    Returns:
        ``path``.

    Raises:
        ScenarioError: ``path`` exists, bad ``fps``/``speed``, or a result without a robot.
    """
    from .simulate import SimulationResult

    path = Path(path)
    check_playback(speed, fps)
    if path.exists():
        raise ScenarioError(f"{path}: already exists; sfsmc never overwrites a file")
    if isinstance(source, SimulationResult):
        if robot is None:
            raise ScenarioError("export_html of a SimulationResult needs robot=")
        result = source
        _check_result(robot, result)
    else:
        robot, result = load_run(source, case)
    window = _RecordingWindow()
    vis = _visualizer(window)
    meta = _compose(vis, RobotDrawing(robot), result, speed=speed, fps=fps, draw_robot=draw_robot)
    html = page(window.commands, meta)
    try:
        with path.open("x", encoding="utf-8") as handle:
            handle.write(html)
    except FileExistsError:
        raise ScenarioError(f"{path}: already exists; sfsmc never overwrites a file") from None
    return path


def page(commands: Sequence[bytes], meta: dict[str, Any]) -> str:
    """The HTML page: Meshcat's viewer script, then ``commands`` replayed in order."""
    import importlib.util

    spec = importlib.util.find_spec("meshcat")
    script = (Path(spec.origin).parent / "viewer" / "dist" / "main.min.js").read_text("utf-8")
    if "</script" in script.lower():
        raise ScenarioError("meshcat's main.min.js contains '</script'; it cannot be inlined")
    encoded = json.dumps([base64.b64encode(c).decode("ascii") for c in commands])
    title = f"sfsmc: {meta.get('robot', 'robot')}"
    return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>{script}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
window.sfsmc = {json.dumps(meta)};
(function () {{
  var commands = {encoded};
  for (var i = 0; i < commands.length; i++) {{
    var text = atob(commands[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) bytes[j] = text.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }}
  window.sfsmc.ready = true;
}})();
</script>
</body>
</html>
"""
