"""``sfsmc certify``: the fixed-time claim checked over many initial states and plant draws.

The paper's headline (Theorem 2, eqs 46-48) is that every initial state reaches the ball
|e_i| <= delta within T_max. :func:`certify` checks it on a robot: it takes the base case of
``sfsmc track`` (reference, disturbance, gains, form and settings, from
:func:`sfsmc.track.plan_for_robot` or :func:`sfsmc.track.plan_from_scenario`), designs the
controller once (:func:`sfsmc.controllers.design`: the nominal model and the bounds stay fixed),
then simulates N initial states on each of K true plants:

* initial positions: scrambled Sobol points within the joint limits (a revolute range wider than
  a turn cut to one turn, as :func:`sfsmc.bounds.sampling_box`); velocities uniform in
  [-velocity_range, velocity_range] [rad/s] (the same Sobol sequence, seeded);
* plant draws: draw 0 is the URDF itself; draws 1..K-1 scale every link's mass and inertia of the
  TRUE model by a factor uniform in ``mass_range`` (seeded), the nominal model unchanged
  (:func:`sfsmc.batch.scale_model_masses`).

Runs are split into chunks of consecutive runs on one plant draw; a chunk carries its own
inputs, so its result depends on nothing else: not on the executor, the number of workers, nor
the order chunks finish in. Each chunk runs as one batch (:func:`sfsmc.batch.simulate_batch`) on
an executor: a local pool of worker processes (default; a worker that dies is replaced and only
its chunk is retried), any :class:`concurrent.futures.Executor`, or a Dask cluster
(``dask.distributed.Client`` or ``"dask://HOST:PORT"``; Dask itself reschedules the tasks of a
worker that dies). Every finished chunk is written at once to ``out/chunks/chunk-NNNNN.npz``, so an
interrupted campaign keeps what it finished and ``resume=True`` completes it.

What "settling time" means (NOTES item 6): the first time after which every |e_i| <= delta for
the rest of the run: the ball T_max bounds, assuming ideal sliding (S = 0 once reached). Inside
the ball convergence is only asymptotic (the settling time to a tolerance is reported beside
it), and with tanh switching S only reaches a neighbourhood of 0. A run that never settles
within the simulated duration counts as not within any T_max.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import datetime as _dt
import hashlib
import json
import math
import multiprocessing
import os
import socket
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import CampaignError, ScenarioError
from .settling import T_MAX_MEANING, SettlingBounds

#: Runs per chunk: one batch, one file, the unit of retry and of resume.
DEFAULT_CHUNK_SIZE = 100
#: Initial joint velocities are drawn in [-this, this] [rad/s or m/s].
DEFAULT_VELOCITY_RANGE = 1.0
#: Plant draws 1..K-1 scale the true link masses and inertias by a factor in this range.
DEFAULT_MASS_RANGE = (0.9, 1.1)
#: How long to wait for a Dask scheduler [s].
CONNECT_TIMEOUT = 10.0
#: How many times a chunk whose worker died is run again.
MAX_RETRIES = 2
#: Margin added to the largest of the paper's and the tight T_max for the default duration [s].
DURATION_MARGIN = 0.5

SETTLING_MEANING = (
    "settling time = first time after which every |e_i| <= delta (resp. the tolerance) for the "
    "rest of the run (NOTES item 6); runs that never settle within the duration, or diverge, "
    "count as not within. " + T_MAX_MEANING
)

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
)


@dataclass(frozen=True)
class CampaignContext:
    """What a worker needs to rebuild the closed loop: plain values only (picklable, hashable).

    The design (gains with a0, a1, K1, K2, rho_w fixed, sigma, m0, form) is made once by the
    caller and shipped, so workers never re-estimate bounds and all run the same controller.
    """

    target: str
    scenario: bool
    case: str
    gains: str  # JSON of SFSMCGains.to_dict(), every gain set
    form: str
    sigma: float
    m0: float | None
    paper_literal: bool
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


@dataclass
class CertifyReport:
    """The outcome of :func:`certify`: ``summary`` is summary.json; arrays are per run."""

    out: Path
    summary: dict[str, Any]
    runs: dict[str, np.ndarray] = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return self.summary

    def __str__(self) -> str:
        return format_report(self.summary)


# -- sampling ----------------------------------------------------------------------------------
def sample_initial_states(
    robot,
    count: int,
    seed: int,
    velocity_range: float | Sequence[float],
    position_range: float | None = None,
    center: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` initial states: positions within the joint limits, velocities in +-range.

    One scrambled Sobol sequence of dimension 2n (seeded): the first n coordinates scaled into
    :func:`sfsmc.bounds.sampling_box` (the limits, a range wider than a turn cut to one turn)
    [rad or m], or, with ``position_range``, into ``center`` +- position_range clipped into
    that box; the last n into [-velocity_range, velocity_range] [rad/s or m/s].
    """
    from scipy.stats import qmc

    from .bounds import sampling_box

    n = robot.nv
    speed = _velocity_range(velocity_range, n)
    lower, upper = sampling_box(robot)
    if position_range is not None:
        if not (math.isfinite(position_range) and position_range > 0):
            raise ScenarioError(f"--position-range = {position_range} must be > 0 [rad]")
        middle = np.zeros(n) if center is None else np.asarray(center, dtype=float)
        lower = np.clip(middle - position_range, lower, upper)
        upper = np.clip(middle + position_range, lower, upper)
    sampler = qmc.Sobol(d=2 * n, scramble=True, seed=seed)
    unit = sampler.random_base2(max(1, math.ceil(math.log2(count))))[:count]
    return lower + unit[:, :n] * (upper - lower), (2.0 * unit[:, n:] - 1.0) * speed


def sample_mass_factors(count: int, seed: int, mass_range: Sequence[float]) -> np.ndarray:
    """Factors on the true link masses and inertias: 1 (the URDF), then uniform in the range."""
    low, high = _mass_range(mass_range)
    rng = np.random.default_rng([seed, 1])
    return np.concatenate(([1.0], rng.uniform(low, high, count - 1)))


def make_chunks(
    q0: np.ndarray, v0: np.ndarray, factors: np.ndarray, chunk_size: int
) -> list[Chunk]:
    """Run r = draw * N + i is initial state i on plant draw ``draw``; chunks never mix draws."""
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
                )
            )
    return chunks


def default_duration(settling: SettlingBounds, dt: float) -> float:
    """Shortest whole number of seconds that covers the paper's and the tight T_max + margin."""
    covered = max(settling.T_max, settling.T_max_tight) + DURATION_MARGIN
    return max(float(math.ceil(covered)), dt)


# -- the worker side ---------------------------------------------------------------------------
_LOOPS: dict[CampaignContext, tuple[Any, ...]] = {}


def closed_loop(context: CampaignContext) -> tuple[Any, ...]:
    """(robot, reference, disturbance, controller) of ``context``, built once per process."""
    if context not in _LOOPS:
        from .controllers.sfsmc import SFSMC
        from .gains import SFSMCGains
        from .scenario import load_scenario
        from .track import plan_for_robot, plan_from_scenario

        plan = (
            plan_from_scenario(load_scenario(context.target))
            if context.scenario
            else plan_for_robot(context.target)
        )
        gains = SFSMCGains.from_mapping(json.loads(context.gains))
        controller = SFSMC(
            plan.robot,
            gains,
            sigma=context.sigma,
            form=context.form,
            m0=context.m0,
            paper_literal=context.paper_literal,
        )
        _LOOPS.clear()  # one campaign at a time per process
        _LOOPS[context] = (plan.robot, plan.reference, plan.disturbance, controller, {})
    return _LOOPS[context]


def run_chunk(context: CampaignContext, chunk: Chunk) -> dict[str, np.ndarray]:
    """Simulate one chunk as one batch; the per-run indices of :class:`BatchResult`.

    Pure in its arguments: the same chunk gives the same arrays on any worker.
    """
    from .batch import scale_model_masses, simulate_batch

    start = time.perf_counter()
    robot, reference, disturbance, controller, plants = closed_loop(context)
    if chunk.mass_factor not in plants:
        plants[chunk.mass_factor] = (
            robot.model
            if chunk.mass_factor == 1.0
            else scale_model_masses(robot.model, chunk.mass_factor)
        )
    result = simulate_batch(
        robot,
        controller,
        reference,
        disturbance,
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
    )
    out = {"runs": chunk.runs}
    for name in RUN_FIELDS:
        out[name] = np.asarray(getattr(result, name))
    out["wall_time"] = np.array(time.perf_counter() - start)
    out["worker"] = np.array(f"{socket.gethostname()}:{os.getpid()}")
    return out


# -- executors ---------------------------------------------------------------------------------
def parse_executor(executor: Any) -> tuple[str, Any]:
    """("local", None), ("dask-url", "tcp://HOST:PORT"), ("dask", client) or ("futures", ex)."""
    if isinstance(executor, str):
        if executor == "local":
            return "local", None
        if executor.startswith("dask://"):
            from urllib.parse import urlsplit

            parts = urlsplit(executor)
            try:
                port = parts.port
            except ValueError:
                port = None
            if not parts.hostname or port is None or parts.path not in ("", "/"):
                raise ScenarioError(
                    f"--executor {executor!r} is not a Dask scheduler address (dask://HOST:PORT)"
                )
            return "dask-url", f"tcp://{parts.hostname}:{port}"
        raise ScenarioError(f"--executor {executor!r} must be 'local' or dask://HOST:PORT")
    if type(executor).__module__.split(".")[0] == "distributed":
        return "dask", executor
    if isinstance(executor, concurrent.futures.Executor):
        return "futures", executor
    raise ScenarioError(
        f"executor {executor!r} is neither 'local', a dask:// address, a Dask Client nor a "
        "concurrent.futures.Executor"
    )


def connect_dask(address: str, timeout: float = CONNECT_TIMEOUT):
    """A ``dask.distributed.Client`` on the scheduler at ``address`` (tcp://HOST:PORT)."""
    try:
        from distributed import Client
    except ImportError:
        raise CampaignError(
            "the Dask executor needs dask[distributed]: pip install 'sfsmc[dask]'"
        ) from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as error:
        reason = " ".join(str(error).split()[:12])
        raise CampaignError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s ({reason})"
        ) from None


def _worker_main(connection) -> None:
    """A local worker: run (function, args) messages until told to stop (None) or orphaned."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    while True:
        try:
            message = connection.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        function, args = message
        try:
            reply = (True, function(*args))
        except Exception as error:
            reply = (False, f"{type(error).__name__}: {' '.join(str(error).split())}")
        connection.send(reply)


class LocalPool:
    """Worker processes (spawned, one chunk at a time each, over a pipe).

    Unlike :class:`concurrent.futures.ProcessPoolExecutor`, which breaks as a whole when one
    worker dies, a dead worker here is replaced and only the chunk it held is run again.
    """

    def __init__(self, workers: int) -> None:
        self._context = multiprocessing.get_context("spawn")
        self._workers = [self._spawn() for _ in range(workers)]

    def _spawn(self):
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_worker_main, args=(child,), daemon=True)
        process.start()
        child.close()
        return process, parent

    def run(
        self,
        function: Callable,
        context: CampaignContext,
        chunks: Sequence[Chunk],
        done: Callable[[Chunk, dict], None],
        retries: int = MAX_RETRIES,
    ) -> None:
        """Run every chunk; ``done(chunk, result)`` as each finishes (in the calling process)."""
        from multiprocessing.connection import wait

        queue, busy, deaths = deque(chunks), {}, {}
        while queue or busy:
            for slot in range(len(self._workers)):
                if slot not in busy and queue:
                    chunk = queue.popleft()
                    self._workers[slot][1].send((function, (context, chunk)))
                    busy[slot] = chunk
            handles = {}
            for slot in busy:
                process, connection = self._workers[slot]
                handles[connection] = handles[process.sentinel] = slot
            failure = None
            for slot in sorted({handles[h] for h in wait(list(handles))}):
                process, connection = self._workers[slot]
                try:
                    if not connection.poll():
                        raise EOFError
                    ok, payload = connection.recv()
                except (EOFError, OSError):
                    chunk = busy.pop(slot)
                    process.join(5)
                    connection.close()
                    deaths[chunk.index] = deaths.get(chunk.index, 0) + 1
                    self._workers[slot] = self._spawn()
                    if deaths[chunk.index] > retries:
                        failure = (
                            f"chunk {chunk.index}: its worker died {deaths[chunk.index]} times "
                            f"(last exit code {process.exitcode}); finished chunks are kept"
                        )
                    else:
                        queue.appendleft(chunk)
                    continue
                chunk = busy.pop(slot)
                if ok:
                    done(chunk, payload)
                else:
                    failure = f"chunk {chunk.index} failed in its worker: {payload}"
            if failure is not None:  # raised once every finished chunk is written
                raise CampaignError(failure)

    def close(self) -> None:
        for _, connection in self._workers:
            with contextlib.suppress(OSError, ValueError):
                connection.send(None)
        for process, connection in self._workers:
            process.join(5)
            if process.is_alive():
                process.terminate()
                process.join(5)
            connection.close()


def _run_futures(executor, function, context, chunks, done, retries) -> None:
    """Any concurrent.futures.Executor; a chunk that raises is submitted again."""
    pending = {executor.submit(function, context, c): c for c in chunks}
    failures: dict[int, int] = {}
    while pending:
        finished, _ = concurrent.futures.wait(
            pending, return_when=concurrent.futures.FIRST_COMPLETED
        )
        # successes first, so a failure never loses a result that had already finished
        for future in sorted(finished, key=lambda f: f.exception() is not None):
            chunk = pending.pop(future)
            try:
                result = future.result()
            except concurrent.futures.BrokenExecutor:
                raise CampaignError(
                    f"the executor broke while running chunk {chunk.index} (a worker died); "
                    "finished chunks are kept: run again with resume"
                ) from None
            except Exception as error:
                failures[chunk.index] = failures.get(chunk.index, 0) + 1
                if failures[chunk.index] > retries:
                    raise CampaignError(f"chunk {chunk.index} failed: {error}") from None
                pending[executor.submit(function, context, chunk)] = chunk
                continue
            done(chunk, result)


def _run_dask(client, function, context, chunks, done, retries) -> None:
    """A Dask cluster: the scheduler reruns the tasks of a worker that died; a task that still
    fails is submitted again up to ``retries`` times."""
    from distributed import as_completed

    pending = {client.submit(function, context, c, pure=False): c for c in chunks}
    failures: dict[int, int] = {}
    stream = as_completed(list(pending))
    for future in stream:
        chunk = pending.pop(future)
        try:
            result = future.result()
        except Exception as error:
            failures[chunk.index] = failures.get(chunk.index, 0) + 1
            if failures[chunk.index] > retries:
                raise CampaignError(
                    f"chunk {chunk.index} failed on the Dask cluster: "
                    f"{type(error).__name__}: {' '.join(str(error).split())}"
                ) from None
            again = client.submit(function, context, chunk, pure=False)
            pending[again] = chunk
            stream.add(again)
            continue
        done(chunk, result)


# -- storage -----------------------------------------------------------------------------------
def _chunk_path(out: Path, index: int) -> Path:
    return out / "chunks" / f"chunk-{index:05d}.npz"


def _write_chunk(out: Path, index: int, result: dict[str, np.ndarray]) -> None:
    """Write atomically: a half-written chunk never looks finished to ``resume``."""
    path = _chunk_path(out, index)
    staging = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    np.savez(staging, **result)
    os.replace(staging, path)


def _read_chunk(path: Path) -> dict[str, np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError):
        return None  # unreadable: run it again


def _prepare(out: Path, definition: dict[str, Any], resume: bool) -> None:
    """Create ``out`` with campaign.json, or check it holds this campaign when resuming."""
    record = out / "campaign.json"
    if out.exists() and any(out.iterdir()):
        if not resume:
            raise ScenarioError(
                f"{out}: already exists; sfsmc never overwrites a campaign (choose --out, or "
                "--resume to complete it)"
            )
        if not record.is_file():
            raise CampaignError(f"{out}: has no campaign.json, so it is no campaign to resume")
        stored = json.loads(record.read_text())
        for key, value in definition.items():
            if stored.get(key) != value:
                raise CampaignError(
                    f"{out}: cannot resume: {key} differs from the campaign stored there "
                    f"({_short(stored.get(key))} there, {_short(value)} now)"
                )
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    if not record.is_file():
        staging = record.with_name(".campaign.json.tmp")
        staging.write_text(json.dumps(definition, indent=2))
        os.replace(staging, record)


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


# -- the campaign ------------------------------------------------------------------------------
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
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    connect_timeout: float = CONNECT_TIMEOUT,
    retries: int = MAX_RETRIES,
    runner: Callable[[CampaignContext, Chunk], dict] = run_chunk,
    progress: Callable[[int, int], None] | None = None,
) -> CertifyReport:
    """Simulate ``initial_states`` x ``uncertainty_draws`` closed loops and certify T_max.

    Args:
        target: A robot (name, folder or URDF) or a scenario (TOML path or bundled name); its
            base case (:mod:`sfsmc.track`) gives reference, disturbance, gains, form, settings.
            A scenario's first case is used.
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
        position_range: None (default): initial positions anywhere within the joint limits;
            a number r: within q_d(0) +- r [rad], clipped into the limits.
        mass_range: (low, high) factor on the true link masses for draws 1..K-1; must hold 1.
        chunk_size: Runs per chunk (the unit of work, retry and resume).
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
        ("chunk-size", chunk_size),
    ):
        _check_count(name, value)
    if workers is not None:
        _check_count("workers", workers)
    _check_count("retries", retries, minimum=0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ScenarioError(f"--seed = {seed!r} must be an integer")
    _mass_range(mass_range)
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
            retries=retries,
            runner=runner,
            progress=progress,
            executor_label=executor if isinstance(executor, str) else type(executor).__name__,
        )
    finally:
        if client is not None:
            client.close()


def _certify(target, *, kind, handle, executor_label, **options) -> CertifyReport:
    from .controllers.sfsmc import design
    from .rundir import default_run_directory
    from .scenario import find_scenario, load_scenario
    from .simulate import check_settings
    from .track import plan_for_robot, plan_from_scenario

    scenario_path = find_scenario(str(target))
    if scenario_path is not None:
        scenario_path = scenario_path.resolve()
        plan = plan_from_scenario(load_scenario(scenario_path))
        worker_target = str(scenario_path)
    else:
        plan = plan_for_robot(target)
        worker_target = str(Path(target).resolve()) if Path(target).exists() else str(target)
    case, sim, met = plan.cases[0], plan.simulation, plan.metrics
    controller, sfsmc_design = design(
        plan.robot,
        case.gains,
        form=plan.controller["form"],
        disturbance_bound=plan.disturbance.bound,
        samples=plan.samples,
        seed=plan.seed,
        paper_literal=plan.controller["paper_literal"],
        dt=sim["dt"],
    )
    settling = sfsmc_design.settling
    duration = options["duration"]
    rule = "given"
    if duration is None:
        duration = default_duration(settling, sim["dt"])
        rule = (
            f"default: max(T_max paper, tight) + {DURATION_MARGIN:g} s, rounded up to whole seconds"
        )
    check_settings(sim["dt"], sim["substeps"], duration)
    context = CampaignContext(
        target=worker_target,
        scenario=scenario_path is not None,
        case=case.label,
        gains=json.dumps(sfsmc_design.gains.to_dict()),
        form=sfsmc_design.form,
        sigma=controller.sigma,
        m0=controller.m0,
        paper_literal=controller.paper_literal,
        dt=sim["dt"],
        substeps=sim["substeps"],
        duration=float(duration),
        effort_limits=sim["effort_limits"],
        delta=case.gains.delta,
        tolerance=met["tolerance"],
        s_tolerance=met["s_tolerance"],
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
    factors = sample_mass_factors(draws, options["seed"], options["mass_range"])
    chunks = make_chunks(q0, v0, factors, options["chunk_size"])
    digest = hashlib.sha256(b"".join(a.tobytes() for a in (q0, v0, factors))).hexdigest()
    definition = {
        "target": worker_target,
        "initial_states": count,
        "uncertainty_draws": draws,
        "seed": options["seed"],
        "velocity_range": _velocity_range(options["velocity_range"], plan.robot.nv).tolist(),
        "position_range": options["position_range"],
        "mass_range": list(options["mass_range"]),
        "chunk_size": options["chunk_size"],
        "chunks": len(chunks),
        "context": asdict(context),
        "samples_sha256": digest,
    }
    out = Path(options["out"]) if options["out"] else default_run_directory(f"{plan.name}-certify")
    _prepare(out, definition, options["resume"])
    finished = {c.index for c in chunks if _read_chunk(_chunk_path(out, c.index)) is not None}
    todo = [c for c in chunks if c.index not in finished]
    workers = options["workers"] or len(os.sched_getaffinity(0))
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
    np.savez_compressed(out / "runs.npz", **runs)
    throughput = {
        "executor": executor_label,
        "workers": workers if kind == "local" else _cluster_workers(kind, handle),
        "chunks": len(chunks),
        "chunk_size": options["chunk_size"],
        "chunks_this_session": len(todo),
        "runs_this_session": int(sum(len(c.runs) for c in todo)),
        "wall_time": wall,
        "runs_per_second": (sum(len(c.runs) for c in todo) / wall) if todo else None,
        "runs_per_second_per_worker": len(runs["runs"]) / float(runs["chunk_wall_time"].sum()),
    }
    summary = _summary(
        plan, sfsmc_design, context, definition, runs, factors, out, rule, throughput
    )
    summary["worst_scenario"], summary["worst_replay_exact"] = write_worst_scenario(
        out, plan, context, scenario_path, runs, summary["worst_run"]
    )
    summary["histogram"] = str(plot_histogram(runs, settling, context, out / "histogram.png"))
    from .serialize import jsonable

    summary = jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return CertifyReport(out=out, summary=summary, runs=runs)


def _cluster_workers(kind: str, handle: Any) -> int | None:
    if kind in ("dask", "dask-url"):
        try:
            return len(handle.scheduler_info().get("workers", {}))
        except Exception:
            return None
    return getattr(handle, "_max_workers", None)


def _assemble(out, chunks, q0, v0, factors) -> dict[str, np.ndarray]:
    """Every run's indices, in run order, from the chunk files."""
    parts = []
    for chunk in chunks:
        result = _read_chunk(_chunk_path(out, chunk.index))
        if result is None:
            raise CampaignError(f"{out}: chunk {chunk.index} is missing after the campaign ran")
        parts.append(result)
    runs = {name: np.concatenate([p[name] for p in parts]) for name in ("runs", *RUN_FIELDS)}
    order = np.argsort(runs["runs"], kind="stable")
    runs = {k: v[order] for k, v in runs.items()}
    count = len(q0)
    draw = runs["runs"] // count
    runs.update(
        q0=q0[runs["runs"] % count],
        v0=v0[runs["runs"] % count],
        draw=draw,
        mass_factor=factors[draw],
        chunk_wall_time=np.array([float(p["wall_time"]) for p in parts]),
    )
    return runs


def _distribution(values: np.ndarray) -> dict[str, Any]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {"settled": 0, "never": int(values.size)}
    return {
        "settled": int(finite.size),
        "never": int(values.size - finite.size),
        "min": float(finite.min()),
        "median": float(np.median(finite)),
        "p95": float(np.percentile(finite, 95)),
        "max": float(finite.max()),
        "mean": float(finite.mean()),
    }


def worst_run(runs: dict[str, np.ndarray]) -> int:
    """Index of the run that settles last to the delta-ball (ties: the largest final error)."""
    final = np.nan_to_num(runs["final_abs_error"].max(axis=1), nan=np.inf)
    return int(np.lexsort((final, runs["settling_time_delta"]))[-1])


def _summary(plan, sfsmc_design, context, definition, runs, factors, out, rule, throughput):
    from .track import versions

    settling = sfsmc_design.settling
    settle = runs["settling_time_delta"]
    bounds = {"paper": settling.T_max, "rigorous": settling.T_max_rigorous}
    bounds["tight"] = settling.T_max_tight
    worst = worst_run(runs)
    diverged = np.flatnonzero(runs["diverged"])
    over = np.flatnonzero(runs["over_effort"])
    return {
        "target": context.target,
        "name": plan.name,
        "robot": plan.robot.name,
        "nv": plan.robot.nv,
        "joints": list(plan.robot.joint_names),
        "case": context.case,
        "form": sfsmc_design.form,
        "form_reason": sfsmc_design.reason,
        "sigma": sfsmc_design.sigma,
        "gains": sfsmc_design.gains.to_dict(),
        "runs": len(settle),
        "initial_states": int(len(settle) // len(factors)),
        "uncertainty_draws": len(factors),
        "seed": definition["seed"],
        "sampling": {
            "positions": "scrambled Sobol within the joint limits (a range wider than one "
            "turn cut to one turn)"
            + (
                ""
                if definition["position_range"] is None
                else f", within q_d(0) +- {definition['position_range']:g} rad"
            ),
            "position_range": definition["position_range"],
            "velocity_range": definition["velocity_range"],
            "mass_range": definition["mass_range"],
            "mass_factors": factors.tolist(),
            "mass_factor_meaning": "draw 0 is the URDF; draws 1..K-1 scale every link's mass "
            "and inertia of the true plant; the nominal model (the controller's) is fixed",
        },
        "duration": context.duration,
        "duration_rule": rule,
        "dt": context.dt,
        "substeps": context.substeps,
        "delta": context.delta,
        "tolerance": context.tolerance,
        "settling_time_meaning": SETTLING_MEANING,
        "T_max": settling.T_max,
        "T_max_rigorous": settling.T_max_rigorous,
        "T_max_tight": settling.T_max_tight,
        "settling_bounds": settling.to_dict(),
        "fraction_within": {k: float(np.mean(settle <= v)) for k, v in bounds.items()},
        "fraction_within_censored": {
            k: bool(v > context.duration and np.any(~np.isfinite(settle)))
            for k, v in bounds.items()
        },
        "settling_time_delta": _distribution(settle),
        "settling_time_tolerance": _distribution(runs["settling_time_tolerance"]),
        "reaching_time": _distribution(runs["reaching_time"]),
        "worst_run": worst,
        "worst_settling_time": float(settle[worst]),
        "worst_settling_time_tolerance": float(runs["settling_time_tolerance"][worst]),
        "worst_initial_state": {
            "q": runs["q0"][worst].tolist(),
            "v": runs["v0"][worst].tolist(),
            "draw": int(runs["draw"][worst]),
            "mass_factor": float(runs["mass_factor"][worst]),
        },
        "worst_final_abs_error": runs["final_abs_error"][worst].tolist(),
        "diverged": int(diverged.size),
        "diverged_runs": [
            {
                "run": int(r),
                "t": float(runs["diverged_at"][r]),
                "reason": str(runs["divergence"][r]),
                "q0": runs["q0"][r].tolist(),
                "v0": runs["v0"][r].tolist(),
                "mass_factor": float(runs["mass_factor"][r]),
            }
            for r in diverged[:20]
        ],
        "saturated": int(over.size),
        "saturated_runs": over[:100].tolist(),
        "saturated_meaning": "runs whose command exceeded the URDF effort limit at some sample ("
        + ("clipped: effort_limits = true" if context.effort_limits else "not clipped")
        + ")",
        "max_abs_torque": runs["max_abs_torque"].max(axis=0).tolist(),
        "throughput": throughput,
        "runs_per_second": throughput["runs_per_second"],
        "out": str(out),
        "versions": versions(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


# -- outputs -----------------------------------------------------------------------------------
def plot_histogram(
    runs: dict[str, np.ndarray], settling: SettlingBounds, context: CampaignContext, path: Path
) -> Path:
    """Histograms of the settling times (to delta, to the tolerance) with each T_max marked."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.2), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    marks = (
        ("paper", settling.T_max, "C3", "--"),
        ("tight", settling.T_max_tight, "C2", ":"),
        ("rigorous", settling.T_max_rigorous, "C4", "-."),
    )
    panels = (
        (runs["settling_time_delta"], f"to |e_i| <= delta = {context.delta:g} rad"),
        (runs["settling_time_tolerance"], f"to |e_i| <= {context.tolerance:g} rad"),
    )
    for ax, (values, label) in zip(axes, panels, strict=True):
        finite = values[np.isfinite(values)]
        if finite.size:
            ax.hist(finite, bins=min(50, max(5, int(math.sqrt(finite.size)) * 2)), color="C0")
        for name, value, color, style in marks:
            if value <= context.duration * 1.05:
                ax.axvline(
                    value, color=color, ls=style, lw=1.2, label=f"T_max {name} {value:.2f} s"
                )
        never = values.size - finite.size
        ax.set_title(f"settling time {label}" + (f"  ({never} never)" if never else ""))
        ax.set_xlabel("time [s]")
        ax.set_ylabel("runs")
        ax.set_xlim(0.0, context.duration)
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize="small")
    fig.suptitle(
        f"sfsmc certify: {len(values)} runs of {context.duration:g} s; T_max assumes ideal "
        "sliding (NOTES item 6)",
        fontsize="medium",
    )
    fig.savefig(path, format="png")
    return path


def write_worst_scenario(
    out: Path, plan, context: CampaignContext, scenario_path: Path | None, runs, worst: int
) -> tuple[str, bool]:
    """``out/worst_case.toml``: the worst run as a scenario for ``sfsmc track``.

    The gains are pinned to the designed values and the form to the one chosen; on draw 0 (the
    URDF) track then rebuilds the very same closed loop. On another draw the scenario points at
    ``worst_plant.urdf`` (the scaled true plant) with the nominal model as a second URDF; track
    then re-estimates sigma (and M0) on that plant, so the replay is close but not exact.
    Returns (path, exact).
    """
    from .scenario import read_toml
    from .uncertainty import scale_link_inertias

    robot = plan.robot
    if scenario_path is not None:
        spec = read_toml(scenario_path, "scenario")
        base = scenario_path.parent
        for key in ("variants", "paper"):
            spec.pop(key, None)
        if (base / spec["robot"]).exists():
            spec["robot"] = str((base / spec["robot"]).resolve())
        if "srdf" in spec:
            spec["srdf"] = str((base / spec["srdf"]).resolve())
        reference = spec.get("reference", {})
        if "file" in reference:
            reference["file"] = str((base / reference["file"]).resolve())
        nominal = spec.get("uncertainty", {}).get("nominal_urdf")
        if nominal is not None:
            spec["uncertainty"]["nominal_urdf"] = str((base / nominal).resolve())
    else:
        resolved = plan.resolved
        spec = {
            "robot": context.target,
            "gravity": robot.gravity.tolist(),
            "lock": list(robot.locked_joints),
            "uncertainty": _uncertainty_spec(robot),
            "disturbance": {"kind": "default"},
            "reference": resolved["reference"],
        }
    factor = float(runs["mass_factor"][worst])
    exact = factor == 1.0
    if not exact:
        (out / "worst_plant.urdf").write_text(scale_link_inertias(robot.urdf_xml, factor))
        if robot.uncertainty.nominal_urdf is not None:
            nominal_urdf = str(Path(robot.uncertainty.nominal_urdf).resolve())
        else:
            nominal_urdf = "worst_nominal.urdf"
            text = scale_link_inertias(robot.urdf_xml, robot.uncertainty.mass_scale)
            (out / nominal_urdf).write_text(text)
        spec.update(
            robot="worst_plant.urdf",
            gravity=robot.gravity.tolist(),
            lock=list(robot.locked_joints),
            uncertainty={"nominal_urdf": nominal_urdf},
        )
        if robot.source.srdf is not None:
            spec["srdf"] = str(Path(robot.source.srdf).resolve())
    spec.update(
        name=f"{plan.name}-certify-worst",
        description=(
            f"worst run {worst} of sfsmc certify {plan.name}: settling time to delta "
            f"{runs['settling_time_delta'][worst]:.4g} s (plant draw {int(runs['draw'][worst])}, "
            f"true link masses x {factor:.6g})"
        ),
        seed=plan.seed,
        initial_state={"q": runs["q0"][worst].tolist(), "v": runs["v0"][worst].tolist()},
        controller={"kind": "sfsmc", "form": context.form, "paper_literal": context.paper_literal},
        gains=json.loads(context.gains),
        simulation={
            "dt": context.dt,
            "substeps": context.substeps,
            "duration": context.duration,
            "effort_limits": context.effort_limits,
        },
        metrics=dict(plan.metrics),
        bounds={"samples": plan.samples},
    )
    path = out / "worst_case.toml"
    path.write_text(toml_text(spec))
    return str(path), exact


def _uncertainty_spec(robot) -> dict[str, Any]:
    spec = robot.uncertainty.to_dict()
    if "nominal_urdf" in spec:
        spec["nominal_urdf"] = str(Path(spec["nominal_urdf"]).resolve())
    return spec


def toml_text(spec: dict[str, Any]) -> str:
    """A TOML document of plain values: top-level keys, then one table per dict value."""
    scalars = [f"{k} = {_toml_value(v)}" for k, v in spec.items() if not isinstance(v, dict)]
    tables = [
        f"\n[{k}]\n" + "\n".join(f"{kk} = {_toml_value(vv)}" for kk, vv in v.items())
        for k, v in spec.items()
        if isinstance(v, dict) and v
    ]
    return "\n".join(scalars) + "\n" + "\n".join(tables) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise ScenarioError(f"cannot write {value!r} to TOML")


# -- checks ------------------------------------------------------------------------------------
def _check_count(name: str, value: Any, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(f"--{name} = {value!r} must be an integer >= {minimum}")


def _velocity_range(value: float | Sequence[float], n: int) -> np.ndarray:
    try:
        speed = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise ScenarioError(
            f"--velocity-range = {value!r} must be one number or {n} numbers [rad/s]"
        ) from None
    if not np.all(np.isfinite(speed) & (speed >= 0)):
        raise ScenarioError(f"--velocity-range = {value!r} must be finite and >= 0 [rad/s]")
    return speed


def _mass_range(value: Sequence[float]) -> tuple[float, float]:
    try:
        low, high = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ScenarioError(f"--mass-range = {value!r} must be two numbers LOW HIGH") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= 1.0 <= high):
        raise ScenarioError(
            f"--mass-range = {low:g} {high:g} must satisfy 0 < LOW <= 1 <= HIGH (around the URDF)"
        )
    return low, high


# -- command line ------------------------------------------------------------------------------
def format_report(summary: dict[str, Any]) -> str:
    """The printed summary of a campaign."""

    def seconds(value: Any) -> str:
        return "never" if value in ("inf", None) else f"{value:.3f} s"

    s = summary
    tp = s["throughput"]
    lines = [
        f"certify {s['name']}: {s['runs']} runs ({s['initial_states']} initial states x "
        f"{s['uncertainty_draws']} plant draws), {s['duration']:g} s each at dt = "
        f"{s['dt'] * 1e3:g} ms, form {s['form']}",
    ]
    for key, label in (
        ("settling_time_delta", f"to |e_i| <= delta = {s['delta']:g}"),
        ("settling_time_tolerance", f"to |e_i| <= {s['tolerance']:g}"),
    ):
        d = s[key]
        text = (
            f"median {d['median']:.3f} s, p95 {d['p95']:.3f} s, max {d['max']:.3f} s"
            if d["settled"]
            else "none settled"
        )
        lines.append(f"  settling {label:24s} {text}; never: {d['never']}")
    lines.append(
        f"  worst settling time {seconds(s['worst_settling_time'])} (run {s['worst_run']}) "
        f"against T_max = {s['T_max']:.3f} s (paper)"
    )
    for name, key in (("paper", "T_max"), ("rigorous", "T_max_rigorous"), ("tight", "T_max_tight")):
        censored = " (lower bound: T_max > duration)" if s["fraction_within_censored"][name] else ""
        lines.append(
            f"  within T_max {name:9s} {s[key]:8.3f} s: {s['fraction_within'][name]:.1%}{censored}"
        )
    w = s["worst_initial_state"]
    lines += [
        f"  diverged {s['diverged']}, command over the effort limit {s['saturated']}",
        f"  worst initial state q = {_vector(w['q'])}, v = {_vector(w['v'])}, "
        f"true masses x {w['mass_factor']:.4g}",
        f"  replay: sfsmc track {s['worst_scenario']}"
        + ("" if s["worst_replay_exact"] else "  (drawn plant: track re-estimates sigma)"),
        f"  histogram {s['histogram']}",
    ]
    rate = tp["runs_per_second"]
    lines.append(
        f"  throughput {rate:.1f} runs/s ({tp['runs_this_session']} runs in "
        f"{tp['wall_time']:.1f} s, {tp['executor']}, {tp['workers']} workers)"
        if rate
        else "  throughput: nothing left to run (resumed a finished campaign)"
    )
    lines.append(s["settling_time_meaning"])
    return "\n".join(lines)


def _vector(values: Sequence[float]) -> str:
    return "[" + ", ".join(f"{x:.3f}" for x in values) + "]"


def add_certify_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``sfsmc certify`` on the CLI's subparsers."""
    parser = subparsers.add_parser(
        "certify",
        help="check the settling time against T_max over many initial states and plants",
        description="Simulate SFSMC from many initial states (and plant draws) and report the "
        "settling times against T_max (paper, rigorous, tight), with a histogram, the worst "
        "case as a scenario for `sfsmc track`, divergence, saturation and throughput.",
    )
    parser.add_argument("target", help="a ROBOT or a SCENARIO (as for `sfsmc track`)")
    parser.add_argument(
        "--initial-states", type=int, required=True, metavar="N", help="initial states"
    )
    parser.add_argument(
        "--uncertainty-draws", type=int, default=1, metavar="K", help="true plants (default 1)"
    )
    parser.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    parser.add_argument("--executor", default="local", help="local (default) or dask://HOST:PORT")
    parser.add_argument("--workers", type=int, help="local worker processes (default: cores)")
    parser.add_argument("--out", help="campaign directory (default runs/<name>-certify-<time>)")
    parser.add_argument("--json", action="store_true", help="print summary.json on stdout")
    parser.add_argument("--resume", action="store_true", help="complete the campaign in --out")
    parser.add_argument("--duration", type=float, help="simulated time [s] (default: covers T_max)")
    parser.add_argument(
        "--velocity-range",
        type=float,
        default=DEFAULT_VELOCITY_RANGE,
        metavar="V",
        help=f"initial velocities in [-V, V] rad/s (default {DEFAULT_VELOCITY_RANGE:g})",
    )
    parser.add_argument(
        "--position-range",
        type=float,
        metavar="R",
        help="initial positions within q_d(0) +- R rad (default: anywhere within the limits)",
    )
    parser.add_argument(
        "--mass-range",
        type=float,
        nargs=2,
        default=DEFAULT_MASS_RANGE,
        metavar=("LOW", "HIGH"),
        help="factor on the true link masses of draws 2..K (default 0.9 1.1)",
    )
    parser.add_argument(
        "--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE, help="runs per chunk (default 100)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(run=run_certify)
    return parser


def run_certify(args: argparse.Namespace) -> int:
    """``sfsmc certify``: run the campaign, print the report (or summary.json)."""
    import sys

    bar = None
    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        def progress(done: int, total: int) -> None:
            nonlocal bar
            if bar is None:
                bar = tqdm(
                    total=total,
                    initial=done - 1,
                    desc="chunks",
                    file=sys.stderr,
                    leave=False,
                    disable=None,
                )
            bar.update(1)

    try:
        report = certify(
            args.target,
            initial_states=args.initial_states,
            uncertainty_draws=args.uncertainty_draws,
            seed=args.seed,
            executor=args.executor,
            workers=args.workers,
            out=args.out,
            resume=args.resume,
            duration=args.duration,
            velocity_range=args.velocity_range,
            position_range=args.position_range,
            mass_range=args.mass_range,
            chunk_size=args.chunk_size,
            progress=progress,
        )
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print(json.dumps(report.summary, indent=2))
    else:
        print(report)
        print(f"wrote {report.out}/")
    return 0
