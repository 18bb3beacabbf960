"""What a first run compiles: announced before it starts, the two compilers side by side.

A fresh install compiles twice before its first closed loop: numba compiles the law's, the
sensor's and the loop's arithmetic (``cache=True`` kernels, about 11 s, cached beside the code
or in numba's user cache), and the C++ compiler builds the plant step
(:mod:`sfsmc.simulation.plant_step.build`, 88 s measured, cached in ``~/.cache/sfsmc``). One
after the other, the first ``sfsmc track ur5`` took 121 s; side by side 109 s
(``benchmarks/first_use.py``). :func:`prepare`
says what is about to compile and starts the C++ build in a thread, where it waits on the
compiler's process (no GIL held) while numba works in the main thread: on two cores the two
overlap.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from pathlib import Path

#: The modules whose numba kernels are cached (``@njit(cache=True)``).
NUMBA_MODULES = (
    "control/sfsmc_step.py",
    "control/discretization.py",
    "simulation/differentiator.py",
    "simulation/observer.py",
    "simulation/sensing.py",
    "simulation/rk4.py",
    "simulation/loop.py",
)
PACKAGE = Path(__file__).resolve().parents[1]


def numba_cached() -> bool:
    """Whether every kernel module has an index in numba's cache: in ``$NUMBA_CACHE_DIR`` when
    it is set (numba then looks nowhere else), else beside the module or in numba's user-wide
    cache."""
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen:  # numba then reads and writes there only
        places = [Path(chosen)]
    else:
        places = [Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba"]
    for module in NUMBA_MODULES:
        path = PACKAGE / module
        pattern = f"{path.stem}.*.nbi"
        if not chosen and any((path.parent / "__pycache__").glob(pattern)):
            continue
        if not any(any(place.rglob(pattern)) for place in places if place.is_dir()):
            return False
    return True


def _build_plant_step(prefix: Path, cxx: str, library: Path) -> None:
    from .plant_step import build

    # unavailable: the loop asks again, warns and runs the Python integrator
    with contextlib.suppress(build.NativeUnavailable, OSError):
        build.build(prefix, cxx, library)  # under its lock: the loop's load() waits on it


def prepare(plant_step: bool = True) -> threading.Thread | None:
    """Announce on stderr what this process will compile, and start the plant step's build
    (``plant_step``: the command simulates) in a daemon thread; the thread, or None when
    nothing is built."""
    from .plant_step import build

    native = plant_step and build.enabled()
    if native:
        try:
            prefix, cxx = build.pinocchio_prefix(), build.compiler()
            library = build.library_path(prefix, cxx)
        except build.NativeUnavailable:
            native = False  # no compiler or headers: the loop says so when it runs
    if not numba_cached():
        print(
            "sfsmc: compiling the law's, the sensor's and the loop's arithmetic with numba, "
            "once (about 10 s; cached beside the code)",
            file=sys.stderr,
            flush=True,
        )
    if not native or library.exists():
        return None
    thread = threading.Thread(
        target=_build_plant_step, args=(prefix, cxx, library), name="sfsmc-plant-step", daemon=True
    )
    thread.start()
    return thread
