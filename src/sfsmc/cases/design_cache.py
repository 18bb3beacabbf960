"""Designs kept between commands: a second ``sfsmc track ur5`` reads the design the first made.

:func:`sfsmc.control.design.design` is a pure function of the robot's models, the gains and the
settings, and of the code that computes it: the same inputs give the same design, bit for bit.
Its cost is the joint-space sampling of the bounds (0.5 to 3 s) and the scipy modules the
sampling and the T_max integrals import (about 1.4 s), most of a warm main job. So the design is
kept in ``<cache>/designs`` (``$SFSMC_CACHE_DIR``, else ``~/.cache/sfsmc``, beside the compiled
plant step), under a key made of everything it depends on:

* both Pinocchio models of the robot, serialised (inertias, placements, limits, armature,
  gravity: whatever the URDF, SRDF, locks and uncertainty made of them) and its joints;
* every argument of the design (gains, form, sampling, sampling period, efforts, sensing);
* the source of every module of :mod:`sfsmc.model` and :mod:`sfsmc.control`, and the version.

A file that does not load (truncated, foreign, another Python) is computed again and replaced.
``SFSMC_DESIGN_CACHE=0`` turns the cache off.

Imports: :mod:`sfsmc.control`, :mod:`sfsmc.model` and below (the cache folder is the compiled
step's, :func:`sfsmc.simulation.plant_step.build.cache_dir`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import os
import pickle
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..control.design import Design
from ..model.robot import Robot

#: Bumped when what is stored changes shape.
FORMAT = 1


def enabled() -> bool:
    """False when ``SFSMC_DESIGN_CACHE=0`` (or ``false``, ``off``, ``no``)."""
    value = os.environ.get("SFSMC_DESIGN_CACHE", "1").strip().lower()
    return value not in ("0", "false", "off", "no")


def cached_design(robot: Robot, inputs: Mapping[str, Any], compute: Callable[[], Design]) -> Design:
    """The design of ``robot`` for ``inputs``: read from the cache, or ``compute()``-d and kept.

    Args:
        robot: The robot the design is for (its models are part of the key).
        inputs: Every argument ``compute`` passes to :func:`sfsmc.control.design.design`
            besides the robot: plain values, numpy arrays or dataclasses.
        compute: Makes the design when the cache has none.
    """
    if not enabled():
        return compute()
    path = _folder() / f"design-{design_key(robot, inputs)}.pkl"
    stored = _load(path)
    if stored is not None:
        return dataclasses.replace(stored, robot=robot)
    design = compute()
    _store(path, dataclasses.replace(design, robot=None))
    return design


def design_key(robot: Robot, inputs: Mapping[str, Any]) -> str:
    """The cache key: a hash of the robot's models, the inputs and the code (module docstring)."""
    digest = hashlib.sha256()
    digest.update(f"sfsmc-design-{FORMAT}".encode())
    digest.update(_code_digest().encode())
    digest.update(robot.model.saveToString().encode())
    digest.update(robot.nominal_model.saveToString().encode())
    digest.update(json.dumps([dataclasses.asdict(j) for j in robot.joints], default=str).encode())
    digest.update(robot.name.encode())
    digest.update(json.dumps(_plain(dict(inputs)), sort_keys=True).encode())
    return digest.hexdigest()[:32]


def _plain(value: Any) -> Any:
    """``value`` as JSON-able values that keep every bit of a float (repr)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"__type__": type(value).__name__, **_plain(dataclasses.asdict(value))}
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    return repr(value)


@functools.cache
def _code_digest() -> str:
    """A hash of the source of every module a design is computed by, and the version."""
    from .. import version

    package = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256(version.__version__.encode())
    for folder in ("model", "control"):
        for source in sorted((package / folder).rglob("*.py")):
            digest.update(source.relative_to(package).as_posix().encode())
            digest.update(source.read_bytes())
    for name in ("settings.py", "specs.py", "exceptions.py"):
        digest.update((package / name).read_bytes())
    return digest.hexdigest()


def _folder() -> Path:
    from ..simulation.plant_step.build import cache_dir

    return cache_dir() / "designs"


def _load(path: Path) -> Design | None:
    """The stored design, or None when there is none or it cannot be read (computed again)."""
    try:
        with path.open("rb") as handle:
            stored = pickle.load(handle)
    except FileNotFoundError:
        return None
    except Exception:  # truncated, foreign or from other code: computed again, replaced
        return None
    return stored if isinstance(stored, Design) else None


def _store(path: Path, design: Design) -> None:
    """Write atomically; a cache that cannot be written (read-only home, full disk) is skipped."""
    with contextlib.suppress(OSError, pickle.PicklingError):
        path.parent.mkdir(parents=True, exist_ok=True)
        handle = tempfile.NamedTemporaryFile(  # noqa: SIM115 - renamed or removed below
            dir=path.parent, prefix=f".{path.name}.", delete=False
        )
        try:
            with handle:
                pickle.dump(design, handle, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(handle.name, path)
        finally:
            Path(handle.name).unlink(missing_ok=True)
