"""A model-based velocity observer: the commanded torque through the nominal model, corrected
by the measured position (``[sensing] velocity = "observer"``).

The usual choice in robot control: the controller knows the torque it sent, so the nominal
model predicts the acceleration and only what the model misses has to be inferred from the
encoder. Per joint the observer estimates the position, the velocity and the acceleration d
the nominal model misses (a disturbance observer), as a steady-state Kalman filter of::

    q+ = q + h v + h^2/2 (a + d),    v+ = v + h (a + d),    d+ = d + w,    y = q + noise

with a = FD_hat(q_hat, v_hat, tau), the nominal model's forward dynamics (Pinocchio's ABA) of
the torque applied over the last sample, and the gains of
:func:`sfsmc.control.measurement.observer_gains` (the noise from the encoder's noise and step,
the random walk w from ``observer_rate``). Each sample: predict with the model, then correct
by the innovation r = y - q_predicted::

    q_hat = q- + l_q r,    v_hat = v- + (l_v / h) r,    d_hat = d- + (l_d / h^2) r

A joint may also model one tone of the disturbance (``observer_resonance``, an internal model):
the missed acceleration is then d + r1, with (r1, r2) rotating at its omega and corrected by
(l_1 / h^2) r and (l_2 / h^2) r; over a sample the mode moves v and q by the exact integrals of
:func:`sfsmc.control.measurement.resonance_coefficients`. A joint without one runs the three
equations above, in the same arithmetic as before the mode existed.

On the nominal model it lags the velocity by nothing (the prediction is exact), so the law's
measurement chain models it as G = 1 (:mod:`sfsmc.control.measurement`); under model mismatch
its error dynamics are part of the sampled-loop analysis (:mod:`sfsmc.control.sampled_loop`),
which models these same three equations. The arithmetic of a sample is one compiled function
(:func:`observer_step`) around the one ABA call; for one run with the compiled plant step both
are one C call (``sfsmc_observer_step``, the same arithmetic in the same order), and in the
loop the encoder and the delay line join them (:meth:`JointObserver.bind_run`,
``sfsmc_observer_sample``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import njit

from ..exceptions import ScenarioError

#: a = acceleration(q, v, tau): the nominal model's forward dynamics, (n,) or (B, n) arrays.
Acceleration = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@njit(cache=True)
def observer_step(
    state: np.ndarray,
    a: np.ndarray,
    y: np.ndarray,
    gains: np.ndarray,
    h: float,
    resonance: np.ndarray,
) -> None:
    """One predict-correct step of every joint, in place (module docstring).

    state: (5, N) rows q_hat, v_hat, d_hat, r1, r2; a: the model's acceleration (N,); y: the
    measured positions (N,); gains: (5, N), rows l_q, l_v, l_d, l_1, l_2 of each joint;
    resonance: (6, N), rows c, s, k_q1, k_q2, k_v1, k_v2 of each joint's mode
    (:func:`sfsmc.control.measurement.resonance_coefficients`), all 0 where it has none.
    """
    for i in range(state.shape[1]):
        l_q, l_v, l_d = gains[0, i], gains[1, i], gains[2, i]
        acceleration = a[i] + state[2, i]
        q_pred = state[0, i] + h * state[1, i] + 0.5 * h * h * acceleration
        v_pred = state[1, i] + h * acceleration
        c, s = resonance[0, i], resonance[1, i]
        moving = c != 0.0 or s != 0.0
        if moving:  # the tone's mode: its integrals over the sample, then its rotation
            r1, r2 = state[3, i], state[4, i]
            q_pred += resonance[2, i] * r1 + resonance[3, i] * r2
            v_pred += resonance[4, i] * r1 + resonance[5, i] * r2
            r1_pred, r2_pred = c * r1 + s * r2, c * r2 - s * r1
        r = y[i] - q_pred
        state[0, i] = q_pred + l_q * r
        state[1, i] = v_pred + l_v / h * r
        state[2, i] = state[2, i] + l_d / (h * h) * r
        if moving:
            state[3, i] = r1_pred + gains[3, i] / (h * h) * r
            state[4, i] = r2_pred + gains[4, i] / (h * h) * r


class JointObserver:
    """The observer of the module docstring for one run (n,) or a batch (B, n).

    Args:
        gains: (l_q, l_v, l_d) (:func:`sfsmc.control.measurement.observer_gains`), the same
            for every joint, or (3, N) with N = prod(shape): each joint's; five rows with a
            resonant mode's (l_1, l_2).
        dt: The sampling period h [s].
        acceleration: The nominal model's forward dynamics.
        shape: (n,) or (B, n).
        resonance: (6, N) or (6,): each joint's mode (:func:`sfsmc.control.measurement.
            resonance_coefficients`); None: none.
        compiled: The nominal model's compiled plant step (:mod:`sfsmc.simulation.
            plant_step`): one run's sample is then one C call (its ABA and the arithmetic of
            :func:`observer_step`, the same numbers), and :meth:`bind_run` puts the encoder
            and the delay line in that call too. None, or a batch: a Pinocchio call from
            Python and a numba one.
    """

    def __init__(
        self,
        gains: tuple[float, float, float],
        dt: float,
        acceleration: Acceleration,
        shape: tuple[int, ...],
        compiled=None,
        resonance=None,
    ) -> None:
        size = int(np.prod(shape))
        gains = np.asarray(gains, dtype=float)
        rows = gains.shape[0] if gains.ndim else 0
        if (
            rows not in (3, 5)
            or gains.shape not in ((rows,), (rows, size))
            or not np.all(np.isfinite(gains))
        ):
            raise ScenarioError(
                f"observer gains = {gains.tolist()!r} must be three (or five, with a resonant "
                f"mode) finite numbers, or as many rows of {size}"
            )
        full = np.zeros((5, size))
        full[:rows] = np.broadcast_to(gains.reshape(rows, -1), (rows, size))
        self.gains = full
        modes = np.zeros((6, size))
        if resonance is not None:
            modes[...] = np.broadcast_to(np.asarray(resonance, float).reshape(6, -1), (6, size))
        self.resonance = modes
        self.dt, self.acceleration, self.shape = float(dt), acceleration, shape
        self._state = np.zeros((5, size))
        self._views = tuple(row.reshape(shape) for row in self._state)
        self._compiled = self._plant = None
        if compiled is not None and len(shape) == 1:
            self._measured, self._applied = np.zeros(shape), np.zeros(shape)
            self._plant = compiled
            self._compiled = compiled.bind_observer(
                self._state, self._measured, self._applied, self.gains, self.dt, self.resonance
            )

    def reset(self, q0: np.ndarray, v0: np.ndarray) -> None:
        """Start from the first measured position and the initial velocity, d_hat = 0 (and
        the mode at rest)."""
        self._state[0] = np.asarray(q0, dtype=float).reshape(-1)
        self._state[1] = np.asarray(v0, dtype=float).reshape(-1)
        self._state[2:] = 0.0

    @property
    def velocity(self) -> np.ndarray:
        """v_hat [rad/s or m/s], a view of the state."""
        return self._views[1]

    def update(self, y: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The estimate at this sample from its measured position ``y`` and the torque applied
        over the last sample; returns a new array of v_hat."""
        if self._compiled is not None:
            self._measured[...], self._applied[...] = y, tau
            self._compiled()
            return self._views[1].copy()
        q_hat, v_hat = self._views[:2]
        a = np.asarray(self.acceleration(q_hat, v_hat, tau), dtype=float).reshape(-1)
        y = np.asarray(y, dtype=float).reshape(-1)
        observer_step(self._state, a, y, self.gains, self.dt, self.resonance)
        return self._views[1].copy()

    def bind_run(self, true_position, noise, std, resolution, torques, seen, delay):
        """One run's encoder, this observer and the delay line in one C call per sample
        (:meth:`sfsmc.simulation.plant_step.plant.NativePlant.bind_run`, its arguments);
        returns ``sample(k)``, or None without a compiled plant step. Call it after the first
        sample's :meth:`reset`."""
        if self._plant is None:
            return None
        return self._plant.bind_run(true_position, noise, std, resolution, torques, seen, delay)
