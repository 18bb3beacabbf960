"""Compact meshcat commands: Collada arrays as binary, animations as float32 tracks, shared meshes.

Meshcat sends a Collada mesh as its XML text, where a vertex costs about 70 characters, and an
animation as one ``{time, value}`` map of float64 numbers per node and frame. The offline page
(:mod:`sfsmc.viz.html`) carries instead:

- **Packed Collada** (:func:`pack_collada`): the file's text with every large number array
  (``<float_array>``, and the ``<p>``/``<vcount>`` index lists of its primitives) taken out
  and replaced by a marker ``<!--sfsmc:K-->``; array K travels as bytes. A float array is
  quantised per component (its accessor's stride) to 16 bits over the component's range, so a
  value moves by at most 1/131070 of that range (7.6 um on a 1 m link: far below a pixel);
  an index list is kept exact in 16 or 32 bits. Each array is then delta-coded per component
  (modulo 2^16 or 2^32) and stored as byte planes (all high bytes, then all low bytes), which
  deflate compresses about twice as well as the raw numbers. The page rebuilds the text
  (:data:`UNPACK_JS`) and hands it to meshcat's own ColladaLoader, so materials, node
  transforms and normals are read exactly as meshcat reads the original file: no triangle is
  dropped and the look is kept.
- **Float32 animation tracks** (:class:`TrackAnimation`): three.js's keyframe tracks take
  ``times`` and ``values`` arrays directly; meshcat's JavaScript hands them on unchanged and
  stores them as float32 anyway, so nothing is lost.
- **Shared meshes** (:class:`ShareMesh`): the reference ghost reuses the robot's geometry in the
  page (a custom ``sfsmc_share`` command) instead of carrying every mesh a second time.

The live server gets the float32 tracks too (meshcat's viewer reads them as they are); packed
Collada and shared meshes are for the offline page only, whose script knows them.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

#: Arrays shorter than this (characters of text) stay as text.
MIN_PACKED_CHARS = 256

_SOURCE = re.compile(r"<source\b[^>]*>.*?</source>", re.S)
_FLOATS = re.compile(r"(<float_array\b[^>]*>)([^<]*)(</float_array>)")
_STRIDE = re.compile(r"<accessor\b[^>]*\bstride\s*=\s*\"(\d+)\"")
_PRIMITIVE = re.compile(
    r"<(triangles|polylist|polygons|lines|linestrips|tristrips|trifans)\b[^>]*>.*?</\1>", re.S
)
_OFFSET = re.compile(r"<input\b[^>]*\boffset\s*=\s*\"(\d+)\"")
_INDICES = re.compile(r"(<(p|vcount)>)([^<]*)(</\2>)")
_MARKER = re.compile(r"<!--sfsmc:(\d+)-->")


def pack_collada(text: str) -> tuple[str, list[dict[str, Any]]]:
    """A Collada file's text without its large arrays, and the arrays packed as bytes.

    Returns:
        ``(skeleton, arrays)``: the text with ``<!--sfsmc:K-->`` where array K was, and one
        dict per array (see :func:`pack_array`). An array that does not parse as finite
        numbers stays as text.
    """
    arrays: list[dict[str, Any]] = []

    def keep(match: re.Match, body: str, packed: dict[str, Any] | None) -> str:
        if packed is None:
            return match.group(0)
        arrays.append(packed)
        return f"{match.group(1)}<!--sfsmc:{len(arrays) - 1}-->{match.group(len(match.groups()))}"

    def in_source(block: re.Match) -> str:
        stride = _STRIDE.search(block.group(0))
        k = int(stride.group(1)) if stride else 1
        return _FLOATS.sub(
            lambda m: keep(m, m.group(2), _pack_floats(m.group(2), k)), block.group(0)
        )

    def in_primitive(block: re.Match) -> str:
        offsets = [int(o) for o in _OFFSET.findall(block.group(0))]
        k = max(offsets) + 1 if offsets else 1

        def one(m: re.Match) -> str:
            return keep(m, m.group(3), _pack_ints(m.group(3), 1 if m.group(2) == "vcount" else k))

        return _INDICES.sub(one, block.group(0))

    skeleton = _SOURCE.sub(in_source, text)
    skeleton = _PRIMITIVE.sub(in_primitive, skeleton)
    return skeleton, arrays


def unpack_collada(skeleton: str, arrays: list[dict[str, Any]]) -> str:
    """The text :func:`pack_collada` took apart (numbers written anew); what the page does."""
    return _MARKER.sub(
        lambda m: " ".join(_number(x) for x in unpack_array(arrays[int(m.group(1))])), skeleton
    )


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


def _pack_floats(body: str, stride: int) -> dict[str, Any] | None:
    if len(body) < MIN_PACKED_CHARS:
        return None
    try:
        values = np.array(body.split(), dtype=np.float64)
    except ValueError:
        return None
    if not np.all(np.isfinite(values)):
        return None
    if stride < 1 or len(values) % stride:
        stride = 1
    columns = values.reshape(-1, stride)
    lo, hi = columns.min(axis=0), columns.max(axis=0)
    step = np.where(hi > lo, (hi - lo) / 65535.0, 1.0)
    levels = np.rint((columns - lo) / step).astype(np.int64).ravel()
    return pack_array(levels, stride, 2, lo=lo.tolist(), step=step.tolist())


def _pack_ints(body: str, stride: int) -> dict[str, Any] | None:
    if len(body) < MIN_PACKED_CHARS:
        return None
    try:
        values = np.array(body.split(), dtype=np.int64)
    except ValueError:
        return None
    if len(values) == 0 or values.min() < 0 or values.max() >= 2**32:
        return None
    if len(values) % stride:
        stride = 1
    return pack_array(values, stride, 2 if values.max() < 2**16 else 4)


def pack_array(
    values: np.ndarray,
    stride: int,
    width: int,
    *,
    lo: list[float] | None = None,
    step: list[float] | None = None,
) -> dict[str, Any]:
    """Non-negative integers (below 2^(8 width)) delta-coded per component, as byte planes.

    Value i belongs to component ``i % stride``; each is stored as its difference to the
    previous value of the same component, modulo 2^(8 width), big-endian, all first bytes
    first. ``lo`` and ``step`` (one per component) make the integers levels of a float:
    x = lo + level step.

    Returns:
        ``{"n", "k", "w", "b"}`` (count, stride, width [bytes], the bytes as a msgpack
        ``Uint8Array``), with ``lo`` and ``step`` for floats.
    """
    import umsgpack

    modulus = 1 << (8 * width)
    columns = values.astype(np.int64).reshape(-1, stride)
    deltas = np.diff(columns, axis=0, prepend=0) % modulus
    big_endian = deltas.ravel().astype(">u2" if width == 2 else ">u4")
    planes = big_endian.view(np.uint8).reshape(-1, width).T
    packed: dict[str, Any] = {
        "n": len(values),
        "k": stride,
        "w": width,
        "b": umsgpack.Ext(0x12, planes.tobytes()),
    }
    if lo is not None:
        packed["lo"], packed["step"] = lo, step
    return packed


def unpack_array(packed: dict[str, Any]) -> np.ndarray:
    """The values :func:`pack_array` packed (floats when it has ``lo``/``step``)."""
    n, k, w = packed["n"], packed["k"], packed["w"]
    planes = np.frombuffer(packed["b"].data, np.uint8).reshape(w, n).T.copy()
    deltas = planes.view(">u2" if w == 2 else ">u4").ravel().astype(np.int64).reshape(-1, k)
    levels = (np.cumsum(deltas, axis=0) % (1 << (8 * w))).ravel()
    if "lo" not in packed:
        return levels
    lo = np.tile(np.asarray(packed["lo"], float), n // k)
    step = np.tile(np.asarray(packed["step"], float), n // k)
    return lo + levels * step


def compact_command(data: dict[str, Any]) -> dict[str, Any]:
    """A lowered meshcat command with its Collada text packed (other commands unchanged)."""
    if data.get("type") != "set_object":
        return data
    inner = data.get("object", {}).get("object", {})
    if inner.get("type") == "_meshfile_object" and inner.get("format") == "dae":
        skeleton, arrays = pack_collada(inner["data"])
        if arrays:
            inner["data"], inner["sfsmc_arrays"] = skeleton, arrays
    return data


class ShareMesh:
    """The ``sfsmc_share`` command: draw at ``path`` the mesh already at ``source``, recoloured.

    Only the offline page knows it (:data:`UNPACK_JS`); the mesh's geometry is shared, so it
    travels once.
    """

    def __init__(self, path: str, source: str, material: Any) -> None:
        self.path, self.source, self.material = path, source, material

    def lower(self) -> dict[str, Any]:
        return {
            "type": "sfsmc_share",
            "path": self.path,
            "source": self.source,
            "material": self.material.lower(None),
        }


class TrackAnimation:
    """A meshcat animation whose tracks are float32 arrays, one clip per node.

    Stands in for ``meshcat.animation.Animation`` in ``Visualizer.set_animation``. Frame k is
    at time k (frames); the clip's ``fps`` turns frames into seconds of playback.

    Args:
        fps: Frames per second of playback [1/s].
    """

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self.clips: list[tuple[str, np.ndarray, np.ndarray]] = []

    def add(self, path: str, positions: np.ndarray, quaternions: np.ndarray) -> None:
        """A node's track: ``positions`` (k, 3) [m], ``quaternions`` (k, 4) as (x, y, z, w).

        Each quaternion is flipped, if needed, to the hemisphere of the one before it.
        """
        quaternions = np.array(quaternions, dtype=float)
        for i in range(1, len(quaternions)):
            if quaternions[i] @ quaternions[i - 1] < 0:
                quaternions[i] = -quaternions[i]
        self.clips.append((path, np.asarray(positions, float), quaternions))

    def lower(self) -> list[dict[str, Any]]:
        import umsgpack

        def floats(array: np.ndarray) -> Any:
            return umsgpack.Ext(0x17, np.ascontiguousarray(array, dtype="<f4").tobytes())

        out = []
        for path, positions, quaternions in self.clips:
            times = floats(np.arange(len(positions), dtype=float))
            out.append(
                {
                    "path": path,
                    "clip": {
                        "fps": self.fps,
                        "name": "default",
                        "tracks": [
                            {
                                "name": ".position",
                                "type": "vector3",
                                "times": times,
                                "values": floats(positions),
                            },
                            {
                                "name": ".quaternion",
                                "type": "quaternion",
                                "times": times,
                                "values": floats(quaternions),
                            },
                        ],
                    },
                }
            )
        return out


#: The page's side: rebuild packed Collada text, and draw shared meshes (needs ``MeshCat``).
UNPACK_JS = r"""
function sfsmcUnpackArray(a) {
  const n = a.n, k = a.k, w = a.w, b = a.b, out = new Array(n);
  const prev = new Array(k).fill(0), modulus = w === 2 ? 65536 : 4294967296;
  for (let i = 0; i < n; i++) {
    let u = 0;
    for (let j = 0; j < w; j++) u = u * 256 + b[j * n + i];
    const c = i % k, level = (prev[c] + u) % modulus;
    prev[c] = level;
    out[i] = a.lo ? a.lo[c] + level * a.step[c] : level;
  }
  return out.join(" ");
}
function sfsmcSplit(path) { return path.split("/").filter(x => x.length > 0); }
function sfsmcInstall(viewer) {
  const handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {
    if (cmd.type === "sfsmc_share") {
      const source = viewer.scene_tree.find(sfsmcSplit(cmd.source).concat(["<object>"])).object;
      if (!source || !source.isMesh) {
        console.warn("sfsmc: nothing to share at", cmd.source);
        return;
      }
      const material = new MeshCat.THREE.MaterialLoader().parse(cmd.material);
      const copy = new MeshCat.THREE.Mesh(source.geometry, material);
      copy.matrix.copy(source.matrix);
      copy.matrix.decompose(copy.position, copy.quaternion, copy.scale);
      viewer.set_object(sfsmcSplit(cmd.path), copy);
      viewer.set_dirty();
      return;
    }
    const inner = cmd.type === "set_object" && cmd.object && cmd.object.object;
    if (inner && inner.sfsmc_arrays) {
      inner.data = inner.data.replace(/<!--sfsmc:(\d+)-->/g,
        (m, k) => sfsmcUnpackArray(inner.sfsmc_arrays[Number(k)]));
      delete inner.sfsmc_arrays;
    }
    handle(cmd);
  };
}
"""
