"""Run directories: created whole or not at all, and never over something that exists.

Every command that writes results (``track``, ``compare``) fills a temporary folder beside the
target and renames it into place only when everything is written, so an error or an interrupt
leaves nothing half-written, and an existing path is refused before any work is done.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .exceptions import ScenarioError


def refuse_existing(out: Path) -> None:
    """Raise if ``out`` exists: sfsmc never overwrites what the user has."""
    if out.exists():
        raise ScenarioError(f"{out}: already exists; sfsmc never overwrites a run (choose --out)")


def default_run_directory(name: str, root: Path = Path("runs")) -> Path:
    """``runs/<name>-<timestamp>``, with a numeric suffix if that exists already."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    candidate = root / f"{name}-{stamp}"
    suffix = 1
    while candidate.exists():
        candidate = root / f"{name}-{stamp}-{suffix}"
        suffix += 1
    return candidate


@contextlib.contextmanager
def staged_directory(out: Path) -> Iterator[Path]:
    """Yield a temporary folder that becomes ``out`` when the block completes.

    On any exception the folder is removed and ``out`` is never created.
    """
    refuse_existing(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)  # mkdtemp makes it private; a run is an ordinary folder
    try:
        yield staging
        os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
