"""The measurement envelope: where the implicit law tracks under delay, estimated velocity and
noise, and where the design refuses (issue 19's table).

For UR5, Panda, Z1 and xArm7, every velocity estimator (exact, difference, filtered at 50 Hz,
Levant's differentiator, the observer) x a delay of 0, 1, 2 and 5 samples x two sensors (clean:
the true position; noisy: an encoder of 2^20 counts per turn with 5e-5 rad of white noise).
Per cell:

- ``accepted`` or ``refused``, with the spectral radius of the design's sampled-loop analysis
  (:mod:`sfsmc.control.sampled_loop`; a refusal's radius is the one of the settings as given)
  and, if accepted, its margin: how far Lambda = M^-1 M_hat may move beyond the bounds' range
  before the loop goes unstable (a radius near 1 - lambda dt is the sliding surface's own slow
  pole, not a loop near its edge);
- ``sfsmc certify ROBOT --initial-states 50 --duration 6 --sensing ...``: diverged runs, runs
  the verdict failed (:func:`sfsmc.cases.verdict.assess`), the worst settling time to delta
  against the T_max the design prints, the peak |tau| / effort over the starts (velocities
  anywhere within the URDF limits, each run's quintic from its own start in the limits);
- the default case (``sfsmc track ROBOT --sensing ...``, 10 s): its final max |e|, chattering
  (mean |tau_k - tau_k-1| of its noisiest joint) and RMS velocity error (the root mean square
  over the joints of each joint's RMS of v_measured - v), and the estimate's own error, the
  same against the velocity at the sample it measured (:func:`estimate_error_rms`).

A second table puts each estimator's own error under the noisy encoder against the raw
difference's, per robot and delay (the issue's goal: the differentiator and the observer at
most half of it).

Any cell is ``sfsmc certify ROBOT --initial-states 50 --duration 6 --sensing
velocity=V,delay=D[,position_resolution=5.99e-06,position_noise=5e-05][,filter_cutoff=50]``.

Run: ``python benchmarks/envelope.py`` (about an hour on 2 cores; finished cells are kept in
``--cache FILE``, default ``envelope-cells.json``, so an interrupted run resumes;
``--quick``: UR5, delays 0 and 1, 4 starts of 2 s, to check that it runs).
"""

from __future__ import annotations

import json
import math
import re
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
from _common import table

from sfsmc.campaign.certify import certify
from sfsmc.cases.track import track
from sfsmc.exceptions import SensingError

ROBOTS = ("ur5", "panda", "z1", "xarm7")
ESTIMATORS = ("exact", "difference", "filtered", "differentiator", "observer")
DELAYS = (0, 1, 2, 5)
NOISY = {"position_resolution": 2 * math.pi / 2**20, "position_noise": 5e-5}
SENSORS = {"clean": {}, "noisy": NOISY}
FILTER_CUTOFF = 50.0  # [Hz], the filtered difference's cutoff

HEADERS = (
    "robot",
    "sensor",
    "velocity",
    "delay",
    "design (radius, margin)",
    "diverged",
    "failed",
    "worst to delta / T_max [s]",
    "peak |tau|/effort",
    "default final |e| [rad]",
    "chattering [N m]",
    "v error RMS [rad/s]",
    "estimate error RMS [rad/s]",
)


def per_joint_estimate_error(v_measured: np.ndarray, v: np.ndarray, delay: int) -> np.ndarray:
    """Each joint's RMS of v_measured_k - v_(k - delay) [rad/s]: the estimator's own error
    against the velocity at the sample it measured (the delay line hands the first sample's
    values out before the start), the delay's transport left out; it is the same for every
    estimator, and grows to dominate the error against today's v."""
    then = v[np.maximum(np.arange(len(v)) - delay, 0)]
    return np.sqrt(np.mean(np.square(v_measured - then), axis=0))


def estimate_error_rms(v_measured: np.ndarray, v: np.ndarray, delay: int) -> float:
    """RMS over the joints of :func:`per_joint_estimate_error`."""
    per_joint = per_joint_estimate_error(v_measured, v, delay)
    return math.sqrt(float(np.mean(np.square(per_joint))))


def sensing(estimator: str, delay: int, sensor: str) -> dict:
    """The ``[sensing]`` table of a cell."""
    extra = {"filter_cutoff": FILTER_CUTOFF} if estimator == "filtered" else {}
    return {"velocity": estimator, "delay": delay, **SENSORS[sensor], **extra}


def cell(name: str, estimator: str, delay: int, sensor: str, starts: int, duration: float):
    """One row of the table (a list of printed cells)."""
    settings = sensing(estimator, delay, sensor)
    head = [name, sensor, estimator, str(delay)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            run = track(name, sensing=settings, duration=10.0)
        except SensingError as error:
            radius = re.search(r"spectral radius ([0-9.]+)", str(error))
            return [*head, f"refused ({radius.group(1) if radius else '?'})", *["-"] * 8]
        case = run.cases[0]
        with tempfile.TemporaryDirectory() as folder:
            report = certify(
                name,
                initial_states=starts,
                duration=duration,
                sensing=settings,
                out=Path(folder) / "campaign",
                workers=2,
            )
    s = report.summary
    m = case.metrics
    settle = s["worst_settling_time"]
    ratios = [r for r in s["peak_effort_ratio"] if r is not None] + [0.0]
    loop = case.design.loop
    radius = loop.analysis.radius if loop is not None else float("nan")
    margin = loop.analysis.margin if loop is not None else float("nan")
    noisiest = int(np.argmax(m.chattering))
    velocity_rms = math.sqrt(float(np.mean(np.square(m.velocity_error_rms or (0.0,)))))
    result = case.result
    own_rms = (
        0.0 if result.v_measured is None else estimate_error_rms(result.v_measured, result.v, delay)
    )
    return [
        *head,
        f"accepted ({radius:.3f}, x{margin:.3g})",
        f"{s['diverged']}/{s['runs']}",
        f"{s['verdict']['failed']}/{s['runs']}",
        f"{'never' if settle is None else f'{settle:.2f}'} / {case.design.t_max:.2f}",
        f"{max(ratios):.2f}",
        f"{max(m.final_abs_error):.2g}" + (" (failed)" if case.verdict.failures else ""),
        f"{m.chattering[noisiest]:.3g}",
        f"{velocity_rms:.3g}",
        f"{own_rms:.3g}",
    ]


def main(argv: list[str]) -> None:
    quick = "--quick" in argv
    cache = Path(argv[argv.index("--cache") + 1]) if "--cache" in argv else None
    robots, delays = (("ur5",), (0, 1)) if quick else (ROBOTS, DELAYS)
    starts, duration = (4, 2.0) if quick else (50, 6.0)
    cache = cache or (None if quick else Path("envelope-cells.json"))
    done: dict[str, list[str]] = json.loads(cache.read_text()) if cache and cache.exists() else {}
    rows = []
    for name in robots:
        for sensor in SENSORS:
            for estimator in ESTIMATORS:
                for delay in delays:
                    key = f"{name}/{sensor}/{estimator}/{delay}"
                    if key not in done:
                        done[key] = cell(name, estimator, delay, sensor, starts, duration)
                        if cache:
                            cache.write_text(json.dumps(done, indent=1))
                    rows.append(done[key])
                    print("  ".join(done[key]), file=sys.stderr, flush=True)
    print(
        f"The implicit law under measurements: {starts} starts anywhere in the joint limits "
        f"({duration:g} s each, velocities to the URDF limits, each run its own quintic), then "
        "the default case (10 s at 1 kHz); noisy: "
        "2^20 counts per turn and 5e-5 rad of white noise; filtered: 50 Hz"
    )
    print(table(HEADERS, rows))
    print()
    print(summary(rows, delays))
    print()
    print(against_difference(rows, delays))


def summary(rows: list[list[str]], delays) -> str:
    """The default estimator's cells, one line per robot and sensor: runs not tracked of the
    campaign and the default case's final |e| per delay (the README's table)."""
    by_key = {(r[0], r[1], r[2], r[3]): r for r in rows}
    lines = []
    for name, sensor in dict.fromkeys((r[0], r[1]) for r in rows):
        cells = []
        for delay in delays:
            row = by_key.get((name, sensor, "observer", str(delay)))
            if row is None or row[4].startswith("refused"):
                cells.append(row[4] if row else "-")
            else:
                cells.append(f"{row[6]}, {row[9]}")
        lines.append([name, sensor, *cells])
    headers = ["robot", "sensor", *[f"delay {d}: failed, final |e|" for d in delays]]
    return (
        "velocity = observer (the default under noise or delay): runs not tracked of the "
        "campaign, the default case's final |e| [rad]\n" + table(headers, lines)
    )


def against_difference(rows: list[list[str]], delays) -> str:
    """The differentiator's and the observer's own velocity error over the raw difference's,
    noisy encoder, per robot and delay."""
    by_key = {(r[0], r[1], r[2], r[3]): r for r in rows}
    lines = []
    for name in dict.fromkeys(r[0] for r in rows):
        for estimator in ("differentiator", "observer"):
            cells = []
            for delay in delays:
                mine = by_key.get((name, "noisy", estimator, str(delay)))
                raw = by_key.get((name, "noisy", "difference", str(delay)))
                if mine is None or raw is None or "-" in (mine[-1], raw[-1]):
                    cells.append("-")
                else:
                    cells.append(f"{float(mine[-1]) / float(raw[-1]):.2f}")
            lines.append([name, estimator, *cells])
    headers = ["robot", "velocity", *[f"delay {d}" for d in delays]]
    return (
        "Noisy encoder: the estimate's own velocity error RMS over the raw difference's (goal: "
        "at most 0.5)\n" + table(headers, lines)
    )


if __name__ == "__main__":
    main(sys.argv[1:])
