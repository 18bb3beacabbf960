"""What a first run compiles: announced as it starts, the two compilers side by side.

A wheel install (the README's ``pip install .``) carries the plant step compiled
(``hatch_build.py``), so its first run compiles only numba's kernels: the law's, the sensor's
and the loop's arithmetic (``cache=True``, about 11 s, cached beside the code or in
``$NUMBA_CACHE_DIR``); the first ``sfsmc track ur5`` takes 15 s (``benchmarks/first_use.py``).
A source checkout (an editable install), or a wheel built without a compiler or against
another Pinocchio, also builds the C++ plant step (:mod:`sfsmc.simulation.plant_step.build`,
28 s, cached in ``~/.cache/sfsmc``): 43 s. :func:`prepare` has numba's first compile announced
(so nothing is said by a cached install, or ahead of an input check that fails) and starts a
C++ build that is needed in a thread, where it waits on the compiler's process (no GIL held)
while numba works in the main thread: on two cores the two overlap.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from pathlib import Path

from numba.core import event

NOTICE = (
    "sfsmc: compiling the law's, the sensor's and the loop's arithmetic with numba, "
    "once (about 10 s; cached beside the code)"
)


class _CompileNotice(event.Listener):
    """A numba event listener that prints :data:`NOTICE` when numba starts its first compile.

    numba raises ``numba:compile`` only on a cache miss (a kernel loaded from its cache raises
    nothing), so the notice appears exactly when compiling starts: never for a cached install,
    and never before an input check that fails ahead of the first kernel call.
    """

    def __init__(self) -> None:
        super().__init__()
        self.announced = False

    def on_start(self, details) -> None:
        if self.announced:
            return
        self.announced = True
        # over a status line on a terminal: erase it, so the notice stands on its own line
        erase = "\r\x1b[K" if sys.stderr.isatty() else ""
        print(erase + NOTICE, file=sys.stderr, flush=True)

    def on_end(self, details) -> None:
        """Nothing to say when a kernel is done (numba's Listener asks for both ends)."""


_notice: _CompileNotice | None = None


def announce_numba() -> None:
    """Print :data:`NOTICE` on stderr when numba compiles for the first time in this process
    (registered once; later calls do nothing)."""
    global _notice
    if _notice is not None:
        return
    _notice = _CompileNotice()
    event.register("numba:compile", _notice)


def _build_plant_step(prefix: Path, cxx: str, library: Path) -> None:
    from .plant_step import build

    # unavailable: the loop asks again, warns and runs the Python integrator
    with contextlib.suppress(build.NativeUnavailable, OSError):
        build.build(prefix, cxx, library)  # under its lock: the loop's load() waits on it


def prepare(plant_step: bool = True) -> threading.Thread | None:
    """Have numba's first compile announced on stderr, and start the plant step's build
    (``plant_step``: the command simulates) in a daemon thread; the thread, or None when
    nothing is built."""
    from .plant_step import build

    native = plant_step and build.enabled() and build.prebuilt() is None  # a wheel's: built
    if native:
        try:
            prefix, cxx = build.pinocchio_prefix(), build.compiler()
            library = build.library_path(prefix, cxx)
        except build.NativeUnavailable:
            native = False  # no compiler or headers: the loop says so when it runs
    announce_numba()
    if not native or library.exists():
        return None
    thread = threading.Thread(
        target=_build_plant_step, args=(prefix, cxx, library), name="sfsmc-plant-step", daemon=True
    )
    thread.start()
    return thread
