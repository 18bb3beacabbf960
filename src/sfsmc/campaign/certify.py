""":func:`certify`: design once, sample, run the chunks on an executor, store and report."""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..control.actuator_lag import check_actuator_lag
from ..exceptions import CampaignError, ScenarioError, SfsmcWarning
from ..plant_settings import DEFAULT_PLANT_RANGE
from ..settings import DEFAULT_CHUNK_SIZE, DEFAULT_MASS_RANGE, check_seed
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
    velocity_range: float | Sequence[float] | None = None,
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
        duration: Simulated time per run [s]; default the scenario's ``[simulation]
            duration`` when the target is a scenario that sets one, else
            :func:`default_duration`.
        velocity_range: Initial velocities in [-range, range] [rad/s], one value or one a joint;
            None (default): up to each joint's URDF velocity limit.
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
        progress: Called with (chunks done, chunks in total) before the first chunk runs and
            as each finishes.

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
    from ..cases.plan import build_plan, campaign_sensing, reference_box, with_switch_time
    from ..cases.rundir import check_writable, default_run_directory
    from ..settings import SimulationSettings
    from ..simulation.references import Quintic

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
    check_campaign_size(plan.robot.nv, options["initial_states"], options["uncertainty_draws"])
    case = plan.cases[0]
    sim, met = plan.simulation, plan.metrics
    sfsmc_design = design_case(plan, case)
    duration = options["duration"]
    rule = "given"
    if duration is None and _scenario_sets_duration(plan):
        duration = sim.duration
        rule = f"the scenario's [simulation] duration ({plan.scenario.name})"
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
    # a quintic reference may start anywhere in the limits: each run gets its own start (not
    # with --position-range, whose starts are relative to the plan's reference)
    moves = (
        isinstance(plan.reference, Quintic)
        and plan.online is None
        and options["position_range"] is None
    )
    q0, v0, starts = sample_initial_states(
        plan.robot,
        count,
        options["seed"],
        options["velocity_range"],
        options["position_range"],
        center=np.asarray(plan.reference.evaluate(0.0)[0], dtype=float),
        reference_starts=moves,
    )
    references = None
    if moves:
        move = np.asarray(plan.reference.goal) - np.asarray(plan.reference.start)
        goals = np.clip(starts + move, *reference_box(plan.robot))
        references = (starts, goals)
    # a differentiator's "auto" gain, resolved for the default case, must cover every run
    each = (
        [
            Quintic(start=a, goal=b, duration=plan.reference.duration, t0=plan.reference.t0)
            for a, b in zip(*references, strict=True)
        ]
        if references is not None
        else None
    )
    plan = with_switch_time(campaign_sensing(plan, q0, v0, each), sfsmc_design)
    context = replace(context, plan=json.dumps(dict(plan.rebuild), sort_keys=True))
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
    workers = local_workers(options["workers"]) if kind == "local" else options["workers"] or 1
    chunk_size = options["chunk_size"] or _default_chunk_size(
        out, options["resume"], count, workers if kind == "local" else 1
    )
    chunks = make_chunks(q0, v0, factors, chunk_size, references, plants)
    arrays = (q0, v0, factors) if references is None else (q0, v0, factors, *references)
    digest = hashlib.sha256(
        b"".join(a.tobytes() for a in arrays) + "".join(plant_tables).encode()
    ).hexdigest()
    definition = {
        "identity": campaign_identity(plan),  # first: a changed robot is said before its effects
        "target": plan.rebuild["target"],
        "initial_states": count,
        "uncertainty_draws": draws,
        "seed": options["seed"],
        "velocity_range": (
            "the URDF velocity limits"
            if options["velocity_range"] is None
            else _velocity_range(options["velocity_range"], plan.robot.nv).tolist()
        ),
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
    campaign = definition_digest(definition)
    finished = {c.index for c in chunks if _finished(out, c.index, campaign)}
    todo = [c for c in chunks if c.index not in finished]
    counter = [len(finished)]

    def done(chunk: Chunk, result: dict) -> None:
        _write_chunk(out, chunk.index, {**result, "campaign": np.array(campaign)})
        counter[0] += 1
        if options["progress"] is not None:
            options["progress"](counter[0], len(chunks))

    if todo and kind in ("local", "futures") and options["runner"] is run_chunk:
        compile_before_timing(context, todo[0])
    start = time.perf_counter()
    if todo and options["progress"] is not None:  # the bar from the start, not the first chunk
        options["progress"](len(finished), len(chunks))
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
    runs = _assemble(out, chunks, q0, v0, factors, references)
    runs["plant_draw"] = runs["draw"] % len(plant_draws)
    runs.update(run_bound_fields(sfsmc_design, plan, runs))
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


def compile_before_timing(context: CampaignContext, chunk: Chunk) -> None:
    """Run the chunk's first state for two samples here, before the clock starts.

    On a first use numba compiles the loop's kernels in whichever process simulates first
    (about 11 s); done here, on this machine's cache, the local workers load them instead, and
    the throughput counts simulating, not compiling (issue 22). Already cached, it costs the
    closed loop's rebuild and two samples."""

    def first(array):
        return None if array is None else array[:1]

    one = replace(
        chunk,
        runs=chunk.runs[:1],
        q0=chunk.q0[:1],
        v0=chunk.v0[:1],
        reference_start=first(chunk.reference_start),
        reference_goal=first(chunk.reference_goal),
    )
    run_chunk(replace(context, duration=2 * context.dt), one)


def run_bound_fields(design, plan, runs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Each run's own bound T_max(e0, v0) (readings item 37) and settling / that bound; NaN for
    the explicit law (eqs 46-48 have no such form) and for a diverged run's ratio."""
    count = len(runs["runs"])
    if design.implicit is None:
        nan = np.full(count, np.nan)
        return {"T_max_run": nan, "settling_ratio": nan.copy()}
    law = design.controller()
    fixed = np.asarray(plan.reference.evaluate(0.0), dtype=float)
    bounds = np.empty(count)
    for b in range(count):
        reference = fixed.copy()
        if "q_d0" in runs:  # its own quintic, at rest at its start
            reference = np.array(
                [runs["q_d0"][b], np.zeros(plan.robot.nv), np.zeros(plan.robot.nv)]
            )
        elif plan.online is not None:  # planned from where it is measured: e0 = the noise
            reference = np.array([runs["q0"][b], runs["v0"][b], np.zeros(plan.robot.nv)])
        bound = design.run_bounds(runs["q0"][b], runs["v0"][b], reference, law=law)
        bounds[b] = bound.T_max
    return {"T_max_run": bounds, "settling_ratio": runs["settling_time_delta"] / bounds}


#: Memory one local worker process takes [bytes]: measured 0.32 GiB resident (Python, numpy,
#: Pinocchio, numba, the plan rebuilt and a chunk: UR5, 8 runs of 2 s on 2 workers).
WORKER_MEMORY = 0.35 * 2**30


def local_workers(requested: int | None) -> int:
    """Worker processes to start: ``requested`` (default: the usable cores), at most one a core
    and as many as the available memory holds at :data:`WORKER_MEMORY` each; a cap is said in
    one warning line."""
    cores = len(os.sched_getaffinity(0))
    available = _available_memory()
    by_memory = max(1, int(available // WORKER_MEMORY)) if available is not None else cores
    cap = max(1, min(cores, by_memory))
    wanted = requested or cores
    if wanted <= cap:
        return wanted
    memory = f", {available / 2**30:.1f} GiB available" if available is not None else ""
    warnings.warn(
        f"--workers {wanted}: starting {cap}, as this machine has {cores} usable cores{memory} "
        f"and a worker takes about {WORKER_MEMORY / 2**30:.2f} GiB",
        SfsmcWarning,
        stacklevel=3,
    )
    return cap


def _available_memory() -> float | None:
    """MemAvailable of /proc/meminfo [bytes], None where there is none (not Linux)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


#: A campaign's per-run arrays (the samples, every chunk's indices, runs.npz) may take at most
#: this much memory [bytes] (as one run may, sfsmc.simulation.loop.MEMORY_LIMIT).
CAMPAIGN_MEMORY_LIMIT = 4 * 2**30


def check_campaign_size(n: int, initial_states: int, draws: int) -> None:
    """Refuse, before the design and any run, a campaign whose per-run arrays cannot fit.

    Each run keeps its initial state (2 n values, and the Sobol sample it came from) and
    its indices (len(RUN_FIELDS) values, several of them per joint) in memory and in
    runs.npz; about 8 (4 n + 3 n + 14) bytes a run.

    Raises:
        ScenarioError: Naming the counts, the memory they need and the limit.
    """
    runs = initial_states * draws
    needed = 8.0 * runs * (7 * n + 14)
    if needed > CAMPAIGN_MEMORY_LIMIT:
        raise ScenarioError(
            f"--initial-states {initial_states} x --uncertainty-draws {draws} = {runs:.3g} runs "
            f"need {needed / 2**30:.3g} GiB for their states and indices, above the "
            f"{CAMPAIGN_MEMORY_LIMIT / 2**30:.0f} GiB sfsmc allows; run fewer (or several "
            "campaigns with other seeds)"
        )


def campaign_identity(plan) -> dict[str, Any]:
    """What makes a campaign itself: the resolved plan, the robot's files, sfsmc's version.

    Recorded in campaign.json (``identity``); its hash goes into every chunk, so that
    ``--resume`` refuses a chunk of another campaign, and a campaign whose robot files changed.
    """
    from ..cases.serialize import jsonable
    from ..version import __version__

    plan_text = json.dumps(
        jsonable({"rebuild": plan.rebuild, "resolved": plan.resolved}), sort_keys=True
    )
    return {
        "plan_sha256": hashlib.sha256(plan_text.encode()).hexdigest(),
        "robot_files_sha256": plan.robot.file_digests(),
        "sfsmc": __version__,
    }


def definition_digest(definition: Mapping[str, Any]) -> str:
    """The campaign's identity as one hash (every chunk file holds it as ``campaign``)."""
    text = json.dumps(json.loads(json.dumps(definition)), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _finished(out: Path, index: int, campaign: str) -> bool:
    """Whether chunk ``index`` is done for this campaign; a chunk of another one is refused.

    Raises:
        CampaignError: The chunk file is readable but records another campaign (copied from
            another seed's or robot's campaign) or none (written before chunks recorded it).
    """
    path = _chunk_path(out, index)
    arrays = _read_chunk(path)
    if arrays is None:
        return False
    stored = str(arrays["campaign"]) if "campaign" in arrays else None
    if stored != campaign:
        why = "records no campaign" if stored is None else "belongs to another campaign"
        raise CampaignError(
            f"{path}: {why} (its identity is not this campaign's: copied from elsewhere?); "
            "--resume never mixes campaigns: remove the file to run that chunk again"
        )
    return True


def _scenario_sets_duration(plan) -> bool:
    """Whether the plan's scenario file sets ``[simulation] duration`` (then certify runs it)."""
    if plan.scenario is None:
        return False
    from ..cases.scenario import load_scenario

    return "duration" in load_scenario(plan.scenario).simulation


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
