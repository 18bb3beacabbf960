"""What a reference that starts where the robot is changes, from anywhere in the joint limits.

``sfsmc certify ROBOT`` from N starts anywhere in the joint limits (velocities up to the URDF
limits), once with the bare name's reference (a quintic from the start pose, wherever the
robot is) and once with ``[reference] kind = "online"``: ruckig plans, from each run's measured
start, a jerk-limited motion to the same goal within the URDF's velocity limits
(``max_acceleration`` 2 rad/s^2, ``max_jerk`` 20 rad/s^3). Printed: settling to delta and to
1e-3 rad (p95, max), the peak |tau| / effort, the saturated samples, divergence and the starts
ruckig could not plan.

Run: ``python benchmarks/online.py`` (``--quick``: 8 starts on UR5).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from _common import table

from sfsmc.campaign.certify import certify
from sfsmc.cases.plan import build_plan

ROBOTS = ("ur5", "panda")


def _online_scenario(name: str, folder: Path) -> Path:
    """The bare name's case with its quintic replaced by an online motion to the same goal."""
    plan = build_plan(name)
    goal = plan.reference.evaluate(10.0)[0].reshape(-1).tolist()
    path = folder / f"{name}_online.toml"
    path.write_text(
        f'name = "{name}_online"\nrobot = "{name}"\n[reference]\nkind = "online"\n'
        f"waypoints = [{goal}]\nmax_acceleration = 2.0\nmax_jerk = 20.0\n"
    )
    return path


def _row(name: str, label: str, target, count: int, folder: Path) -> list[str]:
    report = certify(target, initial_states=count, duration=6.0, out=folder / f"{name}-{label}")
    s = report.summary

    def spread(key: str) -> str:
        d = s[key]
        return f"{d['p95']:.2f} / {d['max']:.2f}" if d["settled"] else "none"

    ratio = max(r for r in s["peak_effort_ratio"] if r is not None)
    return [
        name,
        label,
        spread("settling_time_delta"),
        spread("settling_time_tolerance"),
        f"{ratio:.2f}",
        f"{s['saturated_fraction']['median']:.1%} / {s['saturated_fraction']['max']:.1%}",
        str(s["diverged"]),
        str(s["unplanned"]),
    ]


def main(argv: list[str]) -> None:
    quick = "--quick" in argv
    robots, count = (ROBOTS[:1], 8) if quick else (ROBOTS, 50)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name in robots:
            rows.append(_row(name, "quintic", name, count, folder))
            rows.append(_row(name, "online", _online_scenario(name, folder), count, folder))
    header = [
        "robot",
        "reference",
        "to delta p95 / max [s]",
        "to 1e-3 p95 / max [s]",
        "max |tau|/effort",
        "saturated median / max",
        "diverged",
        "unplanned",
    ]
    print(
        f"certify from {count} starts anywhere in the limits, velocities up to the URDF limits, "
        "6 s at 1 kHz"
    )
    print(table(header, rows))


if __name__ == "__main__":
    main(sys.argv[1:])
