"""Run directories: their layout, created whole or not at all, never over what exists.

Every command that writes results (``track``, ``compare``) fills a temporary folder beside the
target and renames it into place only when everything is written, so an error or an interrupt
leaves nothing half-written, and an existing path is refused before any work is done.

Layout (this module is its one owner; the viewer reads runs through :func:`trajectory_files`):

* ``track``: ``summary.json``, and per case ``trajectory.npz`` with the figures
  ``positions.png``, ``errors.png``, ``torques.png``, ``sliding.png``, at the top for one case
  or in a folder per case label (plus overlay ``errors.png`` and ``torques.png``) for several;
* ``compare``: ``summary.json``, ``table.txt``, one ``trajectory-<label>.npz`` per controller
  and the overlays ``errors.png``, ``positions.png``, ``torques.png``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..exceptions import ScenarioError, check_interrupt


def refuse_existing(out: Path) -> None:
    """Raise if ``out`` exists (a symbolic link too, even one to nothing): sfsmc never
    overwrites what the user has."""
    if out.is_symlink() and not out.exists():
        raise ScenarioError(
            f"{out}: is a symbolic link to {os.readlink(out)}, which does not exist; sfsmc "
            "never writes through or over a link (choose --out)"
        )
    if out.exists() or out.is_symlink():
        raise ScenarioError(f"{out}: already exists; sfsmc never overwrites a run (choose --out)")


def check_writable(out: Path) -> None:
    """Refuse, before any work, an ``out`` that exists or that cannot be created.

    The nearest existing ancestor must be a folder in which a folder can be made (probed with
    a temporary folder, removed at once: read-only file systems, /proc and missing permissions
    all fail here, not after minutes of simulation); a path through a symbolic link that loops
    or leads nowhere is refused, naming the link.
    """
    refuse_existing(out)
    ancestor = out.absolute().parent
    while not ancestor.exists():
        if ancestor.is_symlink():
            raise ScenarioError(f"{out}: cannot be created: {ancestor} is {_broken_link(ancestor)}")
        ancestor = ancestor.parent
    try:
        ancestor.resolve(strict=True)
    except (OSError, RuntimeError):
        raise ScenarioError(
            f"{out}: cannot be created: {ancestor} is a symbolic link that loops"
        ) from None
    if not ancestor.is_dir():
        raise ScenarioError(f"{out}: cannot be created: {ancestor} is not a folder")
    try:
        probe = tempfile.mkdtemp(prefix=".sfsmc-probe.", dir=ancestor)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise ScenarioError(f"{out}: cannot write in {ancestor} ({reason})") from None
    os.rmdir(probe)


def _broken_link(path: Path) -> str:
    """What is wrong with a symbolic link that does not lead to anything."""
    try:
        path.resolve(strict=True)
    except RuntimeError:
        return "a symbolic link that loops"
    except OSError as error:
        if error.errno == errno.ELOOP:
            return "a symbolic link that loops"
    return f"a symbolic link to {os.readlink(path)}, which does not exist"


#: A run's reservation of its ``--out``: a file beside it holding the pid of the process.
RESERVATION_SUFFIX = ".sfsmc-reserved"

_RESERVED: set[Path] = set()


@contextlib.contextmanager
def reserved(out: Path) -> Iterator[Path]:
    """Hold ``out`` for this process, from the checks before the work until it is written.

    ``out`` is made at once as an empty folder (``mkdir`` either makes it or fails: of two
    commands given the same ``--out``, the second is refused before its work), with a
    reservation file beside it naming this process. :func:`staged_directory` then replaces
    that empty folder by the complete run. On any exit before that (an error, Ctrl-C) the empty
    folder and the file are removed; a reservation left by a process that was killed outright
    is removed by the next run writing beside it (:func:`remove_stale_staging`).

    Raises:
        ScenarioError: ``out`` exists (another run's too) or cannot be created.
    """
    out = Path(out)
    parent = out.absolute().parent
    if parent.is_dir():
        remove_stale_staging(parent)
    check_writable(out)
    made = [p for p in [parent, *parent.parents] if not p.exists()]  # removed again if unused
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        os.mkdir(out)
    except FileExistsError:
        raise ScenarioError(
            f"{out}: already exists (another run is writing it?); sfsmc never overwrites a run "
            "(choose --out)"
        ) from None
    except OSError as error:
        raise ScenarioError(f"{out}: cannot be created ({error.strerror or error})") from None
    mark = _reservation(out)
    key = out.absolute()
    try:
        mark.write_text(f"{os.getpid()}\n")
        _RESERVED.add(key)
        yield out
    finally:
        _RESERVED.discard(key)
        with contextlib.suppress(OSError):
            mark.unlink()
        with contextlib.suppress(OSError):
            out.rmdir()  # only while still the empty reservation: a written run is kept
            for folder in made:  # the folders made for it, when nothing else went in them
                folder.rmdir()


def _reservation(out: Path) -> Path:
    return out.parent / f".{out.name}{RESERVATION_SUFFIX}"


def _is_reserved_here(out: Path) -> bool:
    return out.absolute() in _RESERVED and out.is_dir() and not any(out.iterdir())


def default_run_directory(name: str, root: Path = Path("runs")) -> Path:
    """``runs/<name>-<timestamp>``, with a numeric suffix if that exists already."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    candidate = root / f"{name}-{stamp}"
    suffix = 1
    while candidate.exists():
        candidate = root / f"{name}-{stamp}-{suffix}"
        suffix += 1
    return candidate


#: The file that marks a staging folder as sfsmc's, with the pid of the process writing it.
STAGING_MARK = ".sfsmc-staging"


@contextlib.contextmanager
def staged_directory(out: Path) -> Iterator[Path]:
    """Yield a temporary folder that becomes ``out`` when the block completes.

    On any exception (Ctrl-C and SIGTERM included: the CLI turns it into one) the folder is
    removed and ``out`` is never created. A staging folder left by a process that was killed
    outright (SIGKILL, a power cut) is removed by the next run writing beside it.
    """
    reserved_here = _is_reserved_here(out)
    if not reserved_here:
        refuse_existing(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if not reserved_here:
            remove_stale_staging(out.parent)
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    except OSError as error:
        raise ScenarioError(f"{out}: cannot be written ({error.strerror or error})") from None
    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)  # mkdtemp makes it private; a run is an ordinary folder
    mark = staging / STAGING_MARK
    try:
        try:
            mark.write_text(f"{os.getpid()}\n")
            yield staging
            check_interrupt()  # an interrupt swallowed on the way stops the run here
            mark.unlink()
            _commit(staging, out, reserved_here)
        except OSError as error:  # a full disk, a quota: the user's input, not a bug
            raise ScenarioError(
                f"{out}: the run could not be written ({error.strerror or error}"
                f"{'' if not error.filename else ': ' + str(error.filename)}); nothing was "
                "written"
            ) from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _commit(staging: Path, out: Path, reserved_here: bool) -> None:
    """Rename the complete run into place; never over what another process made meanwhile."""
    if not reserved_here and (out.exists() or out.is_symlink()):
        raise ScenarioError(
            f"{out}: appeared while this run was computed (another run wrote it); nothing of it "
            "was touched and this run was not written"
        )
    try:
        os.replace(staging, out)  # over our own empty reservation, or onto nothing
    except OSError as error:
        if error.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
            raise ScenarioError(
                f"{out}: was filled or replaced while this run was computed; nothing of it was "
                "touched and this run was not written"
            ) from None
        raise


def remove_stale_staging(folder: Path) -> list[Path]:
    """Remove the staging folders in ``folder`` whose writing process no longer runs.

    Only folders that carry :data:`STAGING_MARK` are considered, so nothing of the user's is
    touched. Returns the folders removed.
    """
    removed = []
    for candidate in folder.glob(".*"):
        if candidate.name.endswith(RESERVATION_SUFFIX) and candidate.is_file():
            target = folder / candidate.name[1 : -len(RESERVATION_SUFFIX)]
            if _stale(candidate):  # a killed run's reservation: its empty folder and the file
                with contextlib.suppress(OSError):
                    target.rmdir()
                with contextlib.suppress(OSError):
                    candidate.unlink()
                    removed.append(candidate)
            continue
        mark = candidate / STAGING_MARK
        if mark.is_file() and _stale(mark):
            shutil.rmtree(candidate, ignore_errors=True)
            removed.append(candidate)
    return removed


def _stale(mark: Path) -> bool:
    """The pid in ``mark`` names no running process."""
    try:
        pid = int(mark.read_text().strip())
    except (OSError, ValueError):
        return False
    return not _running(pid)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


SUMMARY = "summary.json"
TRAJECTORY = "trajectory.npz"


def trajectory_files(run_dir: Path, summary: dict[str, Any]) -> dict[str, Path]:
    """The trajectory file of each case (``track``) or controller (``compare``) of a run."""
    if "controllers" in summary:
        return {
            label: run_dir / f"trajectory-{label}.npz"
            for label, entry in summary["controllers"].items()
            if not (isinstance(entry, dict) and entry.get("diverged"))
        }
    labels = list(summary.get("cases", {}))
    if len(labels) <= 1:
        return {labels[0] if labels else "run": run_dir / TRAJECTORY}
    return {label: run_dir / label / TRAJECTORY for label in labels}


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """``payload`` as plain JSON (numpy values, paths, non-finite floats converted)."""
    import json

    from .serialize import jsonable

    path.write_text(json.dumps(jsonable(payload), indent=2))


def write_track_run(run, out: Path) -> Path:
    """The run directory of a :class:`sfsmc.cases.track.TrackRun`, written atomically."""
    from functools import partial

    from .figure_helper import draw_figures
    from .figures import plot_overlay, run_plot_jobs

    plan = run.plan
    with staged_directory(out) as staging:
        several = len(run.cases) > 1
        jobs, files = [], []
        summary = run.summary()
        for o in run.cases:
            folder = staging / o.case.label if several else staging
            folder.mkdir(exist_ok=True)
            files.append(partial(o.result.save, folder / TRAJECTORY))
            jobs += run_plot_jobs(
                o.result,
                folder,
                delta=o.case.gains.delta,
                effort_limit=plan.robot.effort_limit,
                zoom_after=plan.metrics.start,
            )
        if several:
            results = {o.case.label: o.result for o in run.cases}
            zoom = plan.metrics.start
            jobs.append(partial(plot_overlay, results, staging / "errors.png", "e", zoom))
            jobs.append(partial(plot_overlay, results, staging / "torques.png", "tau"))
        files.append(partial(write_json, staging / SUMMARY, summary))
        draw_figures(jobs, meanwhile=files)  # figures on the other core(s), files here
    return out


def write_compare_run(run, out: Path) -> Path:
    """The run directory of a :class:`sfsmc.cases.compare.CompareRun`, written atomically."""
    from functools import partial

    from .figure_helper import draw_figures
    from .figures import plot_overlay

    with staged_directory(out) as staging:
        results = {o.entry.label: o.result for o in run.outcomes if not o.diverged}
        zoom = run.plan.metrics.start
        if results:  # every controller may have diverged
            draw_figures(
                [
                    partial(plot_overlay, results, staging / "errors.png", "e", zoom),
                    partial(plot_overlay, results, staging / "positions.png", "q"),
                    partial(plot_overlay, results, staging / "torques.png", "tau"),
                ]
            )
        for o in run.outcomes:
            if not o.diverged:
                o.result.save(staging / f"trajectory-{o.entry.label}.npz")
        (staging / "table.txt").write_text(str(run) + "\n")
        write_json(staging / SUMMARY, run.summary())
    return out
