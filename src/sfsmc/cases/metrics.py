"""Performance indices of a closed-loop run (eqs 87-88 and the usual control-engineering ones).

The paper calls eq 87 "IAE" although it is an RMS error (readings item 10); sfsmc keeps the
paper's name in tables (``iae``) and says what it is here. Both eq 87 and eq 88 are taken over
the samples with t >= ``start`` (the paper: 2 s). ECI has a floor no tracking controller can
beat: the RMS of the exact inverse-dynamics torque of the true plant along the reference minus
the disturbance it must cancel (readings item 10); it is reported beside ECI.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from ..model.plant import Plant
from ..model.robot import Robot
from ..simulation.results import SimulationResult


@dataclass(frozen=True)
class Metrics:
    """Indices of one run. Times [s], errors [rad], torques [N m].

    Attributes:
        iae: Eq 87, sqrt(mean_k ||e_k||^2) for t_k >= start (the paper's "IAE", an RMS error).
        eci: Eq 88, sqrt(mean_k ||tau_k||^2) for t_k >= start.
        eci_floor: The same RMS of tau_ID(t) - d(t), tau_ID the true plant's inverse dynamics
            along the reference: the ECI of perfect tracking.
        max_abs_error: max_k |e_i| per joint over the whole run.
        max_abs_error_after_start: the same for t >= start.
        settling_time_delta: First time after which every |e_i| <= delta for the rest of the
            run (the ball T_max bounds); inf if never.
        settling_time_tolerance: The same for |e_i| <= tolerance.
        reaching_time: First time after which ||S|| <= s_tolerance for the rest of the run.
        max_abs_torque: max_k |tau_i| per joint (applied torque).
        chattering: mean_k |tau_k - tau_{k-1}| per joint [N m per sample].
        chattering_floor: The same of tau_ID(t) - d(t): the torque variation perfect tracking
            needs (eq 72's 100 Hz term alone gives 0.2 N m): a law that rejects the
            disturbance sits near it, a chattering law far above it.
        velocity_error_rms, velocity_error_max: Per joint, the RMS and the largest
            |v_measured - v| the controller saw over the run [rad/s]; empty without sensing.
        saturated_fraction: Fraction of samples where the applied torque sits on an effort limit
            (clipped by the loop, or saturated there by the law itself).
        window: (first, last) sample time of the window eqs 87-88 are taken over [s]: from
            ``start`` when the run goes beyond it, else the whole run (``window_note`` says so).
        final_abs_error: |e_i| at the last sample per joint.
        peak_effort_ratio: max_k |commanded tau_i| / effort_i per joint (0 with no limit).
        over_effort_fraction: Fraction of samples where the command exceeded a URDF effort
            limit (clipped when effort limits are on, applied as commanded when off).
        limit_excursion: The farthest a joint went beyond its position limits per joint [rad].
        initial_abs_error: |e_i| at the first sample per joint.
        initial_limit_excursion: How far beyond its position limits each joint started [rad].
    """

    start: float
    delta: float
    tolerance: float
    s_tolerance: float
    iae: float
    eci: float
    eci_floor: float
    max_abs_error: tuple[float, ...]
    max_abs_error_after_start: tuple[float, ...]
    settling_time_delta: float
    settling_time_tolerance: float
    reaching_time: float
    max_abs_torque: tuple[float, ...]
    chattering: tuple[float, ...]
    saturated_fraction: float
    window: tuple[float, float] = (0.0, 0.0)
    window_note: str = ""
    final_abs_error: tuple[float, ...] = ()
    peak_effort_ratio: tuple[float, ...] = ()
    over_effort_fraction: float = 0.0
    limit_excursion: tuple[float, ...] = ()
    chattering_floor: tuple[float, ...] = ()
    velocity_error_rms: tuple[float, ...] = ()
    velocity_error_max: tuple[float, ...] = ()
    initial_abs_error: tuple[float, ...] = ()
    initial_limit_excursion: tuple[float, ...] = ()

    def to_dict(self) -> dict:
        return asdict(self)

    def rows(self) -> list[tuple[str, str]]:
        """(label, value) pairs for a printed table."""

        def vec(values: tuple[float, ...], fmt: str) -> str:
            return "[" + ", ".join(format(x, fmt) for x in values) + "]"

        def time(value: float) -> str:
            return "never" if math.isinf(value) else f"{value:.3f} s"

        first = self.window[0]
        rows = [
            (f"IAE (eq 87, RMS of ||e||, t >= {first:g} s)", f"{self.iae:.4e} rad"),
            (f"ECI (eq 88, RMS of ||tau||, t >= {first:g} s)", f"{self.eci:.4f} N m"),
            ("ECI floor (inverse dynamics along q_d, minus d)", f"{self.eci_floor:.4f} N m"),
            (f"settling time to |e_i| <= delta = {self.delta:g}", time(self.settling_time_delta)),
            (f"settling time to |e_i| <= {self.tolerance:g}", time(self.settling_time_tolerance)),
            (f"reaching time of ||S|| <= {self.s_tolerance:g}", time(self.reaching_time)),
            ("max |e_i| (whole run)", vec(self.max_abs_error, ".3g") + " rad"),
            (f"max |e_i| (t >= {first:g} s)", vec(self.max_abs_error_after_start, ".3g")),
            ("final |e_i|", vec(self.final_abs_error, ".3g") + " rad"),
            ("max |tau_i|", vec(self.max_abs_torque, ".4g") + " N m"),
            ("peak |commanded tau_i| / URDF effort", vec(self.peak_effort_ratio, ".3g")),
            ("samples over a URDF effort limit", f"{self.over_effort_fraction:.1%}"),
            ("saturated (clipped) samples", f"{self.saturated_fraction:.1%}"),
            ("chattering, mean |tau_k - tau_k-1|", vec(self.chattering, ".3g") + " N m"),
            ("chattering floor (inverse dynamics minus d)", vec(self.chattering_floor, ".3g")),
        ]
        if self.velocity_error_rms:
            rows.append(("velocity estimate error, RMS", vec(self.velocity_error_rms, ".3g")))
            rows.append(("velocity estimate error, max", vec(self.velocity_error_max, ".3g")))
        if any(x > 0 for x in self.limit_excursion):
            rows.append(("beyond the joint limits by", vec(self.limit_excursion, ".3g") + " rad"))
        if self.window_note:
            rows.append(("note", self.window_note))
        return rows


def settling_time(t: np.ndarray, inside: np.ndarray) -> float:
    """First time after which ``inside`` holds for every remaining sample; inf if never."""
    if not inside[-1]:
        return math.inf
    outside = np.flatnonzero(~inside)
    return float(t[0] if outside.size == 0 else t[outside[-1] + 1])


def inverse_dynamics_torque(robot: Robot | Plant, result: SimulationResult) -> np.ndarray:
    """tau_ID(t_k) = M q_dd_d + C q_d_d + g along the reference, true plant [N m]."""
    if not isinstance(robot, Robot):
        rows = zip(result.q_d, result.v_d, result.a_d, strict=True)
        return np.array([robot.inverse_dynamics(q, v, a) for q, v, a in rows])
    configs = robot.configuration(result.q_d)
    return np.array(
        [
            pin.rnea(robot.model, robot.data, configs[k], result.v_d[k], result.a_d[k])
            for k in range(len(result.t))
        ]
    )


def compute_metrics(
    result: SimulationResult,
    robot: Robot | Plant,
    *,
    start: float = 2.0,
    delta: float = 0.3,
    tolerance: float = 1e-3,
    s_tolerance: float = 1e-2,
) -> Metrics:
    """All indices of ``result``; ``delta`` is the gains' ball radius (eq 30).

    Eqs 87-88 are taken over t >= ``start``; a run that ends at or before ``start`` has no such
    window, so they are taken over the whole run and ``window_note`` says so (never silently
    over one sample).
    """
    after = result.t >= start - 1e-12
    note = ""
    if result.t[-1] <= start + 1e-12:
        after = np.ones_like(result.t, dtype=bool)
        note = (
            f"the run ({result.t[-1]:g} s) ends before metrics.start = {start:g} s: eqs 87-88 "
            "are taken over the whole run"
        )
    effort = np.asarray(robot.effort_limit, dtype=float)
    commanded = np.abs(result.tau_commanded)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.isfinite(effort), commanded.max(axis=0) / effort, 0.0)
    lower = getattr(robot, "lower", None)
    if lower is not None and getattr(robot, "upper", None) is not None:
        bounded = np.array([j.kind != "continuous" for j in robot.joints])
        outside = np.where(bounded, np.maximum(robot.lower - result.q, result.q - robot.upper), 0.0)
        excursion = np.maximum(outside.max(axis=0), 0.0)
        start_excursion = np.maximum(outside[0], 0.0)
    else:
        excursion = start_excursion = np.zeros(result.n)
    e_norm2 = np.sum(result.e**2, axis=1)
    floor_torque = inverse_dynamics_torque(robot, result) - result.disturbance
    s_norm = np.linalg.norm(np.nan_to_num(result.S, nan=np.inf), axis=1)
    abs_e = np.abs(result.e)
    miss = None if result.v_measured is None else np.abs(result.v_measured - result.v)
    return Metrics(
        start=start,
        delta=delta,
        tolerance=tolerance,
        s_tolerance=s_tolerance,
        iae=float(np.sqrt(e_norm2[after].mean())),
        eci=float(np.sqrt(np.sum(result.tau[after] ** 2, axis=1).mean())),
        eci_floor=float(np.sqrt(np.sum(floor_torque[after] ** 2, axis=1).mean())),
        max_abs_error=tuple(abs_e.max(axis=0).tolist()),
        max_abs_error_after_start=tuple(abs_e[after].max(axis=0).tolist()),
        settling_time_delta=settling_time(result.t, np.all(abs_e <= delta, axis=1)),
        settling_time_tolerance=settling_time(result.t, np.all(abs_e <= tolerance, axis=1)),
        reaching_time=settling_time(result.t, s_norm <= s_tolerance),
        max_abs_torque=tuple(np.abs(result.tau).max(axis=0).tolist()),
        chattering=tuple(np.abs(np.diff(result.tau, axis=0)).mean(axis=0).tolist()),
        saturated_fraction=float(result.saturated.mean()),
        window=(float(result.t[after][0]), float(result.t[after][-1])),
        window_note=note,
        final_abs_error=tuple(abs_e[-1].tolist()),
        peak_effort_ratio=tuple(ratio.tolist()),
        over_effort_fraction=float(np.any(commanded > effort, axis=1).mean()),
        limit_excursion=tuple(excursion.tolist()),
        chattering_floor=tuple(np.abs(np.diff(floor_torque, axis=0)).mean(axis=0).tolist()),
        velocity_error_rms=() if miss is None else tuple(np.sqrt((miss**2).mean(axis=0)).tolist()),
        velocity_error_max=() if miss is None else tuple(miss.max(axis=0).tolist()),
        initial_abs_error=tuple(abs_e[0].tolist()),
        initial_limit_excursion=tuple(start_excursion.tolist()),
    )
