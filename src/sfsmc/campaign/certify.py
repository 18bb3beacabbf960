""":func:`certify`: design once, sample, run the chunks on an executor, store and report."""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ..control.actuator_lag import check_actuator_lag
from ..exceptions import ScenarioError
from ..plant_settings import DEFAULT_PLANT_RANGE
from ..settings import DEFAULT_CHUNK_SIZE, DEFAULT_MASS_RANGE, DEFAULT_VELOCITY_RANGE, check_seed
from .chunks import CampaignContext, Chunk, make_chunks, run_chunk
from .executors import (
    CONNECT_TIMEOUT,
    MAX_RETRIES,
    LocalPool,
    _run_dask,
    _run_futures,
    connect_dask,
    parse_executor,
)
from .report import CertifyReport, _summary, plot_histogram
from .sampling import (
    _mass_range,
    _plant_range,
    _velocity_range,
    sample_initial_states,
    sample_mass_factors,
    sample_plant_draws,
)
from .storage import _assemble, _chunk_path, _prepare, _read_chunk, _write_chunk
from .worst_case import write_worst_scenario

#: Margin added to the largest of the paper's and the tight T_max for the default duration [s].
DURATION_MARGIN = 0.5


def default_duration(design, dt: float) -> float:
    """Shortest whole number of seconds that covers the law's, the paper's and the tight T_max
    plus a margin."""
    settling = design.settling
    covered = max(design.t_max, settling.T_max, settling.T_max_tight) + DURATION_MARGIN
    return max(float(math.ceil(covered)), dt)


def certify(
    target: str | Path,
    *,
    initial_states: int,
    uncertainty_draws: int = 1,
    seed: int = 0,
    executor: Any = "local",
    workers: int | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    duration: float | None = None,
    velocity_range: float | Sequence[float] = DEFAULT_VELOCITY_RANGE,
    position_range: float | None = None,
    mass_range: Sequence[float] = DEFAULT_MASS_RANGE,
    chunk_size: int | None = None,
    robot_options=None,
    discretization: str | None = None,
    sensing: Mapping[str, Any] | None = None,
    plant: Mapping[str, Any] | str | None = None,
    plant_draws: int = 1,
    plant_range: Sequence[float] = DEFAULT_PLANT_RANGE,
    connect_timeout: float = CONNECT_TIMEOUT,
    retries: int = MAX_RETRIES,
    runner: Callable[[CampaignContext, Chunk], dict] = run_chunk,
    progress: Callable[[int, int], None] | None = None,
) -> CertifyReport:
    """Simulate ``initial_states`` x ``uncertainty_draws`` closed loops and certify T_max.

    Args:
        target: A robot (name, folder or URDF) or a scenario (TOML path or bundled name); its
            base case (:mod:`sfsmc.cases.track`) gives reference, disturbance, gains, form,
            settings. A scenario's first case is used.
        initial_states: N, sampled as :func:`sample_initial_states`.
        uncertainty_draws: K true plants (:func:`sample_mass_factors`); runs = N K.
        seed: Seeds the samples and the draws (the design uses the plan's own seed).
        executor: ``"local"`` (worker processes), ``"dask://HOST:PORT"``, a
            ``dask.distributed.Client`` or any :class:`concurrent.futures.Executor`.
        workers: Local worker processes (default: the usable cores); ignored otherwise.
        out: Campaign directory (default ``runs/<name>-certify-<time>``).
        resume: Complete the campaign already in ``out`` (same definition), running only the
            chunks that have no file yet.
        duration: Simulated time per run [s]; default :func:`default_duration`.
        velocity_range: Initial velocities in [-range, range] [rad/s], one value or one a joint.
        robot_options: ``--srdf``, ``--lock``, ``--keep`` (:class:`sfsmc.cases.plan.RobotOptions`).
        discretization: ``implicit`` or ``explicit`` over the target's.
        sensing: Keys of ``[sensing]`` over the target's (what the controllers measure; run r
            draws noise stream r, whatever the chunks).
        plant: Keys of ``[plant]`` over the target's (``--plant``): the engine and the effects
            the law's model leaves out.
        plant_draws: K_p plants (:func:`sample_plant_draws`): draw 0 the declared one, the
            others each declared effect scaled by a factor in ``plant_range``; runs =
            N x uncertainty_draws x plant_draws.
        plant_range: (low, high) of those factors, 0 <= low <= high (default 0 1).
        position_range: None (default): initial positions anywhere within the joint limits;
            a number r: within q_d(0) +- r [rad], clipped into the limits.
        mass_range: (low, high) factor on the true link masses for draws 1..K-1; must hold 1.
        chunk_size: Runs per chunk (the unit of work, retry and resume); default the initial
            states shared out among the local workers, at most
            :data:`~sfsmc.settings.DEFAULT_CHUNK_SIZE` (100), or the stored campaign's when
            resuming.
        connect_timeout: Seconds to wait for a Dask scheduler.
        retries: Times a chunk is rerun after its worker died (or, off the local pool, failed).
        runner: The chunk function (default :func:`run_chunk`), importable by the workers.
        progress: Called with (chunks done, chunks in total) as chunks finish.

    Raises:
        ScenarioError: A bad count, range, executor or target (one line).
        CampaignError: An unreachable scheduler, a chunk that keeps failing, a mismatched resume.
    """
    for name, value in (
        ("initial-states", initial_states),
        ("uncertainty-draws", uncertainty_draws),
        ("plant-draws", plant_draws),
    ):
        _check_count(name, value)
    if workers is not None:
        _check_count("workers", workers)
    if chunk_size is not None:
        _check_count("chunk-size", chunk_size)
    _check_count("retries", retries, minimum=0)
    check_seed(seed, "--seed")
    _mass_range(mass_range)
    _plant_range(plant_range)
    kind, handle = parse_executor(executor)
    if resume and out is None:
        raise ScenarioError("--resume needs --out DIR: the campaign to complete")
    client = connect_dask(handle, connect_timeout) if kind == "dask-url" else None
    try:
        return _certify(
            target,
            initial_states=initial_states,
            uncertainty_draws=uncertainty_draws,
            seed=seed,
            kind=kind,
            handle=client if client is not None else handle,
            workers=workers,
            out=out,
            resume=resume,
            duration=duration,
            velocity_range=velocity_range,
            position_range=position_range,
            mass_range=tuple(float(x) for x in mass_range),
            chunk_size=chunk_size,
            robot_options=robot_options,
            discretization=discretization,
            sensing=sensing,
            plant=plant,
            plant_draws=plant_draws,
            plant_range=tuple(float(x) for x in plant_range),
            retries=retries,
            runner=runner,
            progress=progress,
            executor_label=executor if isinstance(executor, str) else type(executor).__name__,
        )
    finally:
        if client is not None:
            client.close()


def _certify(target, *, kind, handle, executor_label, **options) -> CertifyReport:
    from ..cases.case import design_case
    from ..cases.plan import build_plan
    from ..cases.rundir import check_writable, default_run_directory
    from ..settings import SimulationSettings

    plan = build_plan(
        target,
        purpose="track",
        robot_options=options["robot_options"],
        discretization=options["discretization"],
        sensing=options["sensing"],
        plant=options["plant"],
    )
    if "target" not in plan.rebuild:
        raise ScenarioError(f"{plan.name}: certify needs a scenario file or a robot to rebuild")
    case = plan.cases[0]
    sim, met = plan.simulation, plan.metrics
    sfsmc_design = design_case(plan, case)
    duration = options["duration"]
    rule = "given"
    if duration is None:
        duration = default_duration(sfsmc_design, sim.dt)
        rule = (
            f"default: max(T_max of the law, paper, tight) + {DURATION_MARGIN:g} s, rounded up to "
            "whole seconds"
        )
    SimulationSettings(dt=sim.dt, substeps=sim.substeps, duration=duration)  # checks it
    context = CampaignContext(
        plan=json.dumps(dict(plan.rebuild), sort_keys=True),
        case=case.label,
        law=json.dumps(sfsmc_design.law_values(), sort_keys=True),
        dt=sim.dt,
        substeps=sim.substeps,
        duration=float(duration),
        effort_limits=sim.effort_limits,
        delta=case.gains.delta,
        tolerance=met.tolerance,
        s_tolerance=met.s_tolerance,
    )
    count, draws = options["initial_states"], options["uncertainty_draws"]
    q0, v0 = sample_initial_states(
        plan.robot,
        count,
        options["seed"],
        options["velocity_range"],
        options["position_range"],
        center=np.asarray(plan.reference.evaluate(0.0)[0], dtype=float),
    )
    mass_factors = sample_mass_factors(draws, options["seed"], options["mass_range"])
    plant_draws = sample_plant_draws(
        plan.plant_settings, options["plant_draws"], options["seed"], options["plant_range"]
    )
    for drawn in plant_draws:  # every drawn plant checked before any run
        lag = drawn.per_joint("actuator_lag", plan.robot.joint_names)
        check_actuator_lag(float(np.max(lag)), sim.dt, sfsmc_design.discretization)
    factors = np.repeat(mass_factors, len(plant_draws))
    plant_tables = [json.dumps(p.to_table(), sort_keys=True) for p in plant_draws]
    plants = plant_tables * len(mass_factors) if len(plant_draws) > 1 else None
    out = Path(options["out"]) if options["out"] else default_run_directory(f"{plan.name}-certify")
    if not out.exists():
        check_writable(out)  # before any run, not after the first chunk
    workers = options["workers"] or len(os.sched_getaffinity(0))
    chunk_size = options["chunk_size"] or _default_chunk_size(
        out, options["resume"], count, workers if kind == "local" else 1
    )
    chunks = make_chunks(q0, v0, factors, chunk_size, plants)
    digest = hashlib.sha256(
        b"".join(a.tobytes() for a in (q0, v0, factors)) + "".join(plant_tables).encode()
    ).hexdigest()
    definition = {
        "target": plan.rebuild["target"],
        "initial_states": count,
        "uncertainty_draws": draws,
        "seed": options["seed"],
        "velocity_range": _velocity_range(options["velocity_range"], plan.robot.nv).tolist(),
        "position_range": options["position_range"],
        "mass_range": list(options["mass_range"]),
        "plant": plan.plant_settings.to_dict(),
        "plant_draws": len(plant_draws),
        "plant_range": list(options["plant_range"]),
        "plants": [p.to_dict() for p in plant_draws],
        "chunk_size": chunk_size,
        "chunks": len(chunks),
        "context": asdict(context),
        "samples_sha256": digest,
    }
    _prepare(out, definition, options["resume"])
    finished = {c.index for c in chunks if _read_chunk(_chunk_path(out, c.index)) is not None}
    todo = [c for c in chunks if c.index not in finished]
    counter = [len(finished)]

    def done(chunk: Chunk, result: dict) -> None:
        _write_chunk(out, chunk.index, result)
        counter[0] += 1
        if options["progress"] is not None:
            options["progress"](counter[0], len(chunks))

    start = time.perf_counter()
    if todo:
        runner, retries = options["runner"], options["retries"]
        if kind == "local":
            pool = LocalPool(min(workers, len(todo)))
            try:
                pool.run(runner, context, todo, done, retries)
            finally:
                pool.close()
        elif kind == "futures":
            _run_futures(handle, runner, context, todo, done, retries)
        else:
            _run_dask(handle, runner, context, todo, done, retries)
    wall = time.perf_counter() - start
    runs = _assemble(out, chunks, q0, v0, factors)
    runs["plant_draw"] = runs["draw"] % len(plant_draws)
    np.savez_compressed(out / "runs.npz", **runs)
    throughput = {
        "executor": executor_label,
        "workers": workers if kind == "local" else _cluster_workers(kind, handle),
        "chunks": len(chunks),
        "chunk_size": chunk_size,
        "chunks_this_session": len(todo),
        "runs_this_session": int(sum(len(c.runs) for c in todo)),
        "wall_time": wall,
        "runs_per_second": (sum(len(c.runs) for c in todo) / wall) if todo else None,
        "runs_per_second_per_worker": len(runs["runs"]) / float(runs["chunk_wall_time"].sum()),
    }
    summary = _summary(
        plan, sfsmc_design, context, definition, runs, factors, out, rule, throughput
    )
    worst_plant = plant_draws[int(runs["plant_draw"][summary["worst_run"]])]
    from ..cases.plant_check import plant_warnings

    summary["plant_warnings"] = list(plant_warnings(plan.robot, sfsmc_design, plan.plant_settings))
    summary["worst_initial_state"]["plant"] = worst_plant.to_dict()
    summary["worst_scenario"], summary["worst_replay_exact"] = write_worst_scenario(
        out, plan, context, runs, summary["worst_run"], worst_plant
    )
    summary["histogram"] = str(plot_histogram(runs, sfsmc_design, context, out / "histogram.png"))
    from ..cases.serialize import jsonable

    summary = jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return CertifyReport(out=out, summary=summary, runs=runs)


def _default_chunk_size(out: Path, resume: bool, count: int, workers: int) -> int:
    """The stored campaign's chunk size when resuming, else the runs of a draw shared out among
    the workers (every worker busy), at most DEFAULT_CHUNK_SIZE."""
    record = out / "campaign.json"
    if resume and record.is_file():
        try:
            stored = json.loads(record.read_text(encoding="utf-8")).get("chunk_size")
        except (UnicodeDecodeError, json.JSONDecodeError, AttributeError):
            stored = None  # _prepare says what is wrong with the record
        if isinstance(stored, int) and stored >= 1:
            return stored
    return max(1, min(DEFAULT_CHUNK_SIZE, math.ceil(count / workers)))


def _cluster_workers(kind: str, handle: Any) -> int | None:
    if kind in ("dask", "dask-url"):
        try:
            return len(handle.scheduler_info().get("workers", {}))
        except Exception:
            return None
    return getattr(handle, "_max_workers", None)


def _check_count(name: str, value: Any, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(f"--{name} = {value!r} must be an integer >= {minimum}")
