"""Throughput of ``sfsmc certify``: batched closed loops against one-at-a-time ``simulate()``.

For paper_2dof, UR5 and Panda (each robot's default case of ``sfsmc track``, ``form = auto``),
runs per second of the same closed loops (dt = 1 ms, ``DEFAULT_SUBSTEPS`` RK4 substeps as
``certify`` runs, initial states within 0.2 rad of the start; the simulate() runs use the compiled
plant step, the batches ``Integrator`` around their ABA calls):

* ``simulate()``: one run at a time, in one process, and in a pool of 2 processes;
* ``batch``: :func:`sfsmc.simulation.batch.simulate_batch` on B runs, with one ``pin.aba`` call per
  run
  (``loop``), with ``abaInParallel`` on 1 thread and on 2 threads, and 2 processes each running
  one batch (what ``certify`` does on 2 cores);
* ``ABA floor``: the ABA calls alone that the same work needs (4 per substep, run and sample),
  timed as a ``pin.aba`` loop and as ``abaInParallel`` on 1 thread: no controller, no integrator.

Run: ``python benchmarks/certify.py`` (``--quick`` for shorter runs).
"""

from __future__ import annotations

import concurrent.futures
import sys
import time

import numpy as np
import pinocchio as pin
from _common import best_of, table

from sfsmc.settings import DEFAULT_SUBSTEPS

ROBOTS = ("paper_2dof", "ur5", "panda")
BATCH = 100

#: RK4 substeps of every run: what certify runs for a bare robot name.
SUBSTEPS = DEFAULT_SUBSTEPS


def _setup(name: str):
    from sfsmc.cases.case import design_case
    from sfsmc.cases.plan import build_plan

    plan = build_plan(name)
    case = plan.cases[0]
    info = design_case(plan, case)
    controller = info.controller()
    rng = np.random.default_rng(0)  # near the start: far from it the real arms diverge at 1 kHz
    q0 = case.q0 + rng.uniform(-0.2, 0.2, (BATCH, plan.robot.nv))
    v0 = rng.uniform(-0.5, 0.5, (BATCH, plan.robot.nv))
    return plan, controller, info, q0, v0


_CACHE: dict[str, tuple] = {}


def _cached(name: str):
    if name not in _CACHE:
        _CACHE[name] = _setup(name)
    return _CACHE[name]


def one_at_a_time(name: str, count: int, duration: float) -> float:
    """Wall time of ``count`` simulate() runs [s] (in the calling process)."""
    from sfsmc.simulation.loop import simulate

    plan, controller, _, q0, v0 = _cached(name)
    start = time.perf_counter()
    for b in range(count):
        simulate(
            plan.robot,
            controller,
            plan.reference,
            plan.disturbance,
            q0[b],
            v0[b],
            substeps=SUBSTEPS,
            duration=duration,
        )
    return time.perf_counter() - start


def batched(name: str, duration: float, backend: str = "auto", threads: int = 1) -> float:
    """Wall time of one batch of BATCH runs [s] (in the calling process)."""
    from sfsmc.simulation.batch import simulate_batch

    plan, controller, _, q0, v0 = _cached(name)
    start = time.perf_counter()
    simulate_batch(
        plan.robot,
        controller,
        plan.reference,
        plan.disturbance,
        q0,
        v0,
        substeps=SUBSTEPS,
        duration=duration,
        backend=backend,
        threads=threads,
    )
    return time.perf_counter() - start


def in_processes(pool, function, name: str, *args) -> float:
    """Wall time of ``function(name, *args)`` on 2 warm worker processes at once [s]."""
    list(pool.map(_warm, [name] * 4))
    start = time.perf_counter()
    list(pool.map(function, [name, name], *([a, a] for a in args)))
    return time.perf_counter() - start


def _warm(name: str) -> None:
    """Set up ``name`` in a worker and load what its first run would (compiled code)."""
    _cached(name)
    one_at_a_time(name, 1, 0.01)
    batched(name, 0.01)


def aba_floor(name: str, runs: int, duration: float) -> tuple[float, float]:
    """Seconds of the ABA calls alone of ``runs`` runs: (pin.aba loop, abaInParallel 1 thread)."""
    plan, *_ = _cached(name)
    robot = plan.robot
    rng = np.random.default_rng(1)
    configs = robot.configuration(rng.uniform(robot.lower, robot.upper, (BATCH, robot.nv)))
    v, tau = rng.normal(size=(BATCH, robot.nv)), rng.normal(size=(BATCH, robot.nv))
    data, pool = robot.model.createData(), pin.ModelPool(robot.model, 1)

    def loop():
        for b in range(BATCH):
            pin.aba(robot.model, data, configs[b], v[b], tau[b])

    def parallel():
        pin.abaInParallel(1, pool, configs.T, v.T, tau.T)

    calls = runs * round(duration / 1e-3) * 4 * SUBSTEPS  # samples x substeps x 4 RK4 stages
    per_call = [best_of(f, repeat=5) / BATCH for f in (loop, parallel)]
    return per_call[0] * calls, per_call[1] * calls


def main(quick: bool = False) -> None:
    import multiprocessing

    duration = 0.2 if quick else 0.5
    single_runs = 2 if quick else 4
    rows = []
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=context) as pool:
        for name in ROBOTS:
            plan, _, info, *_ = _cached(name)
            one_at_a_time(name, 1, 0.01)  # load the compiled kernels and step: not timed
            batched(name, 0.01)
            single = single_runs / one_at_a_time(name, single_runs, duration)
            single_x2 = (
                2 * single_runs / in_processes(pool, one_at_a_time, name, single_runs, duration)
            )
            loop = BATCH / batched(name, duration, "loop")
            parallel = BATCH / batched(name, duration, "parallel")
            threads2 = BATCH / batched(name, duration, "parallel", 2)
            batch_x2 = 2 * BATCH / in_processes(pool, batched, name, duration)
            floor_loop, floor_parallel = aba_floor(name, BATCH, duration)
            rows.append(
                [
                    name,
                    plan.robot.nv,
                    info.form,
                    f"{duration:g}",
                    f"{single:.1f}",
                    f"{single_x2:.1f}",
                    f"{loop:.1f}",
                    f"{parallel:.1f}",
                    f"{threads2:.1f}",
                    f"{batch_x2:.1f}",
                    f"{BATCH / floor_loop:.1f}",
                    f"{BATCH / floor_parallel:.1f}",
                    f"{parallel / single:.1f}x",
                    f"{(BATCH / floor_parallel) / parallel:.1f}x",
                ]
            )
    print(
        f"sfsmc certify: runs per second, {duration:g} s runs at 1 kHz, {SUBSTEPS} RK4 substeps, "
        f"batch of {BATCH} (pinocchio {pin.__version__})"
    )
    print(
        table(
            [
                "robot",
                "nv",
                "form",
                "sim s",
                "simulate()",
                "simulate() x2 proc",
                "batch loop",
                "batch parallel",
                "batch 2 threads",
                "batch x2 proc",
                "ABA floor loop",
                "ABA floor parallel",
                "batch / simulate",
                "floor / batch",
            ],
            rows,
        )
    )
    print(
        "batch parallel = abaInParallel/rneaInParallel on 1 thread; ABA floor = the "
        f"{4 * SUBSTEPS} ABA calls "
        "per run and sample alone, no controller, no integrator (1 core)."
    )


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
