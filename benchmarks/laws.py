"""Explicit against implicit SFSMC on each robot's default case: the README's comparison table.

For a bare robot name (``sfsmc track ROBOT``: 10 s at 1 kHz, the default move, eq 72 scaled to
the actuators, the 0.8 x mass nominal model, effort limits from the URDF) and for each
discretization (``--discretization explicit | implicit``), one run: IAE (eq 87) and ECI
(eq 88) from t = 2 s, the chattering index (mean |tau_k - tau_k-1|, averaged over the joints),
the chattering floor (the same index of the torque perfect tracking needs, tau_ID - d), the
peak commanded |tau_i| / effort_i, the settling times to delta and to 1e-3 rad, the final
max |e_i| and the law's T_max. A run that diverges says where.

Run: ``python benchmarks/laws.py`` (``--quick``: paper_2dof and UR5 only, 3 s).
"""

from __future__ import annotations

import math
import sys

import numpy as np
from _common import table

from sfsmc.exceptions import SimulationError
from sfsmc.tracking import track

ROBOTS = ("paper_2dof", "ur5", "panda", "z1", "xarm7")


def _seconds(value: float) -> str:
    return "never" if not math.isfinite(value) else f"{value:.2f}"


def _row(name: str, discretization: str, duration: float) -> list[str]:
    try:
        run = track(name, discretization=discretization, duration=duration)
    except SimulationError as error:
        return [name, discretization, *["-"] * 7, "-", str(error).split(": ", 1)[-1][:48]]
    case = run.cases[0]
    m = case.metrics
    effort = max(m.peak_effort_ratio) if m.peak_effort_ratio else float("nan")
    verdict = case.verdict
    if verdict.failures:
        outcome = "; ".join(verdict.failures)[:48]
    elif case.design.t_max > duration:
        outcome = "T_max beyond the run"
    else:
        outcome = "settled by T_max"
    return [
        name,
        discretization,
        f"{m.iae:.3g}",
        f"{m.eci:.4g}",
        f"{np.mean(m.chattering):.3g} ({np.mean(m.chattering_floor):.2g})",
        f"{effort:.2f}",
        _seconds(m.settling_time_delta),
        _seconds(m.settling_time_tolerance),
        f"{max(m.final_abs_error):.2g}",
        f"{case.design.t_max:.2f}",
        outcome,
    ]


def main(argv: list[str]) -> None:
    quick = "--quick" in argv
    robots, duration = (ROBOTS[:2], 3.0) if quick else (ROBOTS, 10.0)
    rows = [_row(name, law, duration) for name in robots for law in ("explicit", "implicit")]
    header = [
        "robot",
        "law",
        "IAE [rad]",
        "ECI [N m]",
        "chattering (floor) [N m]",
        "max |tau|/effort",
        "to delta [s]",
        "to 1e-3 [s]",
        "final |e| [rad]",
        "T_max [s]",
        "outcome",
    ]
    print(f"SFSMC, bare robot names, {duration:g} s at 1 kHz (track ROBOT --discretization X)")
    print(table(header, rows))


if __name__ == "__main__":
    main(sys.argv[1:])
