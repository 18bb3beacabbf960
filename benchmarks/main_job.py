"""Where the time of the main job goes: a warm ``sfsmc track ur5`` (10 s at 1 kHz), phase by phase.

Each repeat is a fresh Python process (what a user's command is) that does what ``sfsmc track``
does, in the same order, timing each phase:

* ``start-up``: from the parent starting the process to the first line of this script;
* ``imports``: ``sfsmc.cli`` and the modules the track verb imports before it starts (a module
  imported later, inside a function, is counted in the phase that needs it); from the commit
  that has it, the figure helper is started first, as the verb does
  (:mod:`sfsmc.cases.figure_helper`);
* ``plan and design``: :func:`sfsmc.cases.plan.build_plan` and the design of each case;
* ``simulation``: the controller built, the closed loop run, its metrics, verdict and
  run bound (the rest of :func:`sfsmc.cases.track.track`);
* ``outputs``: the run directory (trajectory, figures, summary.json) and the printed table;
* ``exit``: from the last phase to the parent seeing the process end (the interpreter's
  teardown; the child ends as the ``sfsmc`` command of the same commit does).

Then the real command, ``python -m sfsmc.cli track ur5 --out DIR --no-progress``, is timed from
outside. "Warm" means the compiled step and any cache are built by one run before the timed
ones. The machine is shared: the table gives the median of :data:`REPEATS` runs and their
spread (min - max).

Run: ``python benchmarks/main_job.py`` (``--repeats N``; ``--robot NAME``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

START = time.perf_counter()
CPU_START = time.process_time()

#: Timed runs of each kind (the median is printed).
REPEATS = 5

PHASES = ("start-up", "imports", "plan and design", "simulation", "outputs", "exit")


def child(robot: str, out: Path) -> dict[str, float]:
    """One main job in this process, phase by phase [s]."""
    times: dict[str, float] = {}
    mark, cpu_mark = START, CPU_START  # the first line of this script: before it is start-up

    def lap(name: str) -> None:
        nonlocal mark, cpu_mark
        now, cpu = time.perf_counter(), time.process_time()
        times[name], times[f"{name} (cpu)"] = now - mark, cpu - cpu_mark
        mark, cpu_mark = now, cpu

    import sfsmc.cli  # noqa: F401  - what `sfsmc` imports before it parses

    try:  # what the track verb starts first, from the commit that has it on
        from sfsmc.cases.figure_helper import figure_helper
    except ImportError:
        figure_helper = contextlib.nullcontext
    with figure_helper():
        return _main_job(robot, out, times, lap)


def _main_job(robot: str, out: Path, times: dict[str, float], lap) -> dict[str, float]:
    from sfsmc.cases.plan import build_plan
    from sfsmc.cases.rundir import check_writable
    from sfsmc.cases.track import track

    lap("imports")
    plan = build_plan(robot, purpose="track")
    check_writable(out)

    def designed(label: str, total: int) -> None:
        # track calls this once a case is designed, before its loop: the shipped function's
        # own phases, not a copy of it (which would drift from it)
        if "plan and design" not in times:
            lap("plan and design")

    run = track(plan, progress=designed)
    lap("simulation")
    run.write(out)
    text = str(run)
    lap("outputs")
    assert text
    return times


def timed_child(robot: str, folder: Path, index: int) -> dict[str, float]:
    out = folder / f"child-{index}"
    spawned = time.time()
    started = time.perf_counter()
    done = subprocess.run(
        [sys.executable, __file__, "--child", robot, str(out)],
        capture_output=True,
        text=True,
        check=True,
    )
    wall, ended = time.perf_counter() - started, time.time()
    times = json.loads(done.stdout.strip().splitlines()[-1])
    first, last = times.pop("_first"), times.pop("_last")
    times["start-up"] = first - spawned
    times["exit"] = ended - last
    times["total"] = wall
    return times


def timed_command(robot: str, folder: Path, index: int) -> float:
    out = folder / f"cli-{index}"
    started = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "sfsmc.cli", "track", robot, "--out", str(out), "--no-progress"],
        capture_output=True,
        check=True,
    )
    return time.perf_counter() - started


def spread(values: list[float]) -> str:
    return f"{statistics.median(values):6.2f} s  ({min(values):.2f} - {max(values):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=REPEATS)
    parser.add_argument("--robot", default="ur5")
    parser.add_argument("--child", nargs=2, metavar=("ROBOT", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        first = time.time() - (time.perf_counter() - START)
        times = child(args.child[0], Path(args.child[1]))
        print(json.dumps({**times, "_first": first, "_last": time.time()}), flush=True)
        import sfsmc.cli

        if hasattr(sfsmc.cli, "console_main"):  # the command ends so, from this commit on
            os._exit(0)
        return
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    print(
        f"sfsmc track {args.robot} (10 s at 1 kHz), warm; commit {commit or '?'}; "
        f"{os.cpu_count()} cores; median (min - max) of {args.repeats} runs"
    )
    with tempfile.TemporaryDirectory(prefix="sfsmc-main-job-") as work:
        folder = Path(work)
        timed_command(args.robot, folder, -1)  # warm: compiled step, caches
        children, commands = [], []
        for index in range(args.repeats):  # interleaved: the machine's drift hits both alike
            children.append(timed_child(args.robot, folder, index))
            commands.append(timed_command(args.robot, folder, index))
    print(f"  {'phase':18s} {'wall: median (min - max)':>26s}   cpu of this process (median)")
    for phase in PHASES:
        cpu = [c[f"{phase} (cpu)"] for c in children if f"{phase} (cpu)" in c]
        extra = f"   {statistics.median(cpu):6.2f} s" if cpu else ""
        print(f"  {phase:18s} {spread([c[phase] for c in children])}{extra}")
    print(f"  {'total (phases)':18s} {spread([c['total'] for c in children])}")
    print(f"  {'sfsmc track':18s} {spread(commands)}   (the command, timed from outside)")
    print(
        f"  load average {os.getloadavg()[0]:.2f} at the end (the cpu column is this process's "
        "own time: what the phase costs on an idle core; outputs wait on the figure processes)"
    )
    if os.environ.get("PYTHONDONTWRITEBYTECODE"):
        print(
            "  note: PYTHONDONTWRITEBYTECODE is set: a module without its .pyc is compiled from "
            "source at every import (seconds for numpy, scipy and numba); pip writes them at "
            "install, so a user's imports are faster than these unless they are there"
        )


if __name__ == "__main__":
    main()
