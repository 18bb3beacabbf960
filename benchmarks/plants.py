"""The law on plants that are not its model: friction, a payload, an actuator lag, and MuJoCo.

For UR5, Panda and Z1, five plants (``[plant]``, never seen by the law's nominal model or the
design's bounds) on each engine:

- nominal: the URDF's rigid bodies;
- friction: Coulomb friction at 5 % of each joint's effort limit plus 0.5 N m s/rad viscous;
- payload: 1 kg, 0.1 m beyond the flange (UR5's ``tool0``, Panda's ``panda_link8``, Z1's
  ``link06``, along the flange's axis);
- lag: a first-order actuator of 2 ms;
- all: the three together.

Per cell: ``sfsmc certify ROBOT --initial-states 50 --duration 6 --plant ...`` (starts anywhere
in the joint limits, velocities up to the URDF limits; diverged runs, the worst settling time
to delta against the T_max the design prints, the peak |tau| / effort), then the default case (10 s,
``sfsmc track ROBOT --plant ...``: its final |e|, its chattering against the floor), and the
plant's cost per sample (the plant step alone replaying the default case's torques, timed
after every campaign, best of 3; the nominal Pinocchio cell is the rigid-body floor).
``design`` says what the design did about the plant (a time-delay-estimate filter for the lag,
:mod:`sfsmc.control.actuator_lag`).

Run: ``python benchmarks/plants.py`` (about 30 minutes on 2 cores; ``--quick``: UR5, 4 starts,
2 s, to check that it runs).
"""

from __future__ import annotations

import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from _common import table

from sfsmc.campaign.certify import certify
from sfsmc.cases.case import design_case, simulate_case
from sfsmc.cases.plan import build_plan
from sfsmc.control.sampled_loop import format_filters
from sfsmc.simulation.loop import integrator_for, prepare_loop, resolve_plant

ROBOTS = ("ur5", "panda", "z1")

#: The flange of each arm and the payload 0.1 m beyond it, along the flange's axis.
FLANGES = {
    "ur5": "payload_link=tool0,payload_offset=[0,0,0.1]",
    "panda": "payload_link=panda_link8,payload_offset=[0,0,0.1]",
    "z1": "payload_link=link06,payload_offset=[0.1,0,0]",
}


def plants(name: str, effort: np.ndarray) -> dict[str, str]:
    """The five plants of the table as ``--plant`` texts."""
    coulomb = "[" + ",".join(f"{0.05 * e:.6g}" for e in effort) + "]"
    friction = f"coulomb_friction={coulomb},viscous_friction=0.5"
    payload = f"payload=1,{FLANGES[name]}"
    lag = "actuator_lag=0.002"
    return {
        "nominal": "",
        "friction": friction,
        "payload": payload,
        "lag 2 ms": lag,
        "all": f"{friction},{payload},{lag}",
    }


def plant_cost(plan, result) -> float:
    """Microseconds a sample of the plant step alone, replaying the run's torques."""
    sim = plan.simulation
    grid = prepare_loop(
        plan.robot,
        plan.reference,
        plan.disturbance,
        dt=sim.dt,
        substeps=sim.substeps,
        duration=sim.duration,
    )
    stepper = integrator_for(plan.robot, grid, resolve_plant(plan.robot, plan.plant_settings))
    q, v = stepper.q, stepper.v
    steps = min(grid.steps, 3000)
    best = np.inf
    for _ in range(3):
        q[...], v[...] = result.q[0], result.v[0]
        start = time.perf_counter()
        for k in range(steps):
            stepper.advance(k, q, v, result.tau[k])
        best = min(best, time.perf_counter() - start)
    return best / steps * 1e6


def cell(name: str, label: str, spec: str, engine: str, starts: int, duration: float, folder):
    text = ",".join(p for p in (f"engine={engine}", spec) if p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = build_plan(name, plant=text)
        case = plan.cases[0]
        law = design_case(plan, case)
        report = certify(
            name,
            initial_states=starts,
            duration=duration,
            plant=text,
            out=folder / f"{name}-{label.replace(' ', '')}-{engine}",
            workers=2,
        )
        result, metrics = simulate_case(
            plan, law.controller(), case.q0, case.v0, delta=case.gains.delta
        )
    s = report.summary
    settle = s["worst_settling_time"]
    ratio = max([r for r in s["peak_effort_ratio"] if r is not None] + [0.0])
    ratio = max(ratio, max(metrics.peak_effort_ratio))
    chatter = int(np.argmax(metrics.chattering))
    return [
        name,
        label,
        engine,
        f"{s['diverged']}/{s['runs']}",
        f"{'never' if settle is None else f'{settle:.2f}'} / {law.t_max:.2f}",
        f"{max(metrics.final_abs_error):.2g}",
        f"{metrics.chattering[chatter]:.3g} ({metrics.chattering_floor[chatter]:.2g})",
        f"{ratio:.2f}",
        (plan, result),  # the plant's cost is timed once every campaign is over
        (
            f"tde filter {format_filters(law.tde_filter)}, step {law.step:g}"
            if max(law.tde_filter) > 0 or law.step < 1
            else "-"
        ),
    ]


def main(quick: bool = False) -> None:
    robots = ("ur5",) if quick else ROBOTS
    starts, duration = (4, 2.0) if quick else (50, 6.0)
    rows = []
    with tempfile.TemporaryDirectory() as work:
        folder = Path(work)
        for name in robots:
            effort = build_plan(name, duration=0.1).robot.effort_limit
            for label, spec in plants(name, effort).items():
                for engine in ("pinocchio", "mujoco"):
                    rows.append(cell(name, label, spec, engine, starts, duration, folder))
                    print("  ".join(map(str, rows[-1][:8])), file=sys.stderr, flush=True)
    for row in rows:  # on a machine no campaign shares any more: best of 3
        row[8] = f"{plant_cost(*row[8]):.0f}"
        print("  ".join(row), file=sys.stderr, flush=True)
    print(
        f"The law on plants it does not model: {starts} starts anywhere in the limits "
        f"(velocities up to the URDF limits, {duration:g} s), then the default case (10 s at "
        "1 kHz, 2 RK4 substeps)"
    )
    print(
        table(
            [
                "robot",
                "plant",
                "engine",
                "diverged",
                "worst to delta / T_max [s]",
                "final |e| [rad]",
                "chattering (floor) [N m]",
                "peak |tau|/effort",
                "plant us/sample",
                "design",
            ],
            rows,
        )
    )
    print(
        "friction: Coulomb 5 % of each effort limit + 0.5 N m s/rad viscous; payload: 1 kg 0.1 m "
        "beyond the flange; lag: first-order actuator, 2 ms; all: the three together. final |e| "
        "and chattering: the default case; peak |tau|/effort: the starts and the default case."
    )


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
