"""Cost of ``sfsmc track``: the controller per step, and whole closed-loop runs.

Two tables, each with the Pinocchio floor beside it:

1. microseconds per control step of SFSMC (both forms) against one bare RNEA call of the
   same model (what the paper's form needs at the least);
2. the real-time factor (simulated / wall time) of a 10 s run at 1 kHz with 4 RK4 substeps
   (160,000 ABA calls) against the time of those ABA calls alone.

Run: ``python benchmarks/track.py`` (``--quick`` for a 1 s run).
"""

from __future__ import annotations

import sys
import time

import numpy as np
import pinocchio as pin
from _common import best_of, table

from sfsmc.design import design
from sfsmc.loop import simulate
from sfsmc.plan import build_plan

ROBOTS = ("paper_2dof", "ur5", "panda")


def per_call_us(function, calls: int = 2000) -> float:
    return best_of(lambda: [function() for _ in range(calls)]) / calls * 1e6


def controller_table() -> str:
    rows = []
    for name in ROBOTS:
        plan = build_plan(name)
        robot, case = plan.robot, plan.cases[0]
        q, v = case.q0, np.full(robot.nv, 0.1)
        reference = tuple(np.asarray(x) for x in plan.reference.evaluate(0.5))
        config = robot.configuration(q)
        zero = np.zeros(robot.nv)
        rnea = per_call_us(
            lambda r=robot, c=config, v=v, z=zero: pin.rnea(r.model, r.data, c, v, z)
        )
        row = [name, robot.nv, f"{rnea:.1f}"]
        for form in ("paper", "inertia_shaped"):
            controller = design(robot, case.gains, form=form, samples=512).controller()
            step = lambda c=controller, q=q, v=v, ref=reference: c(0.5, q, v, ref)  # noqa: E731
            row.append(f"{per_call_us(step):.1f}")
        rows.append(row)
    return table(["robot", "nv", "RNEA us", "SFSMC paper us", "SFSMC shaped us"], rows)


def run_table(duration: float) -> str:
    rows = []
    for name in ROBOTS:
        plan = build_plan(name)
        robot, case = plan.robot, plan.cases[0]
        controller = design(robot, case.gains, form="auto", samples=512).controller()
        start = time.perf_counter()
        simulate(robot, controller, plan.reference, plan.disturbance, case.q0, duration=duration)
        wall = time.perf_counter() - start
        calls = round(duration / 1e-3) * 4 * 4  # samples x substeps x RK4 stages
        rng = np.random.default_rng(0)
        configs = robot.configuration(rng.uniform(robot.lower, robot.upper, (1000, robot.nv)))
        velocity, torque = np.full(robot.nv, 0.1), np.zeros(robot.nv)

        def aba_block(r=robot, cs=configs, v=velocity, t=torque):
            for c in cs:
                pin.aba(r.model, r.data, c, v, t)

        aba = best_of(aba_block) / len(configs) * calls
        rows.append(
            [
                name,
                robot.nv,
                f"{duration:g}",
                calls,
                f"{wall:.2f}",
                f"{duration / wall:.2f}",
                f"{aba:.2f}",
                f"{duration / aba:.1f}",
                f"{wall / aba:.1f}x",
            ]
        )
    return table(
        [
            "robot",
            "nv",
            "sim s",
            "ABA calls",
            "wall s",
            "real-time x",
            "ABA-only s",
            "ABA-only real-time x",
            "wall / ABA",
        ],
        rows,
    )


if __name__ == "__main__":
    duration = 1.0 if "--quick" in sys.argv else 10.0
    print(f"Controller alone, microseconds per step (best of 3; pinocchio {pin.__version__})")
    print(controller_table())
    print()
    print(f"Closed loop, {duration:g} s at 1 kHz, 4 RK4 substeps on ABA")
    print(run_table(duration))
