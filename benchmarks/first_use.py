"""The first ``sfsmc track ur5`` on a fresh machine: how long, and what the overlap saves.

Each run gets empty caches (``SFSMC_CACHE_DIR`` for the plant step and the designs,
``NUMBA_CACHE_DIR`` for numba's kernels), so it compiles everything a fresh install compiles.
``overlapped`` is the command as shipped (the C++ plant step builds in a thread while numba
compiles, :mod:`sfsmc.simulation.first_use`); ``one after the other`` is the same command
with that thread not started, as before. The two alternate, and a warm run (every cache full)
is timed beside them. Wall seconds, median of the runs.

Run: ``python benchmarks/first_use.py`` (``--runs N``, default 2; about 4 minutes).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import table

TRACK = ["track", "ur5", "--no-progress"]
SEQUENTIAL = (
    "import sys\n"
    "import sfsmc.simulation.first_use as first_use\n"
    "shipped = first_use.prepare\n"
    "first_use.prepare = lambda plant_step=True: shipped(plant_step=False)\n"
    "from sfsmc.cli import console_main\n"
    "sys.argv = ['sfsmc', *sys.argv[1:]]\n"
    "console_main()\n"
)


def wall(argv: list[str], cold: bool) -> float:
    with tempfile.TemporaryDirectory() as folder:
        env = dict(os.environ)
        if cold:
            env.update(SFSMC_CACHE_DIR=f"{folder}/sfsmc", NUMBA_CACHE_DIR=f"{folder}/numba")
        start = time.perf_counter()
        done = subprocess.run(
            [*argv, "--out", str(Path(folder) / "run")], env=env, capture_output=True, text=True
        )
        seconds = time.perf_counter() - start
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(argv)} exited {done.returncode}: {done.stderr[-400:]}")
        return seconds


def main(argv: list[str]) -> None:
    runs = int(argv[argv.index("--runs") + 1]) if "--runs" in argv else 2
    shipped = [sys.executable, "-m", "sfsmc.cli", *TRACK]
    sequential = [sys.executable, "-c", SEQUENTIAL, *TRACK]
    times: dict[str, list[float]] = {"overlapped": [], "one after the other": [], "warm": []}
    wall(shipped, cold=False)  # fills the user's caches for the warm runs
    for _ in range(runs):
        times["overlapped"].append(wall(shipped, cold=True))
        times["one after the other"].append(wall(sequential, cold=True))
        times["warm"].append(wall(shipped, cold=False))
    rows = [
        [label, f"{statistics.median(t):.1f}", f"{min(t):.1f}", f"{max(t):.1f}", str(len(t))]
        for label, t in times.items()
    ]
    print("sfsmc track ur5 (10 s at 1 kHz), wall seconds on this machine")
    print(table(["first use", "median s", "min s", "max s", "runs"], rows))


if __name__ == "__main__":
    main(sys.argv[1:])
