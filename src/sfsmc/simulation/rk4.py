"""The RK4 stage arithmetic of the closed loop's Python integrator, compiled.

:class:`sfsmc.simulation.loop.Integrator` advances the plant by classical RK4 steps with one
ABA call per stage; between two calls, the stage states and the final combination are a few
multiply-adds on vectors of 2-7 entries, which numpy would dispatch more slowly than Pinocchio
computes the dynamics. These two functions (numba, ``cache=True``) do each stretch in one call,
on one buffer holding the state and the three stages, flat over the runs of a batch. Checked
against MuJoCo (``tests/simulation/test_mujoco.py``) and the compiled plant step
(``tests/simulation/test_native.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def rk4_stage(state: np.ndarray, a: np.ndarray, c: float, stage: int) -> None:
    """The state of RK4 stage ``stage`` (2, 3 or 4) from the step's start and the last stage.

    ``state`` rows are q, v (the start), then q, v of stages 2, 3 and 4, flat over the runs;
    ``a`` the last stage's acceleration: q_s = q + c v_(s-1), v_s = v + c a (v_1 = v).
    """
    src = 1 if stage == 2 else 2 * stage - 3  # the velocity of the previous stage
    dst = 2 * stage - 2
    af = a.reshape(-1)
    for i in range(state.shape[1]):
        state[dst, i] = state[0, i] + c * state[src, i]
        state[dst + 1, i] = state[1, i] + c * af[i]


@njit(cache=True)
def rk4_combine(
    state: np.ndarray, a1: np.ndarray, a2: np.ndarray, a3: np.ndarray, a4: np.ndarray, h: float
) -> None:
    """The RK4 update of rows 0, 1 (q, v) in place: q += h/6 (v + 2 v2 + 2 v3 + v4),
    v += h/6 (a1 + 2 a2 + 2 a3 + a4)."""
    sixth = h / 6.0
    b1, b2, b3, b4 = a1.reshape(-1), a2.reshape(-1), a3.reshape(-1), a4.reshape(-1)
    for i in range(state.shape[1]):
        v = state[1, i]
        state[0, i] += sixth * (v + 2.0 * state[3, i] + 2.0 * state[5, i] + state[7, i])
        state[1, i] = v + sixth * (b1[i] + 2.0 * b2[i] + 2.0 * b3[i] + b4[i])
