"""One self-contained HTML file that plays a run offline.

Meshcat's viewer script and every scene command are inside it, so it plays from ``file://``
with no server and no network. (Meshcat's own ``static_html()`` asks a running server for
the scene; the commands are recorded here instead, by :class:`_RecordingWindow`.)

The page is compact: the commands are made small (:mod:`sfsmc.viz.compact`: Collada arrays
as bytes, float32 animation tracks, the ghost sharing the robot's meshes), framed (a 4-byte
little-endian length before each), and the frames and meshcat's script are each gzip
compressed and base64 encoded. The page inflates them with the browser's own
``DecompressionStream`` (Chrome 80, Firefox 113, Safari 16.4 or later), loads the script, and
replays the commands; ``window.sfsmc.ready`` is set when the scene is complete, and
``window.sfsmc.error`` says why when it could not be.
"""

from __future__ import annotations

import base64
import gzip
import html as html_text
import json
import os
import struct
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..exceptions import ScenarioError
from .animation import _check_result, _compose, check_playback
from .compact import UNPACK_JS
from .drawing import RobotDrawing
from .runs import Run, open_run
from .windows import _RecordingWindow, _visualizer

if TYPE_CHECKING:
    from ..model.robot import Robot
    from ..simulation.results import SimulationResult


def export_html(
    source: Path | Run | SimulationResult,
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
        source: A run directory, a :class:`~sfsmc.viz.runs.Run`, or a
            :class:`~sfsmc.simulation.results.SimulationResult` (then give ``robot``).
        path: The file to create; an existing file is never overwritten, and nothing is left
            behind when writing fails.
        robot: The robot of ``source`` when it is a result.
        fps: Animation frames per second of playback [1/s].
        speed: Simulated seconds per second of playback [-].
        case: Which case or controller of a run directory with several (default the first);
            the page's label names it.
        draw_robot: False leaves the robot and its ghost out (to show a browser check fail).

    Returns:
        ``path``.

    Raises:
        ScenarioError: ``path`` exists or its folder does not, bad ``fps``/``speed``, or a
            result without a robot.
        MissingFileError, RunFileError: A run directory that cannot be read.
    """
    from ..simulation.results import SimulationResult

    path = Path(path)
    check_playback(speed, fps)
    check_html_path(path)
    if isinstance(source, SimulationResult):
        if robot is None:
            raise ScenarioError("export_html of a SimulationResult needs robot=")
        result, label, extra = source, robot.name, {}
        _check_result(robot, result)
    else:
        run = source if isinstance(source, Run) else open_run(source, case)
        robot, result, label = run.robot, run.result, run.label()
        extra = {"case": run.case, "cases": list(run.cases), "kind": run.kind}
    window = _RecordingWindow()
    vis = _visualizer(window)
    meta = _compose(vis, RobotDrawing(robot), result, speed=speed, fps=fps, draw_robot=draw_robot)
    meta.update(extra, label=label)
    _write_new(path, page(window.commands, meta))
    return path


def check_html_path(path: Path) -> None:
    """Refuse, before any work, an HTML file that exists or a folder that does not.

    Raises:
        ScenarioError: ``path`` exists, or its folder is missing or not writable.
    """
    if path.exists() or path.is_symlink():
        raise ScenarioError(f"{path}: already exists; sfsmc never overwrites a file")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ScenarioError(f"{path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ScenarioError(f"{path}: the folder {folder} is not writable")
    try:  # a probe: read-only file systems and /proc pass os.access as root
        with tempfile.NamedTemporaryFile(dir=folder, prefix=f".{path.name}.probe."):
            pass
    except OSError as error:
        reason = error.strerror or error
        raise ScenarioError(f"{path}: cannot write in {folder} ({reason})") from None


def _write_new(path: Path, text: str) -> None:
    """Write ``path`` whole or not at all (a temporary file beside it, then a hard link)."""
    folder = path.parent if str(path.parent) else Path(".")
    try:
        handle = tempfile.NamedTemporaryFile(  # noqa: SIM115 - removed in finally
            "w", encoding="utf-8", dir=folder, prefix=f".{path.name}.", delete=False
        )
    except OSError as error:
        raise ScenarioError(f"{path}: cannot write ({error.strerror or error})") from None
    try:
        with handle:
            handle.write(text)
        os.chmod(handle.name, 0o666 & ~_umask())  # as open() would make it, not 0600
        os.link(handle.name, path)  # fails if path appeared meanwhile: never overwrites
    except FileExistsError:
        raise ScenarioError(f"{path}: already exists; sfsmc never overwrites a file") from None
    except OSError as error:
        raise ScenarioError(f"{path}: cannot write ({error.strerror or error})") from None
    finally:
        Path(handle.name).unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _viewer_script() -> bytes:
    import importlib.util

    spec = importlib.util.find_spec("meshcat")
    return (Path(spec.origin).parent / "viewer" / "dist" / "main.min.js").read_bytes()


def _packed(data: bytes) -> str:
    """gzip (level 9, no timestamp: the same input gives the same page), then base64."""
    return base64.b64encode(gzip.compress(data, compresslevel=9, mtime=0)).decode("ascii")


def page(commands: Sequence[bytes], meta: dict[str, Any]) -> str:
    """The HTML page: Meshcat's viewer script, then ``commands`` replayed in order."""
    frames = b"".join(struct.pack("<I", len(c)) + c for c in commands)
    label = str(meta.get("label", meta.get("robot", "robot")))
    title = html_text.escape(f"sfsmc: {label}")
    meta_json = json.dumps(meta).replace("</", "<\\/")
    return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#sfsmc-label {{ position: fixed; left: 8px; top: 8px; padding: 3px 8px; border-radius: 4px;
  font: 14px sans-serif; color: #222; background: rgba(255, 255, 255, 0.8);
  pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="sfsmc-label">{html_text.escape(label)}</div>
<script id="sfsmc-viewer" type="application/octet-stream">{_packed(_viewer_script())}</script>
<script id="sfsmc-scene" type="application/octet-stream">{_packed(frames)}</script>
<script>
{UNPACK_JS}
window.sfsmc = {meta_json};
(async function () {{
  function bytes(id) {{
    const text = atob(document.getElementById(id).textContent.trim());
    const out = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) out[i] = text.charCodeAt(i);
    return out;
  }}
  async function inflate(data) {{
    const stream = new Blob([data]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }}
  try {{
    if (typeof DecompressionStream === "undefined") {{
      throw new Error("this browser has no DecompressionStream: use Chrome 80, " +
        "Firefox 113, Safari 16.4 or later");
    }}
    const script = document.createElement("script");
    script.textContent = new TextDecoder().decode(await inflate(bytes("sfsmc-viewer")));
    document.head.appendChild(script);
    window.viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
    sfsmcInstall(viewer);
    const scene = await inflate(bytes("sfsmc-scene"));
    const view = new DataView(scene.buffer, scene.byteOffset, scene.byteLength);
    for (let at = 0; at < scene.length;) {{
      const size = view.getUint32(at, true);
      viewer.handle_command_bytearray(scene.slice(at + 4, at + 4 + size));
      at += 4 + size;
    }}
    window.sfsmc.ready = true;
  }} catch (error) {{
    window.sfsmc.error = String(error);
    document.getElementById("sfsmc-label").textContent = "sfsmc: cannot show this run: " + error;
    throw error;
  }}
}})();
</script>
</body>
</html>
"""
