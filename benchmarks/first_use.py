"""The first ``sfsmc track ur5`` after the README's install: how long the install and the first
run take, and what compiling the plant step at install time saved.

* ``pip install .``: the README's install into a fresh virtual environment (downloads from
  pip's cache, so this is the build, not the network): it compiles the C++ plant step into the
  wheel (``hatch_build.py``).
* ``first track, wheel``: the first ``sfsmc track ur5`` in that environment, every cache empty
  (``SFSMC_CACHE_DIR`` for the designs, ``NUMBA_CACHE_DIR`` for numba's kernels): numba compiles
  (announced), the plant step is the wheel's.
* ``first track, checkout``: the same from this source checkout (an editable install has no
  prebuilt step), every cache empty: the C++ build runs at first use, in a thread beside numba
  (:mod:`sfsmc.simulation.first_use`), as every install did before.
* ``warm``: the wheel's environment again with its caches full.

Wall seconds, median of the runs. Run: ``python benchmarks/first_use.py`` (``--runs N``,
default 2; about 5 minutes).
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

ROOT = Path(__file__).resolve().parents[1]
TRACK = ["track", "ur5", "--no-progress"]


def timed(argv: list[str], env: dict[str, str], out: Path | None = None) -> float:
    start = time.perf_counter()
    extra = ["--out", str(out)] if out is not None else []
    done = subprocess.run([*argv, *extra], env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited {done.returncode}: {done.stderr[-600:]}")
    return seconds


def cold_env(folder: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # pip writes bytecode at install, as for a user
    env.update(SFSMC_CACHE_DIR=f"{folder}/sfsmc", NUMBA_CACHE_DIR=f"{folder}/numba")
    return env


def main(argv: list[str]) -> None:
    runs = int(argv[argv.index("--runs") + 1]) if "--runs" in argv else 2
    times: dict[str, list[float]] = {
        "pip install .": [],
        "first track, wheel": [],
        "first track, checkout": [],
        "warm": [],
    }
    with tempfile.TemporaryDirectory() as work:
        venv = Path(work) / "venv"
        env = cold_env(work)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        pip = [str(venv / "bin" / "pip"), "install", "-q", str(ROOT)]
        times["pip install ."].append(timed(pip, env))
        wheel = [str(venv / "bin" / "sfsmc"), *TRACK]
        checkout = [sys.executable, "-m", "sfsmc.cli", *TRACK]
        for index in range(runs):
            for label, command in (
                ("first track, wheel", wheel),
                ("first track, checkout", checkout),
            ):
                with tempfile.TemporaryDirectory() as folder:
                    out = Path(folder) / "run"
                    times[label].append(timed(command, cold_env(folder), out))
            warm_env = dict(
                env, SFSMC_CACHE_DIR=f"{work}/warm", NUMBA_CACHE_DIR=f"{work}/numba-warm"
            )
            if index == 0:
                timed(wheel, warm_env, Path(work) / "fill")  # fills the caches
            times["warm"].append(timed(wheel, warm_env, Path(work) / f"warm-{index}"))
    rows = [
        [label, f"{statistics.median(t):.1f}", f"{min(t):.1f}", f"{max(t):.1f}", str(len(t))]
        for label, t in times.items()
    ]
    print(
        "The README's install, then sfsmc track ur5 (10 s at 1 kHz), wall seconds on this machine"
    )
    print(table(["step", "median s", "min s", "max s", "runs"], rows))


if __name__ == "__main__":
    main(sys.argv[1:])
