"""Time of ``sfsmc bound`` against the raw cost of the Pinocchio calls it makes.

For each robot: the wall time of the inertia search (sampling + refinement) and of the
uncertainty estimate, the number of CRBA calls the inertia search made, and the time those
calls alone take in a bare Python loop (the Pinocchio floor). ``samples = converged`` is the
default of ``sfsmc bound`` (rounds of doubled points until the extremes change by less than
0.01 %; issue 13's budget: paper_2dof under 1 s, Panda under 3 s); a number is one pass of
that many points. Estimates are cached per robot for the life of a command, so every timing
uses a freshly loaded robot. Run: ``python benchmarks/bound.py``.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import pinocchio as pin
from _common import best_of, table

from sfsmc.model import bounds
from sfsmc.model.robot import load_robot


class _CountingCrba:
    """Stands in for the pinocchio module inside sfsmc.model.bounds and counts CRBA calls."""

    def __init__(self) -> None:
        self.calls = 0

    def crba(self, *args):
        self.calls += 1
        return pin.crba(*args)

    def __getattr__(self, name):
        return getattr(pin, name)


def fresh(name: str):
    """A robot loaded anew: its bounds cache is empty (the cache holds robots weakly)."""
    return load_robot(name)


def timed(name: str, work) -> tuple[float, object]:
    """Best of 3 wall time of ``work(robot)`` on a fresh robot each time [s], and its result."""
    best, result = float("inf"), None
    for _ in range(3):
        robot = fresh(name)
        start = time.perf_counter()
        result = work(robot)
        best = min(best, time.perf_counter() - start)
    return best, result


def crba_calls(robot, samples: int | None) -> int:
    counter = _CountingCrba()
    bounds.pin = counter
    try:
        bounds.estimate_inertia_bounds(robot, samples=samples)
    finally:
        bounds.pin = pin
    return counter.calls


def crba_floor(robot, calls: int) -> float:
    """Time of ``calls`` bare CRBA calls at random configurations [s]."""
    rng = np.random.default_rng(0)
    lower, upper = bounds.sampling_box(robot)
    configs = robot.configuration(rng.uniform(lower, upper, (calls, robot.nv)))
    model, data = robot.model, robot.data

    def loop():
        for config in configs:
            pin.crba(model, data, config)

    return best_of(loop)


def main(cases: list[tuple[str, int | None]]) -> None:
    rows = []
    for name, samples in cases:
        inertia, found = timed(name, lambda r, s=samples: bounds.estimate_inertia_bounds(r, s))
        pass_samples = samples or bounds.DEFAULT_SAMPLES
        uncertainty, _ = timed(
            name,
            lambda r, g=found.sigma, s=pass_samples: bounds.estimate_uncertainty_bounds(
                r, g, 2.9, s
            ),
        )
        robot = fresh(name)
        calls = crba_calls(robot, samples)
        floor = crba_floor(robot, calls)
        how = (
            f"converged: {found.rounds} rounds, {found.samples} points, "
            f"change {max(found.last_change):.1e}"
            if samples is None
            else str(samples)
        )
        rows.append(
            [
                name,
                robot.nv,
                how,
                f"{inertia * 1e3:.0f}",
                calls,
                f"{floor * 1e3:.0f}",
                f"{inertia / floor:.1f}x",
                f"{uncertainty * 1e3:.0f}",
                f"{(inertia + uncertainty) * 1e3:.0f}",
            ]
        )
    print(f"sfsmc bound: wall time [ms], best of 3 (pinocchio {pin.__version__})")
    print(
        table(
            [
                "robot",
                "nv",
                "samples",
                "inertia ms",
                "CRBA calls",
                "CRBA floor ms",
                "vs floor",
                "uncertainty ms",
                "total ms",
            ],
            rows,
        )
    )


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    main(
        [("paper_2dof", None), ("ur5", None), ("panda", None)]
        + ([] if quick else [("paper_2dof", 4096), ("ur5", 4096), ("panda", 4096)])
        + ([] if quick else [("panda", 20000)])
    )
