"""Chunks: consecutive runs on one plant draw, the worker's context and the chunk runner.

The local pool spawns its workers, which import :func:`run_chunk` (and unpickle
:class:`CampaignContext` and :class:`Chunk`) from this module by its path.
"""

from __future__ import annotations

import json
import os
import socket
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Per-run arrays of a chunk result (and of runs.npz), besides ``runs``.
RUN_FIELDS = (
    "settling_time_delta",
    "settling_time_tolerance",
    "reaching_time",
    "max_abs_error",
    "final_abs_error",
    "max_abs_torque",
    "saturated_fraction",
    "over_effort",
    "diverged",
    "diverged_at",
    "divergence",
    "velocity_error_rms",
    "velocity_error_max",
    "unplanned",
    "initial_abs_error",
    "limit_excursion",
)


@dataclass(frozen=True)
class CampaignContext:
    """What a worker needs to rebuild the closed loop: plain values only (picklable, hashable).

    The plan is shipped as what rebuilds it (:attr:`sfsmc.cases.plan.Plan.rebuild`, as JSON) and
    the design (gains with a0, a1, K1, K2, rho_w fixed, sigma, m0, form) as its values, made
    once by the caller, so workers never re-estimate bounds and all run the same controller.
    """

    plan: str  # JSON of Plan.rebuild
    case: str
    law: str  # JSON of Design.law_values(): gains (every one set), form, sigma, m0, ...
    dt: float
    substeps: int
    duration: float
    effort_limits: bool
    delta: float
    tolerance: float
    s_tolerance: float
    backend: str = "auto"


@dataclass(frozen=True)
class Chunk:
    """Consecutive runs on one plant draw: global run indices, their initial states, the draw."""

    index: int
    draw: int
    mass_factor: float
    runs: np.ndarray
    q0: np.ndarray
    v0: np.ndarray
    reference_start: np.ndarray | None = None  # each run's quintic (B, n), or None: the plan's
    reference_goal: np.ndarray | None = None
    plant: str = ""  # JSON of the draw's [plant] table; "": the plan's own


def make_chunks(
    q0: np.ndarray,
    v0: np.ndarray,
    factors: np.ndarray,
    chunk_size: int,
    references: tuple[np.ndarray, np.ndarray] | None = None,
    plants: list[str] | None = None,
) -> list[Chunk]:
    """Run r = draw * N + i is initial state i on plant draw ``draw`` (its mass factor, and
    with ``plants`` its [plant] table as JSON); chunks never mix draws."""
    count, chunks = len(q0), []
    for draw, factor in enumerate(factors):
        for start in range(0, count, chunk_size):
            stop = min(start + chunk_size, count)
            chunks.append(
                Chunk(
                    index=len(chunks),
                    draw=draw,
                    mass_factor=float(factor),
                    runs=np.arange(start, stop) + draw * count,
                    q0=q0[start:stop],
                    v0=v0[start:stop],
                    reference_start=None if references is None else references[0][start:stop],
                    reference_goal=None if references is None else references[1][start:stop],
                    plant="" if plants is None else plants[draw],
                )
            )
    return chunks


_LOOPS: dict[CampaignContext, tuple[Any, ...]] = {}


def closed_loop(context: CampaignContext) -> tuple[Any, ...]:
    """(plan, controller, plants by mass factor) of ``context``, built once per process."""
    if context not in _LOOPS:
        from ..cases.plan import rebuild_plan
        from ..control.controllers.sfsmc import SFSMC

        plan = rebuild_plan(json.loads(context.plan))
        controller = SFSMC.from_values(plan.robot, json.loads(context.law))
        _LOOPS.clear()  # one campaign at a time per process
        _LOOPS[context] = (plan, controller, {})
    return _LOOPS[context]


def _references(plan, chunk: Chunk) -> tuple[Any, np.ndarray]:
    """The chunk's references: the plan's, or with ``kind = "online"`` one per run, planned by
    ruckig from the run's first measurement; a start it cannot plan within the joint limits
    (the initial velocity carries the joint out before it can brake) holds that start instead,
    and is flagged in ``unplanned``."""
    from ..exceptions import ScenarioError
    from ..simulation.references import Quintic

    unplanned = np.zeros(len(chunk.runs), dtype=bool)
    if chunk.reference_start is not None:  # each run's own quintic
        duration, t0 = plan.reference.duration, plan.reference.t0
        return [
            Quintic(start=a, goal=b, duration=duration, t0=t0)
            for a, b in zip(chunk.reference_start, chunk.reference_goal, strict=True)
        ], unplanned
    if plan.online is None:
        return plan.reference, unplanned
    references = []
    for b, run in enumerate(chunk.runs):
        try:
            references.append(plan.reference_from(chunk.q0[b], chunk.v0[b], int(run)))
        except ScenarioError:
            unplanned[b] = True
            references.append(Quintic(start=chunk.q0[b], goal=chunk.q0[b], duration=1.0))
    return references, unplanned


def run_chunk(context: CampaignContext, chunk: Chunk) -> dict[str, np.ndarray]:
    """Simulate one chunk as one batch; the per-run indices of :class:`BatchResult`.

    Pure in its arguments: the same chunk gives the same arrays on any worker.
    """
    from ..simulation.batch import scale_model_masses, simulate_batch

    start = time.perf_counter()
    plan, controller, plants = closed_loop(context)
    robot = plan.robot
    if chunk.mass_factor not in plants:
        plants[chunk.mass_factor] = (
            robot.model
            if chunk.mass_factor == 1.0
            else scale_model_masses(robot.model, chunk.mass_factor)
        )
    references, unplanned = _references(plan, chunk)
    plant = plan.plant_settings
    if chunk.plant:
        from ..plant_settings import PlantSettings

        plant = PlantSettings.from_mapping(json.loads(chunk.plant), "plant draw")
    result = simulate_batch(
        robot,
        controller,
        references,
        plan.disturbance,
        chunk.q0,
        chunk.v0,
        plants=plants[chunk.mass_factor],
        dt=context.dt,
        substeps=context.substeps,
        duration=context.duration,
        effort_limits=context.effort_limits,
        delta=context.delta,
        tolerance=context.tolerance,
        s_tolerance=context.s_tolerance,
        backend=context.backend,
        sensing=plan.sensing,
        first_run=int(chunk.runs[0]),
        plant=plant,
        mass_factor=chunk.mass_factor,
    )
    out = {"runs": chunk.runs}
    for name in RUN_FIELDS:
        out[name] = unplanned if name == "unplanned" else np.asarray(getattr(result, name))
    out["wall_time"] = np.array(time.perf_counter() - start)
    out["worker"] = np.array(f"{socket.gethostname()}:{os.getpid()}")
    return out
