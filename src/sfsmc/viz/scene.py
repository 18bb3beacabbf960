"""Where the scene is drawn: the Meshcat paths of what sfsmc draws, its colours, the camera."""

from __future__ import annotations

import math
from typing import Any

#: Meshcat paths (under ``/meshcat``) of what sfsmc.viz draws.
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


#: Half the side of Meshcat's default grid (``/Grid``, 20 m with 40 cells) [m].
_MESHCAT_GRID_HALF_SIZE = 10.0


def _place_camera(vis: Any, extent: float) -> None:
    """Look at the origin from the front (-y), right and above, far enough to frame the robot.

    The camera node ``/Cameras/default/rotated/<object>`` lives in three.js's y-up frame: the
    ``rotated`` node's +90 deg about x undoes the -90 deg that Meshcat turns its scene by, so a
    world point (x, y, z) is given as (x, z, -y) there. Meshcat's grid is shrunk to
    :func:`_grid_half_size` so that all of it lies ahead of the camera: a line that passes
    behind the camera is dropped whole by some WebGL renderers (headless Chromium's
    SwiftShader), which left only the far rows of the 20 m grid, a band above the robot.
    """
    x, y, z = 0.8 * extent, -1.25 * extent, 0.6 * extent  # world coordinates, z up [m]
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])  # three.js
    scale = _grid_half_size(extent) / _MESHCAT_GRID_HALF_SIZE
    vis["/Grid/<object>"].set_property("scale", [scale, scale, scale])


def _grid_half_size(extent: float) -> float:
    """Half the grid's side [m]: 1, 2 or 5 times a power of ten, at most 1.2 ``extent`` [m].

    With the camera of :func:`_place_camera`, a grid of half side below 1.25 ``extent`` lies
    wholly ahead of it; cells (a 40th of the side) stay round: 5 cm for a 1 m half side.
    """
    limit = 1.2 * extent
    power = 10.0 ** math.floor(math.log10(limit))
    return next(m * power for m in (5.0, 2.0, 1.0) if m * power <= limit * (1 + 1e-12))
