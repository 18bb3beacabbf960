"""Cost of ``sfsmc track``: one closed-loop step against the bare Pinocchio calls it makes.

For each robot's default case (a bare robot name: the implicit law in the inertia-shaped form), a 2
s run at 1 kHz is timed, and so are the Pinocchio calls of the same steps made bare from a Python
loop at the run's own states: one ABA per RK4 stage (4 per substep, 2 substeps by default), the RNEA
and, for the inertia-shaped form, the nominal CRBA (the implicit law's M_hat) or Coriolis matrix
(the explicit law's). The ratio ``step / bare`` is what sfsmc adds around Pinocchio (the law, the
integrator's arithmetic, the loop's bookkeeping). The step runs the compiled plant step
(:mod:`sfsmc.simulation.plant_step`: the sample's RK4 with its ABA calls made from C++); ``Python
step`` is the same run on the Python integrator (``SFSMC_NATIVE=0``), for what the compiled step
buys. Each timing is the best of :data:`REPEATS`, the three interleaved: this VM's speed drifts by
25 % between runs.

A second table measures the integrator: the largest |q - q_ref| over a 10 s run, for 1, 2, 4
and 8 RK4 substeps against 16, on each robot's default case.

Run: ``python benchmarks/track.py`` (``--quick`` for a 0.5 s run and no substeps table).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np
import pinocchio as pin
from _common import table

from sfsmc.cases.case import design_case
from sfsmc.cases.plan import build_plan
from sfsmc.model.robot import load_robot
from sfsmc.settings import DEFAULT_SUBSTEPS
from sfsmc.simulation.loop import simulate
from sfsmc.simulation.plant_step import native_plant

ROBOTS = ("paper_2dof", "ur5", "panda")

#: Timings per robot; each figure is the best, the runs interleaved.
REPEATS = 5


def _case(name: str, duration: float):
    plan = build_plan(name, duration=duration, samples=1024)
    case = plan.cases[0]
    design = design_case(plan, case)
    return plan, case, design


def _run(plan, case, design, substeps: int | None = None):
    sim = plan.simulation
    return simulate(
        plan.robot,
        design.controller(),
        plan.reference,
        plan.disturbance,
        case.q0,
        case.v0,
        dt=sim.dt,
        substeps=substeps or sim.substeps,
        duration=sim.duration,
    )


def _bare_calls(plan, design, result, substeps: int) -> float:
    """Wall time of the run's Pinocchio calls made bare from Python [s]."""
    robot = plan.robot
    model, data = robot.model, robot.data
    nominal, nominal_data = robot.nominal_model, robot.nominal_data
    configs = robot.configuration(result.q)
    shaped = design.form == "inertia_shaped"
    implicit = design.discretization == "implicit"  # its shaped form needs M_hat, not C_hat
    stages = 4 * substeps
    start = time.perf_counter()
    for config, v, tau, a in zip(configs, result.v, result.tau, result.a_d, strict=True):
        for _ in range(stages):
            pin.aba(model, data, config, v, tau)
        pin.rnea(nominal, nominal_data, config, v, a)
        if shaped and implicit:
            pin.crba(nominal, nominal_data, config)
        elif shaped:
            pin.computeCoriolisMatrix(nominal, nominal_data, config, v)
    return time.perf_counter() - start


def _timed_run(plan, case, design, compiled: bool) -> tuple[float, object]:
    """Wall time of one run [s], with the compiled plant step or the Python integrator."""
    before = os.environ.get("SFSMC_NATIVE")
    os.environ["SFSMC_NATIVE"] = "1" if compiled else "0"
    try:
        start = time.perf_counter()
        result = _run(plan, case, design)
        return time.perf_counter() - start, result
    finally:
        if before is None:
            del os.environ["SFSMC_NATIVE"]
        else:
            os.environ["SFSMC_NATIVE"] = before


def step_table(duration: float, repeats: int = REPEATS) -> str:
    rows = []
    for name in ROBOTS:
        plan, case, design = _case(name, duration)
        for compiled in (True, False):  # compile the kernels (and the step), warm the caches
            _timed_run(plan, case, design, compiled)
        walls, pythons, bares = [], [], []
        for _ in range(repeats):  # interleaved, so a slow spell of the machine hits all three
            wall, result = _timed_run(plan, case, design, compiled=True)
            walls.append(wall)
            pythons.append(_timed_run(plan, case, design, compiled=False)[0])
            bares.append(_bare_calls(plan, design, result, plan.simulation.substeps))
        steps = len(result.t)
        wall, python = min(walls) / steps * 1e6, min(pythons) / steps * 1e6
        bare = min(bares) / steps * 1e6
        shaped = design.form == "inertia_shaped"
        extra = "" if not shaped else " + CRBA" if design.discretization == "implicit" else " + C"
        calls = f"{4 * plan.simulation.substeps} ABA + RNEA{extra}"
        rows.append(
            [
                name,
                plan.robot.nv,
                design.form,
                calls,
                f"{wall:.1f}",
                f"{python:.1f}",
                f"{bare:.1f}",
                f"{wall / bare:.2f}x",
                f"{python / bare:.2f}x",
                f"{duration / (min(walls)):.1f}",
            ]
        )
    return table(
        [
            "robot",
            "nv",
            "form",
            "Pinocchio calls a step",
            "step us",
            "Python step us",
            "bare calls us",
            "step / bare",
            "Python step / bare",
            "real-time x",
        ],
        rows,
    )


def substeps_table() -> str:
    rows = []
    for name in ROBOTS:
        plan, case, design = _case(name, 10.0)
        reference = _run(plan, case, design, substeps=16)
        row = [name, plan.robot.nv]
        for substeps in (1, 2, 4, 8):
            result = _run(plan, case, design, substeps=substeps)
            row.append(f"{np.abs(result.q - reference.q).max():.1e}")
        rows.append(row)
    return table(["robot", "nv", "1 substep", "2", "4", "8"], rows)


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    duration = 0.5 if quick else 2.0
    robot = load_robot("paper_2dof")
    if native_plant(robot.model, robot.configuration) is None:
        sys.exit("the compiled plant step is unavailable here (see the warning): nothing to time")
    print(
        f"One closed-loop step of a bare robot name's default case, {duration:g} s at 1 kHz, "
        f"{DEFAULT_SUBSTEPS} RK4 substeps (best of {REPEATS}; pinocchio {pin.__version__})"
    )
    print(step_table(duration))
    if not quick:
        print()
        print("max |q - q(16 substeps)| [rad] over a 10 s run, default case")
        print(substeps_table())
