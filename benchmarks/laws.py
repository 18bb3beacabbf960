"""Explicit against implicit SFSMC on each robot's default case: the README's comparison table.

For a bare robot name (``sfsmc track ROBOT``: 10 s at 1 kHz, the default move, eq 72 scaled to
the actuators, the 0.8 x mass nominal model, effort limits from the URDF) and for each
discretization (``--discretization explicit | implicit``), one run: IAE (eq 87) and ECI
(eq 88) from t = 2 s, the chattering index (mean |tau_k - tau_k-1|, averaged over the joints),
the chattering floor (the same index of the torque perfect tracking needs, tau_ID - d), the
peak commanded |tau_i| / effort_i, the settling times to delta and to 1e-3 rad, the final
max |e_i| and the law's T_max. A run that diverges says where.

``--sensing``: the second table, UR5 and Panda under one realistic sensor (an encoder of
2^20 counts per turn, 5e-5 rad of white noise, one sample of delay), one row per velocity
estimator and law: IAE, ECI, chattering, the RMS velocity error the controller saw, the peak
|tau| / effort and the saturated samples (6 s runs).

Run: ``python benchmarks/laws.py`` (``--quick``: paper_2dof and UR5 only, 3 s;
``--sensing``: the sensing table).
"""

from __future__ import annotations

import math
import sys

import numpy as np
from _common import table

from sfsmc.cases.track import track
from sfsmc.exceptions import SimulationError

ROBOTS = ("paper_2dof", "ur5", "panda", "z1", "xarm7")
SENSOR = {"position_resolution": 2 * math.pi / 2**20, "position_noise": 5e-5, "delay": 1}
ESTIMATORS = {
    "exact": {},
    "difference": {},
    "filtered": {"filter_cutoff": 50.0},
    "differentiator": {},
    "observer": {},
}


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


def _sensing_row(name: str, law: str, estimator: str) -> list[str]:
    sensing = {**SENSOR, "velocity": estimator, **ESTIMATORS[estimator]}
    try:
        run = track(name, discretization=law, duration=6.0, sensing=sensing)
    except SimulationError as error:
        return [name, estimator, law, *["-"] * 6, str(error).split(": ", 1)[-1][:40]]
    m = run.cases[0].metrics
    return [
        name,
        estimator,
        law,
        f"{m.iae:.3g}",
        f"{m.eci:.4g} ({m.eci_floor:.4g})",
        f"{np.mean(m.chattering):.3g}",
        f"{np.sqrt(np.mean(np.square(m.velocity_error_rms))):.3g}",
        f"{max(m.peak_effort_ratio):.2f}",
        f"{m.saturated_fraction:.1%}",
        f"{max(m.final_abs_error):.2g}",
    ]


def sensing_table() -> str:
    rows = [
        _sensing_row(name, law, estimator)
        for name in ("ur5", "panda")
        for estimator in ESTIMATORS
        for law in ("explicit", "implicit")
    ]
    header = [
        "robot",
        "velocity",
        "law",
        "IAE [rad]",
        "ECI (floor) [N m]",
        "chattering [N m]",
        "v error RMS [rad/s]",
        "max |tau|/effort",
        "saturated",
        "final |e| [rad]",
    ]
    return table(header, rows)


def main(argv: list[str]) -> None:
    if "--sensing" in argv:
        print(
            "SFSMC under 2^20 counts/turn, 5e-5 rad noise, 1 sample of delay; bare robot names, "
            "6 s at 1 kHz (filtered: 50 Hz; differentiator: Levant, order 1, L auto; observer: "
            "rate auto)"
        )
        print(sensing_table())
        return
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
