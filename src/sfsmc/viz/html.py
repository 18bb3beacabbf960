"""One self-contained HTML file that plays a run offline.

Meshcat's viewer script and every scene command are inside it, so it plays from ``file://``
with no server and no network. (Meshcat's own ``static_html()`` asks a running server for
the scene; the commands are recorded here instead, by :class:`_RecordingWindow`.)
"""

from __future__ import annotations

import base64
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..exceptions import ScenarioError
from .animation import _check_result, _compose, check_playback
from .drawing import RobotDrawing
from .runs import load_run
from .windows import _RecordingWindow, _visualizer

if TYPE_CHECKING:
    from ..results import SimulationResult
    from ..robot import Robot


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
        source: A run directory, or a :class:`~sfsmc.results.SimulationResult` (then give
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
    from ..results import SimulationResult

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
