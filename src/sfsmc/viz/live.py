"""A robot shown live in Meshcat at the poses it is given, on a server of our own."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..control.controllers.controller import Controller, ReferenceSample
from ..exceptions import ScenarioError
from .animation import _check_result, _compose
from .drawing import RobotDrawing
from .scene import ROBOT_PATH, _place_camera
from .windows import _ServerWindow, _visualizer

if TYPE_CHECKING:
    from ..model.robot import Robot
    from ..simulation.results import SimulationResult


class LiveViewer:
    """A robot in Meshcat, on a server of our own (127.0.0.1 only), moved by :meth:`update`.

    Use as a context manager; the server also stops when this process dies.

    Args:
        robot: The robot to draw.
        open_browser: Open the page in the default browser.
        timeout: Deadline for the server's start and each request [s].
    """

    def __init__(self, robot: Robot, *, open_browser: bool = False, timeout: float = 10.0) -> None:
        from .server import MeshcatServer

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
