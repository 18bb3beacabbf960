"""Pinocchio's ABA, RNEA and Coriolis matrix of one model, on one state or a batch of states.

:class:`Dynamics` is what the loops (the true plant) and the controllers (the nominal model)
call: arrays of shape (n,) go straight to ``pin.aba`` / ``pin.rnea``; arrays of shape (B, n)
go to ``abaInParallel`` / ``rneaInParallel`` on a ``ModelPool`` (Pinocchio >= 3), or to one
call per state (``backend = "loop"``). Configurations are Pinocchio's (length nq; see
:meth:`sfsmc.model.robot.Robot.configuration`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..exceptions import ScenarioError

BACKENDS = ("auto", "parallel", "loop")


def has_parallel_dynamics() -> bool:
    """Whether the bindings have ``ModelPool``, ``abaInParallel`` and ``rneaInParallel``."""
    return all(hasattr(pin, name) for name in ("ModelPool", "abaInParallel", "rneaInParallel"))


class Dynamics:
    """ABA, RNEA and C(q, v) s of one Pinocchio model on (n,) or (B, n) arrays.

    Args:
        model: The model (copied into a ``ModelPool`` by the parallel backend, on first use).
        backend: For batches: ``parallel`` (``abaInParallel`` / ``rneaInParallel``), ``loop``
            (one call per state), or ``auto`` (parallel when available).
        threads: Threads of the parallel backend (OpenMP); 1 when processes already share the
            cores.
    """

    def __init__(self, model: pin.Model, backend: str = "auto", threads: int = 1) -> None:
        if backend not in BACKENDS:
            raise ScenarioError(f"backend = {backend!r} is not one of {', '.join(BACKENDS)}")
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ScenarioError(f"threads = {threads!r} must be an integer >= 1")
        if backend == "auto":
            backend = "parallel" if has_parallel_dynamics() else "loop"
        elif backend == "parallel" and not has_parallel_dynamics():
            raise ScenarioError(
                f"backend = 'parallel' needs pin.ModelPool and pin.abaInParallel, which "
                f"Pinocchio {pin.__version__} does not have (use 'loop')"
            )
        self.model, self.backend, self.threads = model, backend, threads
        self.data = model.createData()
        self._pool: pin.ModelPool | None = None

    def aba(self, config: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Accelerations M^-1 (tau - C v - g) [rad/s^2]: (nq,), (n,), (n,) -> (n,), or batched."""
        if v.ndim == 1:
            return pin.aba(self.model, self.data, config, v, tau)
        if self.backend == "parallel":
            out = pin.abaInParallel(self.threads, self.pool, config.T, v.T, tau.T)
            return np.ascontiguousarray(out.reshape(self.model.nv, len(v)).T)  # (B,) if nv = 1
        return np.array(
            [pin.aba(self.model, self.data, *row) for row in zip(config, v, tau, strict=True)]
        )

    def rnea(self, config: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Torques M a + C v + g [N m]: (nq,), (n,), (n,) -> (n,), or batched."""
        if v.ndim == 1:
            return pin.rnea(self.model, self.data, config, v, a)
        if self.backend == "parallel":
            out = pin.rneaInParallel(self.threads, self.pool, config.T, v.T, a.T)
            return np.ascontiguousarray(out.reshape(self.model.nv, len(v)).T)
        return np.array(
            [pin.rnea(self.model, self.data, *row) for row in zip(config, v, a, strict=True)]
        )

    def crba(self, config: np.ndarray) -> np.ndarray:
        """M(q) by CRBA, upper triangle filled (the lower is not): (n, n), or (B, n, n)."""
        if config.ndim == 1:
            return pin.crba(self.model, self.data, config)
        out = np.empty((len(config), self.model.nv, self.model.nv))
        for b in range(len(config)):
            out[b] = pin.crba(self.model, self.data, config[b])
        return out

    def coriolis(self, config: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Pinocchio's Coriolis matrix C(q, v) (M_dot - 2C skew): (n, n), or (B, n, n)."""
        if v.ndim == 1:
            return pin.computeCoriolisMatrix(self.model, self.data, config, v)
        out = np.empty((len(v), self.model.nv, self.model.nv))
        for b in range(len(v)):
            out[b] = pin.computeCoriolisMatrix(self.model, self.data, config[b], v[b])
        return out

    @property
    def pool(self) -> pin.ModelPool:
        if self._pool is None:
            self._pool = pin.ModelPool(self.model, self.threads)
        return self._pool
