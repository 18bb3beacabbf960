"""Time of ``sfsmc bound`` against the raw cost of the Pinocchio calls it makes.

For each robot: the wall time of the inertia search (sampling + refinement) and of the
uncertainty estimate, the number of CRBA calls the inertia search made, and the time those
calls alone take in a bare Python loop (the Pinocchio floor). Run: ``python benchmarks/bound.py``.
"""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin
from _common import best_of, table

from sfsmc import bounds
from sfsmc.robot import load_robot


class _CountingCrba:
    """Stands in for the pinocchio module inside sfsmc.bounds and counts CRBA calls."""

    def __init__(self) -> None:
        self.calls = 0

    def crba(self, *args):
        self.calls += 1
        return pin.crba(*args)

    def __getattr__(self, name):
        return getattr(pin, name)


def crba_calls(robot, samples: int) -> int:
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


def main(cases: list[tuple[str, int]]) -> None:
    rows = []
    for name, samples in cases:
        robot = load_robot(name)
        inertia = best_of(lambda r=robot, s=samples: bounds.estimate_inertia_bounds(r, s))
        sigma = bounds.estimate_inertia_bounds(robot, samples).sigma
        uncertainty = best_of(
            lambda r=robot, s=samples, g=sigma: bounds.estimate_uncertainty_bounds(r, g, 2.9, s)
        )
        calls = crba_calls(robot, samples)
        floor = crba_floor(robot, calls)
        rows.append(
            [
                name,
                robot.nv,
                samples,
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
        [("paper_2dof", 4096), ("ur5", 4096), ("panda", 4096)]
        + ([] if quick else [("panda", 20000)])
    )
