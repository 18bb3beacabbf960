"""What a closed-loop run returns: the arrays of one run, sample by sample.

:class:`SimulationResult` is written by :func:`sfsmc.simulation.loop.simulate` (and, for one run of
a batch, by :meth:`sfsmc.simulation.batch.BatchResult.simulation_result`), read by the metrics, the
figures and the viewer, and saved as ``trajectory.npz``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: The per-sample arrays of a :class:`SimulationResult`, in trajectory.npz order.
ARRAY_FIELDS = ("t", "q", "v", "q_d", "v_d", "a_d", "tau", "tau_commanded", "e", "S", "disturbance")

#: Arrays a run has only in some set-ups (the law's saturation flags, the measurements).
OPTIONAL_FIELDS = ("law_saturated", "q_measured", "v_measured")

#: A joint velocity above this is divergence [rad/s or m/s].
DIVERGENCE_VELOCITY = 1e4


@dataclass
class SimulationResult:
    """Arrays of one closed-loop run, one row per control sample (times ``t``).

    Shapes: ``t`` (K+1,); every other array (K+1, n). ``tau`` is the torque the controller
    commanded at each sample (after the effort limits, when applied) and held until the next;
    its last row is the command at the final state, never applied. ``S`` is the sliding
    variable (eq 36) when the controller reports one, else NaN. ``disturbance`` is d(t_k).
    ``law_saturated`` (K+1,) marks the samples where the law itself saturated its correction
    at the efforts (the implicit law does, inside; None when the controller does not say).
    ``q_measured`` and ``v_measured`` (K+1, n) are what the controller saw at each sample when
    a sensing model stood between it and the plant (``[sensing]``; None: the true state).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_d: np.ndarray
    v_d: np.ndarray
    a_d: np.ndarray
    tau: np.ndarray
    tau_commanded: np.ndarray
    e: np.ndarray
    S: np.ndarray
    disturbance: np.ndarray
    joint_names: tuple[str, ...]
    dt: float
    substeps: int
    controller: str
    law_saturated: np.ndarray | None = None
    q_measured: np.ndarray | None = None
    v_measured: np.ndarray | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def saturated(self) -> np.ndarray:
        """Samples where the effort limit clipped at least one joint's command, or the law
        saturated its correction at the efforts."""
        clipped = np.any(self.tau != self.tau_commanded, axis=1)
        return clipped if self.law_saturated is None else clipped | self.law_saturated

    def arrays(self) -> dict[str, np.ndarray]:
        """The per-sample arrays by name (what trajectory.npz holds)."""
        return {name: getattr(self, name) for name in ARRAY_FIELDS}

    def save(self, path: str | Path) -> Path:
        """Write ``trajectory.npz`` (all arrays plus joint names, dt, substeps) to ``path``."""
        path = Path(path)
        extra = {
            name: getattr(self, name) for name in OPTIONAL_FIELDS if getattr(self, name) is not None
        }
        np.savez(  # not compressed: float64 samples shrink by 40 % at a cost of 0.5 s a run
            path,
            **self.arrays(),
            **extra,
            joint_names=np.array(self.joint_names),
            dt=self.dt,
            substeps=self.substeps,
            controller=self.controller,
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        return cls(
            **{name: arrays[name] for name in ARRAY_FIELDS},
            joint_names=tuple(str(x) for x in arrays["joint_names"]),
            dt=float(arrays["dt"]),
            substeps=int(arrays["substeps"]),
            controller=str(arrays["controller"]),
            **{name: arrays.get(name) for name in OPTIONAL_FIELDS},
        )
