"""The verdict of a run: what it did that was not asked, as failures and warnings.

A failure sets the exit status (1) and ``"tracked": false``; a warning is printed and recorded.
Both are computed from what the run did (its metrics), never from what it was meant to do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.robot import Robot
from .metrics import Metrics


@dataclass(frozen=True)
class Verdict:
    """What a run did that was not asked: ``failures`` (the exit status says so) and
    ``warnings`` (printed, recorded), each a list of one-line texts."""

    failures: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, list[str]]:
        return {"failures": list(self.failures), "warnings": list(self.warnings)}


def assess(
    plant: Robot | Any,
    metrics: Metrics,
    *,
    duration: float,
    effort_limits: bool,
    t_max: float | None = None,
    diverged: str | None = None,
) -> Verdict:
    """Did the run do what was asked? A run that did not says so (readings item 6).

    A failure: the run diverged (``diverged``, the reason), or it covered T_max (eqs 46-48) but
    the error was not inside the ball |e_i| <= delta by T_max. Warnings: a run shorter than
    T_max (the claim is not checked), joints beyond their limits, commands above the URDF's
    effort limits (clipped when they are on: saturation), metrics taken over the whole run
    because it ends before ``start``.
    """
    failures, warnings = [], []
    names = plant.joint_names
    if diverged is not None:  # the run stopped there: the metrics are of the samples before
        failures.append(diverged)
    if t_max is not None and diverged is None:
        settle = metrics.settling_time_delta
        if duration + 1e-9 < t_max:
            warnings.append(
                f"the run ({duration:g} s) is shorter than T_max = {t_max:.3f} s: the "
                "fixed-time claim is not checked"
            )
        elif not settle <= t_max:
            when = "never" if settle == float("inf") else f"only at {settle:.3f} s"
            failures.append(
                f"the error did not settle into |e_i| <= {metrics.delta:g} by T_max = "
                f"{t_max:.3f} s ({when}; final |e| = {max(metrics.final_abs_error):.3g})"
            )
    beyond = np.asarray(metrics.limit_excursion)
    if beyond.size and beyond.max() > 0:
        j = int(np.argmax(beyond))
        warnings.append(f"left the joint limits: joint '{names[j]}' by {beyond[j]:.3g}")
    ratio = np.asarray(metrics.peak_effort_ratio)
    if metrics.over_effort_fraction > 0 and ratio.size:
        j = int(np.argmax(ratio))
        what = "clipped there (saturated)" if effort_limits else "applied: effort limits are off"
        warnings.append(
            f"the command exceeded the URDF effort limits in "
            f"{_share(metrics.over_effort_fraction)} of the samples (peak {ratio[j]:.3g}x on "
            f"joint '{names[j]}'), {what}"
        )
    if metrics.window_note:
        warnings.append(metrics.window_note)
    return Verdict(tuple(failures), tuple(warnings))


def _share(fraction: float) -> str:
    """A fraction as a percentage that never rounds a non-zero share to 0.0 %."""
    return f"{fraction:.1%}" if fraction == 0 or fraction >= 1e-3 else f"{fraction:.2g} (< 0.1 %)"
