"""Cost of the sensing chain per control sample, against the closed-loop step it adds to.

For each velocity estimator, the microseconds of one ``Sensor.measure`` call under the issue's
realistic sensor (2^20 counts per turn, 5e-5 rad noise, one sample of delay), for one Panda run (n =
7) and a batch of 100 runs (100, 7); beside them, the closed-loop step of the same shape (the
default case's implicit SFSMC and RK4 substeps on ABA, :func:`sfsmc.simulation.loop.simulate` and
:func:`sfsmc.simulation.batch.simulate_batch`), measured in the same process so that the ratio holds
on a loaded machine: each share is taken within one round of the step and every estimator, and
the median over 7 rounds is printed (medians of the costs beside). The issue's budget: sensing
at most 10 % of a step.

Run: ``python benchmarks/sensing.py`` (``--quick`` for fewer calls).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import pinocchio as pin
from _common import best_of, table

from sfsmc.cases.case import design_case
from sfsmc.cases.plan import build_plan
from sfsmc.model.robot import load_robot
from sfsmc.simulation.batch import simulate_batch
from sfsmc.simulation.loop import nominal_acceleration, nominal_plant_step, simulate
from sfsmc.simulation.sensing import NOISE_BLOCK, VELOCITY_ESTIMATORS, SensingSettings, Sensor

RUNS = 100
REALISTIC = {"position_resolution": 2 * math.pi / 2**20, "position_noise": 5e-5, "delay": 1}
EXTRA = {"filtered": {"filter_cutoff": 50.0}, "differentiator": {"differentiator_gain": 1e6}}
PANDA = load_robot("panda")


def measure_us(settings: SensingSettings, shape: tuple[int, ...], calls: int) -> float:
    """Best of 5 mean cost of ``calls`` samples after an (untimed) reset, as the loop runs
    them: a batch's through ``Sensor.measure``; one run's first sample measured, then every
    later one's encoder, estimate and delay line in one compiled call on the loop's arrays
    (``Sensor.bind_run``: numba's ``sample_run``, the observer's C call). The observer runs
    Panda's nominal forward dynamics (one ABA per state and sample) on a torque."""
    runs = None if len(shape) == 1 else shape[0]
    observer = settings.velocity == "observer"
    acceleration = nominal_acceleration(PANDA) if observer else None
    compiled = nominal_plant_step(PANDA) if observer else None  # one run's sample in C, as shipped
    sensor = Sensor(
        settings, 1e-3, shape[-1], runs=runs, acceleration=acceleration, observer_plant=compiled
    )
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, size=(calls, *shape))
    v = rng.uniform(-1, 1, size=(calls, *shape))
    tau = rng.uniform(-1, 1, size=shape)
    best = math.inf
    for _ in range(5):
        sensor.reset(q[0], v[0])  # builds the generators: once per run, not per sample
        sample = None
        if runs is None and not settings.is_identity:  # the loop's path: row 0, then bound
            true, speed, torques = q[0].copy(), v[0].copy(), np.tile(tau, (calls + 1, 1))
            seen = np.zeros((2, calls + 1, *shape))
            seen[0, 0], seen[1, 0] = sensor.measure(true, speed)
            sample = sensor.bind_run(true, speed, torques, seen)
        start = time.perf_counter()
        if sample is not None:
            for k in range(1, calls + 1):
                sample(k)
        else:
            for k in range(calls):
                sensor.measure(q[k], v[k], tau)
        best = min(best, time.perf_counter() - start)
    return best / calls * 1e6


def aba_us(calls: int) -> float:
    """The floor of a model-based estimate: one Pinocchio ABA of Panda's nominal model from
    Python [us], best of 5."""
    model = PANDA.nominal_model
    data, q, v, tau = model.createData(), pin.neutral(model), np.zeros(model.nv), np.ones(model.nv)
    return best_of(lambda: [pin.aba(model, data, q, v, tau) for _ in range(calls)], 5) / calls * 1e6


def step_timer(batch: bool, duration: float):
    """A function timing the default case's closed-loop step (the implicit law as ``sfsmc track
    panda`` runs it, with the true state) [us], best of 3; the plan and the law built once."""
    plan = build_plan("panda", samples=512, duration=duration)
    robot, case = plan.robot, plan.cases[0]
    controller = design_case(plan, case).controller()
    sim = plan.simulation
    options = {
        "dt": sim.dt,
        "substeps": sim.substeps,
        "duration": duration,
        "effort_limits": sim.effort_limits,
    }
    steps = round(duration / sim.dt) + 1
    if batch:
        q0 = np.repeat(case.q0[None], RUNS, axis=0)

        def run():
            simulate_batch(robot, controller, plan.reference, plan.disturbance, q0, **options)
    else:

        def run():
            simulate(robot, controller, plan.reference, plan.disturbance, case.q0, **options)

    return lambda: best_of(run, repeat=3) / steps * 1e6


def cost_table(quick: bool) -> str:
    """Per shape, ``rounds`` rounds of the step and then every estimator, each share taken
    within its round and the median over the rounds printed: on a machine whose speed drifts
    (this 2-core one's did by 2x within minutes) a share of two timings far apart in time is
    not a share."""
    calls = NOISE_BLOCK if quick else 4 * NOISE_BLOCK  # whole noise blocks: refills amortized
    duration = 0.2 if quick else 0.5
    rounds = 3 if quick else 7
    kinds = [SensingSettings()] + [  # the true state (today's path), then each estimator
        SensingSettings(velocity=v, **REALISTIC, **EXTRA.get(v, {})) for v in VELOCITY_ESTIMATORS
    ]
    rows = []
    for shape, batch in (((7,), False), ((RUNS, 7), True)):
        timer = step_timer(batch, duration)
        steps, costs, floors = [], [[] for _ in kinds], []
        for _ in range(rounds):
            steps.append(timer())
            for cost, settings in zip(costs, kinds, strict=True):
                cost.append(measure_us(settings, shape, calls))
            if not batch:  # a batch's observer is one abaInParallel: no per-run Python floor
                floors.append(aba_us(calls))
        cells = []
        for cost in [*costs, floors]:
            if not cost:
                cells.append("-")
                continue
            share = float(np.median(np.divide(cost, steps)))
            cells.append(f"{np.median(cost):.2f} ({100 * share:.1f} %)")
        rows.append([f"{shape}", f"{np.median(steps):.0f}", *cells])
    headers = [
        "shape",
        "step us",
        "true state us",
        *[f"{v} us" for v in VELOCITY_ESTIMATORS],
        "floor: Pinocchio ABA us",
    ]
    return table(headers, rows)


def numpy_add_us() -> float:
    """One ``a + a`` on 7 floats [us]: how loaded the machine is (about 0.4 us when idle)."""
    a = np.ones(7)
    return best_of(lambda: [a + a for _ in range(20000)], repeat=5) / 20000 * 1e6


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    print(
        "Sensor.measure per call, microseconds (share of a closed-loop step); realistic sensor:"
        " 2^20 counts/turn, 5e-5 rad noise, 1 sample delay; Panda, best of 5, median of 7 rounds"
    )
    print(cost_table(quick))
    print(f"(load gauge: a numpy add of 7 floats took {numpy_add_us():.2f} us)")
