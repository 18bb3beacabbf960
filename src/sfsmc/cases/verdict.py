"""The verdict of a run: what it did that was not asked, as failures and warnings.

A failure sets the exit status (1) and ``"tracked": false``; a warning is printed and recorded.
Both are computed from what the run did (its metrics), never from what it was meant to do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.robot import Robot
from .metrics import Metrics

#: A run that saturates more than this share of its samples is not tracked.
SATURATED_LIMIT = 0.5
#: A tolerance reached only in the run's last share is reported (it may be a ripple crossing).
LATE_SHARE = 0.1


@dataclass(frozen=True)
class Verdict:
    """What a run did that was not asked: ``failures`` (the exit status says so) and
    ``warnings`` (printed, recorded), each a list of one-line texts."""

    failures: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    assumptions: tuple[tuple[str, bool | None], ...] = ()

    def to_dict(self) -> dict[str, list[str]]:
        return {"failures": list(self.failures), "warnings": list(self.warnings)}


def assess(
    plant: Robot | Any,
    metrics: Metrics,
    *,
    duration: float,
    effort_limits: bool,
    t_max: float | None = None,
    t_max_run: float | None = None,
    reaching: float | None = None,
    diverged: str | None = None,
) -> Verdict:
    """Did the run do what was asked? A run that did not says so (readings items 6, 36).

    Failures (exit status 1, ``"tracked": false``), whether or not the run covers T_max:

    * the run diverged (``diverged``: the reason; its arrays end there);
    * a joint went beyond its position limits by more than ``metrics.tolerance`` farther than
      it started (a start outside the limits is only a warning);
    * a joint's final error is larger than the larger of its initial error and delta: the run
      moved away from the reference;
    * more than :data:`SATURATED_LIMIT` of the samples saturated (the command sat on the effort
      box): the law was not in control;
    * the run covered T_max (the law's: eqs 46-48 for the explicit law, the implicit law's
      readings items 28, 37) but the error was not inside the ball |e_i| <= delta by T_max, or
      it covered ``t_max_run``, the bound from its own start, T_max(e0, v0), and settled after.

    The implicit law's T_max assumes (``IMPLICIT_ASSUMPTIONS``) an effort box that does not
    bind and sliding once S is reached; the verdict records whether the run kept to them
    (``assumptions``), and warns when a run settled in time while leaning on one that failed.

    Warnings: a run shorter than T_max (the claim is not checked), a start or an excursion
    outside the limits within the tolerance, commands above the URDF's effort limits (clipped
    when they are on: saturation), metrics taken over the whole run because it ends before
    ``start``.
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
    settle = metrics.settling_time_delta
    if t_max_run is not None and duration + 1e-9 >= t_max_run and not settle <= t_max_run:
        when = "never" if settle == float("inf") else f"only at {settle:.3f} s"
        failures.append(
            f"the error did not settle into |e_i| <= {metrics.delta:g} by T_max(e0, v0) = "
            f"{t_max_run:.3f} s, the bound from this run's own start ({when})"
        )
    assumptions: list[tuple[str, bool | None]] = []
    if reaching is not None:
        box = metrics.saturated_fraction == 0
        sliding = metrics.reaching_time <= reaching
        assumptions = [
            ("torque_box_not_binding", box),
            ("estimate_within_w", None),  # not measurable from the run's arrays
            ("sliding_once_reached", sliding),
        ]
        if not box and t_max is not None and settle <= t_max:
            warnings.append(
                f"T_max assumes an effort box that does not bind; it bound in "
                f"{_share(metrics.saturated_fraction)} of the samples (the run settled within "
                "T_max regardless)"
            )
    beyond = np.asarray(metrics.limit_excursion)
    start = np.asarray(metrics.initial_limit_excursion or np.zeros_like(beyond))
    if start.size and start.max() > 0:
        j = int(np.argmax(start))
        warnings.append(
            f"the run starts outside the joint limits: joint '{names[j]}' by {start[j]:.3g}"
        )
    left = beyond - start if beyond.size else beyond
    if left.size and left.max() > 0:
        j = int(np.argmax(left))
        text = f"left the joint limits: joint '{names[j]}' by {beyond[j]:.3g}"
        if left[j] > metrics.tolerance:
            failures.append(f"{text} (more than the tolerance {metrics.tolerance:g})")
        else:
            warnings.append(text)
    final, initial = np.asarray(metrics.final_abs_error), np.asarray(metrics.initial_abs_error)
    if final.size and initial.size:
        ball = metrics.joint_delta
        grew = final - np.maximum(initial, ball)
        if grew.max() > 0:
            j = int(np.argmax(grew))
            failures.append(
                f"joint '{names[j]}' ended {final[j]:.3g} off the reference, farther than it "
                f"started ({initial[j]:.3g}) and than delta = {ball[j]:g}"
            )
    if metrics.saturated_fraction > SATURATED_LIMIT:
        failures.append(
            f"{_share(metrics.saturated_fraction)} of the samples saturated on the effort box "
            f"(more than {SATURATED_LIMIT:.0%}): the law was not in control"
        )
    ratio = np.asarray(metrics.peak_effort_ratio)
    if metrics.over_effort_fraction > 0 and ratio.size:
        j = int(np.argmax(ratio))
        what = "clipped there (saturated)" if effort_limits else "applied: effort limits are off"
        warnings.append(
            f"the command exceeded the URDF effort limits in "
            f"{_share(metrics.over_effort_fraction)} of the samples (peak {ratio[j]:.3g}x on "
            f"joint '{names[j]}'), {what}"
        )
    late = metrics.settling_time_tolerance
    if math.isfinite(late) and late > (1.0 - LATE_SHARE) * duration and duration > 0:
        warnings.append(
            f"|e_i| reached the tolerance {metrics.tolerance:g} only at {late:.3f} s, in the last "
            f"{LATE_SHARE:.0%} of the run: a longer run would say whether it stays there"
        )
    if metrics.window_note:
        warnings.append(metrics.window_note)
    return Verdict(tuple(failures), tuple(warnings), tuple(assumptions))


def _share(fraction: float) -> str:
    """A fraction as a percentage that never rounds a non-zero share to 0.0 %."""
    return f"{fraction:.1%}" if fraction == 0 or fraction >= 1e-3 else f"{fraction:.2g} (< 0.1 %)"
