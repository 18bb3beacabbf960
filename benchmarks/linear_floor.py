"""How far below the raw difference a velocity estimate from the encoder alone can go: issue 19's
velocity-error goal against a linear filter of the measured positions fitted with hindsight
(docs/measurements.md, "What the encoder allows").

For UR5, Panda, Z1 and xArm7, behind 0, 1, 2 and 5 samples, under the noisy encoder (2^20
counts, 5e-5 rad), the default case (10 s, as ``benchmarks/envelope.py``) is run with the raw
difference, Levant's differentiator and the observer. Each estimate's own error is taken as the
envelope takes it (against the velocity at the sample it measured). On the difference run's own
record, per joint, the N-tap filter v_k = sum_(i=1..N-1) c_i (q_(k-i) - q_k) (a shift of the
positions leaves it unchanged, as it does the difference) is fitted by least squares to the true
velocity over the first 5 s and evaluated over the last 5 s, against the raw difference of the
same samples. No online estimator knows the true velocity, so the fitted filter is a yardstick,
not a design: it says what the encoder's samples hold, and how much of it a differentiator that
knows only |q''| <= L (Levant's) leaves unused.

Run: ``python benchmarks/linear_floor.py`` (about 12 minutes on 2 cores).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from _common import table
from envelope import DELAYS, NOISY, ROBOTS, per_joint_estimate_error

from sfsmc.cases.track import track

TAPS = (10, 20)
FIT_SECONDS = 5.0  # fitted on the first 5 s of the 10 s record, evaluated on the rest


def rms(per_joint: np.ndarray) -> float:
    """RMS over the joints of per-joint RMS errors."""
    return math.sqrt(float(np.mean(np.square(per_joint))))


def seen_velocity(v: np.ndarray, delay: int) -> np.ndarray:
    """v_(k - delay): the velocity at the sample each row measured (envelope's measure)."""
    return v[np.maximum(np.arange(len(v)) - delay, 0)]


def fitted_filter_error(q: np.ndarray, target: np.ndarray, taps: int, split: int) -> np.ndarray:
    """Per joint, the RMS error over rows ``split:`` of the ``taps``-tap filter of the positions
    ``q`` (rows: samples) fitted by least squares to ``target`` over rows ``taps:split``."""
    errors = np.empty(q.shape[1])
    rows = np.arange(taps, len(q))
    for j in range(q.shape[1]):
        lags = np.stack([q[rows - i, j] - q[rows, j] for i in range(1, taps)], axis=1)
        fit = rows < split
        coefficients, *_ = np.linalg.lstsq(lags[fit], target[rows[fit], j], rcond=None)
        residual = lags[~fit] @ coefficients - target[rows[~fit], j]
        errors[j] = math.sqrt(float(np.mean(np.square(residual))))
    return errors


def run(robot: str, velocity: str, delay: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        outcome = track(robot, sensing={"velocity": velocity, "delay": delay, **NOISY}, duration=10)
    return outcome.cases[0].result


def row(robot: str, delay: int) -> list[str]:
    results = {v: run(robot, v, delay) for v in ("difference", "differentiator", "observer")}
    raw = results["difference"]
    split = round(FIT_SECONDS / raw.dt)
    target = seen_velocity(raw.v, delay)

    def own(result, start: int) -> np.ndarray:
        error = result.v_measured[start:] - seen_velocity(result.v, delay)[start:]
        return np.sqrt(np.mean(np.square(error), axis=0))

    whole = {v: rms(per_joint_estimate_error(r.v_measured, r.v, delay)) for v, r in results.items()}
    late = {v: rms(own(r, split)) for v, r in results.items()}
    difference = np.vstack([raw.v_measured[:1], np.diff(raw.q_measured, axis=0) / raw.dt])
    same_record = np.sqrt(np.mean(np.square(difference[split:] - target[split:]), axis=0))
    fitted = {n: fitted_filter_error(raw.q_measured, target, n, split) for n in TAPS}
    return [
        robot,
        str(delay),
        f"{whole['differentiator'] / whole['difference']:.2f}",
        f"{whole['observer'] / whole['difference']:.2f}",
        f"{late['differentiator'] / late['difference']:.2f}",
        f"{late['observer'] / late['difference']:.2f}",
        *(f"{rms(fitted[n]) / rms(same_record):.2f}" for n in TAPS),
        f"{fitted[TAPS[-1]][-1] / same_record[-1]:.2f}",
        f"{rms(same_record):.3g}",
    ]


if __name__ == "__main__":
    headers = (
        "robot",
        "delay",
        "differentiator (run)",
        "observer (run)",
        "differentiator (last 5 s)",
        "observer (last 5 s)",
        *(f"fitted {n} taps" for n in TAPS),
        f"fitted {TAPS[-1]}, last joint",
        "difference, last 5 s [rad/s]",
    )
    print(
        "Noisy encoder (2^20 counts, 5e-5 rad): each estimate's own velocity error RMS over the "
        "raw difference's (goal: at most 0.5); the default case, 10 s; fitted: a linear filter "
        "of the difference run's positions, least squares on its first 5 s, evaluated on its "
        "last 5 s against the raw difference of the same samples"
    )
    print(table(headers, [row(robot, delay) for robot in ROBOTS for delay in DELAYS]))
