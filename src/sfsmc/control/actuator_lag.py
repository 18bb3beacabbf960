"""What the implicit law does about a first-order actuator lag it does not model (``[plant]
actuator_lag``): the sampled-loop analysis chooses for it, or the plant is refused before the
work.

The implicit law's step is deadbeat: it commands the torque that takes S to S+ within one
sample, and its time-delay estimate (readings item 27) reads last sample's mismatch as
uncertainty. Behind an actuator T tau_a' = tau - tau_a, part of each command arrives in the
next samples; the estimate reads that part as uncertainty and feeds it back, and above a lag
of about half a sample the loop alternates between the effort limits (measured on UR5, Panda
and Z1's default cases, 6 s, docs/plants.md: T = 0.5 dt tracks as without a lag, final |e| at
most 5e-5 rad; T = 0.6 dt saturates 66-97 % of the samples). The design's sampled-loop
analysis models the actuator (:func:`sfsmc.control.sampled_loop.loop_matrix`, its ``lag``):
with the default settings it puts the boundary between 0.5 and 0.6 ms, as measured, and it
chooses the reaching step and the estimate's filter that keep the loop contracting beyond.
What remains here is the refusal of a lag beyond what was measured to track.
"""

from __future__ import annotations

import math

from ..exceptions import GainError

#: A lag up to this share of the sampling period needs nothing (measured, module docstring).
FREE_LAG_SHARE = 0.5

#: The largest lag [s] the low-passed estimate was measured to track under (default cases of
#: UR5, Panda and Z1 at 1 kHz, docs/plants.md); a larger one is refused before the work.
MAX_LAG = 0.005


def check_actuator_lag(lag: float, dt: float, discretization: str = "implicit") -> None:
    """Refuse, before any work, a lag the law was not measured to track under.

    Raises:
        GainError: ``lag`` above :data:`MAX_LAG` for the implicit law; for the explicit law
            (the paper's, which saturates under a lag of one sample already: docs/plants.md)
            above :data:`FREE_LAG_SHARE` dt.
    """
    if not (math.isfinite(lag) and lag >= 0):
        raise GainError(f"plant.actuator_lag = {lag} must be a time constant >= 0 [s]")
    if discretization == "explicit" and lag > FREE_LAG_SHARE * dt:
        raise GainError(
            f"plant.actuator_lag = {lag:g} s is above {FREE_LAG_SHARE:g} x dt = "
            f"{FREE_LAG_SHARE * dt:g} s: the explicit law (the paper's) saturates behind it "
            "(docs/plants.md); use the implicit law, which low-passes its estimate for a lag"
        )
    if lag > MAX_LAG:
        raise GainError(
            f"plant.actuator_lag = {lag:g} s is above {MAX_LAG:g} s, the largest lag the "
            "implicit law was measured to track under (docs/plants.md)"
        )
