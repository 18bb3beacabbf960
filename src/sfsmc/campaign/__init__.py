"""``sfsmc certify``: the fixed-time claim checked over many initial states and plant draws.

The paper's headline (Theorem 2, eqs 46-48) is that every initial state reaches the ball |e_i| <=
delta within T_max. :func:`certify` checks it on a robot: it takes the base case of ``sfsmc track``
(reference, disturbance, gains, form and settings, from :func:`sfsmc.cases.track.plan_for_robot` or
:func:`sfsmc.cases.track.plan_from_scenario`), designs the controller once
(:func:`sfsmc.control.design.design`: the nominal model and the bounds stay fixed), then simulates N
initial states on each of K true plants:

* initial positions: scrambled Sobol points within the joint limits (a revolute range wider than
  a turn cut to one turn, as :func:`sfsmc.model.bounds.sampling_box`); velocities uniform in
  [-velocity_range, velocity_range] [rad/s] (the same Sobol sequence, seeded; by default up
  to each joint's URDF velocity limit);
* plant draws: draw 0 is the URDF itself; draws 1..K-1 scale every link's mass and inertia of the
  TRUE model by a factor uniform in ``mass_range`` (seeded), the nominal model unchanged
  (:func:`sfsmc.simulation.batch.scale_model_masses`).

Runs are split into chunks of consecutive runs on one plant draw; a chunk carries its own inputs, so
its result depends on nothing else: not on the executor, the number of workers, nor the order chunks
finish in. Each chunk runs as one batch (:func:`sfsmc.simulation.batch.simulate_batch`) on an
executor: a local pool of worker processes (default; a worker that dies is replaced and only its
chunk is retried), any :class:`concurrent.futures.Executor`, or a Dask cluster
(``dask.distributed.Client`` or ``"dask://HOST:PORT"``; Dask itself reschedules the tasks of a
worker that dies). Every finished chunk is written at once to ``out/chunks/chunk-NNNNN.npz``, so an
interrupted campaign keeps what it finished and ``resume=True`` completes it.

What "settling time" means (readings item 6): the first time after which every |e_i| <= delta for
the rest of the run: the ball T_max bounds, assuming ideal sliding (S = 0 once reached). Inside
the ball convergence is only asymptotic (the settling time to a tolerance is reported beside
it), and with tanh switching S only reaches a neighbourhood of 0. A run that never settles
within the simulated duration counts as not within any T_max.

Imports: :mod:`sfsmc.cases` and every layer below it; never :mod:`sfsmc.viz` or
:mod:`sfsmc.cli` (``tests/test_layers.py``).
"""

from ..exceptions import CampaignError, ScenarioError
from ..settings import DEFAULT_CHUNK_SIZE, DEFAULT_MASS_RANGE
from .certify import DURATION_MARGIN, certify, default_duration
from .chunks import (
    RUN_FIELDS,
    CampaignContext,
    Chunk,
    closed_loop,
    make_chunks,
    run_chunk,
)
from .executors import CONNECT_TIMEOUT, MAX_RETRIES, LocalPool, connect_dask, parse_executor
from .report import SETTLING_MEANING, CertifyReport, format_report, plot_histogram, worst_run
from .sampling import (
    sample_initial_states,
    sample_mass_factors,
)
from .worst_case import toml_text, write_worst_scenario

__all__ = [
    "CONNECT_TIMEOUT",
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_MASS_RANGE",
    "DURATION_MARGIN",
    "MAX_RETRIES",
    "RUN_FIELDS",
    "SETTLING_MEANING",
    "CampaignContext",
    "CampaignError",
    "CertifyReport",
    "Chunk",
    "LocalPool",
    "ScenarioError",
    "certify",
    "closed_loop",
    "connect_dask",
    "default_duration",
    "format_report",
    "make_chunks",
    "parse_executor",
    "plot_histogram",
    "run_chunk",
    "sample_initial_states",
    "sample_mass_factors",
    "toml_text",
    "worst_run",
    "write_worst_scenario",
]
