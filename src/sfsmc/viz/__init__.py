"""See a run move: Meshcat in the browser, live from a server or as one offline HTML file.

A robot is drawn from :meth:`sfsmc.model.robot.Robot.visual_model` (``package://`` meshes resolved,
locked joints welded): meshes and primitives through Pinocchio's ``MeshcatVisualizer``; a robot
without visual geometry gets its kinematics drawn instead (a ball at each joint, a rod from
each joint to the next, a small triad per joint frame). A stored run plays as a
``meshcat.animation.Animation`` sampled at ``fps`` frames per second of wall time, ``speed``
seconds of simulated time per second; the reference q_d(t) moves a transparent ghost of the
robot beside it, and the end-effector paths of the run (orange) and of the reference (green)
are drawn as lines.

- :func:`view_run` serves a run on 127.0.0.1 (:mod:`sfsmc.viz.server`) and plays it.
- :func:`export_html` writes one self-contained HTML file: Meshcat's viewer script and every
  scene command are inside it, so it plays from ``file://`` with no server and no network.
  (Meshcat's own ``static_html()`` asks a running server for the scene; this module records the
  commands itself and needs none.)
- :class:`LiveViewer` shows a robot at the poses it is given (``track --view``).

The page exposes Meshcat's ``viewer`` object and ``window.sfsmc`` (robot name, ``speed``,
``fps``, the animated node paths) for tests. Meshcat is imported only inside functions.

The modules: :mod:`~sfsmc.viz.scene` (paths, colours, camera), :mod:`~sfsmc.viz.drawing`
(:class:`RobotDrawing`), :mod:`~sfsmc.viz.windows` (where commands go),
:mod:`~sfsmc.viz.animation` (a run's motion), :mod:`~sfsmc.viz.live` (:class:`LiveViewer`),
:mod:`~sfsmc.viz.runs` (:func:`load_run`, :func:`view_run`) and :mod:`~sfsmc.viz.html`
(:func:`export_html`).

Imports: :mod:`sfsmc.cases` and every layer below it; never :mod:`sfsmc.campaign` or
:mod:`sfsmc.cli` (``tests/test_layers.py``).
"""

from .animation import _check_result as _check_result
from .animation import _compose as _compose
from .animation import check_playback, frame_times, sample
from .drawing import Node, RobotDrawing
from .drawing import _material as _material
from .drawing import _rod as _rod
from .html import check_html_path, export_html, page
from .live import LiveViewer
from .live import _Tap as _Tap
from .runs import Run, load_run, load_trajectory, open_run, read_summary, view_run
from .runs import _run_robot as _run_robot
from .scene import (
    ACTUAL_TRACE_RGB,
    GHOST_PATH,
    GHOST_RGBA,
    REFERENCE_TRACE_RGB,
    ROBOT_PATH,
    ROOT,
    SKELETON_RGBA,
    TRACE_PATH,
    TRACE_POINTS,
)
from .scene import _place_camera as _place_camera
from .windows import _RecordingWindow as _RecordingWindow
from .windows import _ServerWindow as _ServerWindow
from .windows import _visualizer as _visualizer

__all__ = [
    "ACTUAL_TRACE_RGB",
    "GHOST_PATH",
    "GHOST_RGBA",
    "REFERENCE_TRACE_RGB",
    "ROBOT_PATH",
    "ROOT",
    "SKELETON_RGBA",
    "TRACE_PATH",
    "TRACE_POINTS",
    "LiveViewer",
    "Node",
    "RobotDrawing",
    "Run",
    "check_html_path",
    "check_playback",
    "export_html",
    "frame_times",
    "load_run",
    "load_trajectory",
    "open_run",
    "page",
    "read_summary",
    "sample",
    "view_run",
]
