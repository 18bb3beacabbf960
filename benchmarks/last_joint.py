"""Issue 19's velocity-error goal on Z1 and xArm7: each estimate's own velocity error per joint
under the noisy encoder, the last (lightest) joint apart (docs/measurements.md).

For Z1 and xArm7, behind 0, 1 and 2 samples: the default case (``sfsmc track ROBOT --sensing
...``, 10 s) with the raw difference, Levant's differentiator, the observer as shipped
(``observer_rate = "auto"``: a rate per joint from the disturbance, on the light last joints 30
to 50 times 1e4; ``observer_resonance = "auto"``: a mode at eq 72's 100 Hz tone on the light
joints), the observer without that mode, and the observer at 1e4 rad/s^3 on every joint
without it (the default two rounds before). Per row:
the RMS over the joints of each joint's own error (:func:`envelope.estimate_error_rms`), its
ratio to the difference run's (the envelope's measure), and to the raw difference of the same
run's own measured positions (the same record of noise), the last joint's error and the largest
other joint's, the final max |e| and the largest |e| over the last 2 s (how much of "final" is
the sample).

Run: ``python benchmarks/last_joint.py`` (about 4 minutes on 2 cores).
"""

from __future__ import annotations

import warnings

import numpy as np
from _common import table
from envelope import NOISY, estimate_error_rms, per_joint_estimate_error

from sfsmc.cases.track import track

ROBOTS = ("xarm7", "z1")


def rows_of(robot: str) -> list[list[str]]:
    setups = {
        "difference": {"velocity": "difference"},
        "differentiator": {"velocity": "differentiator"},
        "observer": {"velocity": "observer"},
        "observer, no tone": {"velocity": "observer", "observer_resonance": "none"},
        "observer, 1e4, no tone": {
            "velocity": "observer",
            "observer_rate": 1e4,
            "observer_resonance": "none",
        },
    }
    rows = []
    for delay in (0, 1, 2):
        base = None
        for label, setting in setups.items():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                run = track(robot, sensing={**setting, "delay": delay, **NOISY}, duration=10.0)
            result = run.cases[0].result
            joints = per_joint_estimate_error(result.v_measured, result.v, delay)
            total = estimate_error_rms(result.v_measured, result.v, delay)
            base = total if base is None else base
            raw = np.vstack([result.v_measured[:1], np.diff(result.q_measured, axis=0) / result.dt])
            same = estimate_error_rms(raw, result.v, delay)
            error = np.abs(result.e)
            tail = round(2.0 / result.dt)
            rows.append(
                [
                    robot,
                    str(delay),
                    label,
                    f"{total:.3g}",
                    f"{total / base:.2f}",
                    f"{total / same:.2f}",
                    f"{joints[-1]:.3g}",
                    f"{joints[:-1].max():.3g}",
                    f"{error[-1].max():.2g}",
                    f"{error[-tail:].max():.2g}",
                ]
            )
    return rows


if __name__ == "__main__":
    headers = (
        "robot",
        "delay",
        "velocity",
        "total [rad/s]",
        "/ diff. run",
        "/ same record",
        "last joint",
        "other joints <=",
        "final |e| [rad]",
        "last 2 s",
    )
    print(
        "Noisy encoder (2^20 counts, 5e-5 rad): each estimate's own velocity error RMS, the "
        "last joint apart; the default case, 10 s"
    )
    print(table(headers, [row for robot in ROBOTS for row in rows_of(robot)]))
