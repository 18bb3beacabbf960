"""The outcome of a campaign: summary.json, the printed report and the settling histogram."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..cases.serialize import NULL_MEANING
from ..cases.verdict import SATURATED_LIMIT
from ..control.fixed_time import T_MAX_MEANING
from ..simulation.sensing import describe_sensing
from .chunks import CampaignContext

SETTLING_MEANING = (
    "settling time = first time after which every |e_i| <= delta (resp. the tolerance) for the "
    "rest of the run (readings item 6); runs that never settle within the duration, or diverge, "
    "count as not within. " + T_MAX_MEANING
)


@dataclass
class CertifyReport:
    """The outcome of :func:`certify`: ``summary`` is summary.json; arrays are per run."""

    out: Path
    summary: dict[str, Any]
    runs: dict[str, np.ndarray] = field(repr=False)

    @property
    def problems(self) -> list[str]:
        """Runs that break the fixed-time claim: diverged, or not within T_max (one line each)."""
        s, out = self.summary, []
        if s["diverged"]:
            out.append(f"{s['diverged']} of {s['runs']} runs diverged")
        reading = s["law_reading"]
        within = s["fraction_within"][reading]
        if within < 1.0 and not s["fraction_within_censored"][reading]:
            out.append(
                f"{1 - within:.1%} of the runs did not settle into |e_i| <= delta within "
                f"T_max = {s['T_max']:.3f} s (worst: {_seconds(s['worst_settling_time'])})"
            )
        own = s.get("within_own_bound")
        if own is not None and own["missed"]:
            out.append(
                f"{own['missed']} of {s['runs']} runs settled after their own T_max(e0, v0), or "
                "never, though the run covered it"
            )
        for key, what in (
            ("left_limits", "left the joint limits by more than the tolerance"),
            ("error_grew", "ended farther from the reference than they started and than delta"),
            ("over_saturated", f"saturated more than {SATURATED_LIMIT:.0%} of their samples"),
        ):
            if s["verdict"][key]:
                out.append(f"{s['verdict'][key]} of {s['runs']} runs {what}")
        return out

    @property
    def warnings(self) -> list[str]:
        """What the campaign could not check, though no run failed (one line each)."""
        s, out = self.summary, []
        if s["fraction_within_censored"][s["law_reading"]]:
            out.append(
                f"the runs ({s['duration']:g} s) are shorter than T_max = {s['T_max']:.3f} s and "
                "some are still outside |e_i| <= delta: the fixed-time claim is not checked"
            )
        if s["saturated"]:
            ratio = max((r for r in s["peak_effort_ratio"] if r is not None), default=None)
            peak = f", peak {ratio:.3g}x" if ratio is not None else ""
            what = "clipped there" if s.get("effort_limits") else "applied: effort limits are off"
            out.append(
                f"the command exceeded the URDF effort limits in {s['saturated']} of "
                f"{s['runs']} runs{peak}, {what}"
            )
        for key, what in (("settling_time_delta", "delta"), ("settling_time_tolerance", "")):
            late = s[key].get("late", 0)
            if late:
                threshold = f"delta = {s['delta']:g}" if what else f"{s['tolerance']:g}"
                out.append(
                    f"{late} of {s['runs']} runs reached |e_i| <= {threshold} only in the last "
                    f"{LATE_SHARE:.0%} of the run: a longer run would say whether it holds"
                )
        if s["unplanned"]:
            out.append(
                f"{s['unplanned']} of {s['runs']} starts could not be planned by the online "
                "reference (held at their start instead)"
            )
        out += s.get("plant_warnings", [])  # effects the design's bounds did not see
        return out

    def to_dict(self) -> dict[str, Any]:
        return self.summary

    def __str__(self) -> str:
        return format_report(self.summary)


#: A settling time in the last this share of the run is held for too short a time to be told
#: apart from a ripple that crosses the threshold (xArm7's wrist at 1e-3 rad: readings item 28).
LATE_SHARE = 0.05


def _distribution(values: np.ndarray, duration: float | None = None) -> dict[str, Any]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {"settled": 0, "never": int(values.size), "late": 0}
    late = 0 if duration is None else int(np.sum(finite > (1.0 - LATE_SHARE) * duration))
    return {
        "settled": int(finite.size),
        "never": int(values.size - finite.size),
        "late": late,
        "min": float(finite.min()),
        "median": float(np.median(finite)),
        "p95": float(np.percentile(finite, 95)),
        "max": float(finite.max()),
        "mean": float(finite.mean()),
    }


def worst_run(runs: dict[str, np.ndarray]) -> int:
    """Index of the run that settles last to the delta-ball (ties: the largest final error)."""
    final = np.nan_to_num(runs["final_abs_error"].max(axis=1), nan=np.inf)
    return int(np.lexsort((final, runs["settling_time_delta"]))[-1])


def _summary(plan, sfsmc_design, context, definition, runs, factors, out, rule, throughput):
    from ..version import versions

    settle = runs["settling_time_delta"]
    bounds = t_max_readings(sfsmc_design)
    worst = worst_run(runs)
    diverged = np.flatnonzero(runs["diverged"])
    over = np.flatnonzero(runs["over_effort"])
    return {
        "target": plan.rebuild["target"],
        "name": plan.name,
        "robot": plan.robot.name,
        "nv": plan.robot.nv,
        "joints": list(plan.robot.joint_names),
        "case": context.case,
        "form": sfsmc_design.form,
        "form_reason": sfsmc_design.reason,
        "sigma": sfsmc_design.sigma,
        "gains": sfsmc_design.gains.to_dict(),
        "runs": len(settle),
        "initial_states": int(len(settle) // len(factors)),
        "uncertainty_draws": int(definition.get("uncertainty_draws", len(factors))),
        "plant": definition.get("plant"),
        "plant_draws": int(definition.get("plant_draws", 1)),
        "plant_range": definition.get("plant_range"),
        "plants": definition.get("plants"),
        "seed": definition["seed"],
        "sampling": {
            "positions": "scrambled Sobol within the joint limits (the whole range of a bounded "
            "joint, one turn of a continuous one)"
            + (
                ""
                if definition["position_range"] is None
                else f", within q_d(0) +- {definition['position_range']:g} rad"
            ),
            "position_range": definition["position_range"],
            "velocity_range": definition["velocity_range"],
            "reference_starts": "sampled within the joint limits (each run's quintic moves from "
            "its own start)"
            if "q_d0" in runs
            else "the plan's reference",
            "mass_range": definition["mass_range"],
            "mass_factors": factors.tolist(),
            "mass_factor_meaning": "draw 0 is the URDF; draws 1..K-1 scale every link's mass "
            "and inertia of the true plant; the nominal model (the controller's) is fixed",
        },
        "duration": context.duration,
        "duration_rule": rule,
        "dt": context.dt,
        "substeps": context.substeps,
        "delta": context.delta,
        "tolerance": context.tolerance,
        "settling_time_meaning": SETTLING_MEANING,
        "discretization": sfsmc_design.discretization,
        "law_reading": law_reading(sfsmc_design),
        **sfsmc_design.t_max_fields(),
        "T_max_readings": bounds,
        "implicit": sfsmc_design.implicit.to_dict() if sfsmc_design.implicit else None,
        "within_own_bound": _own_bound(runs, context.duration),
        "verdict": _verdict_counts(plan.robot, context, runs),
        "fraction_within": {k: float(np.mean(settle <= v)) for k, v in bounds.items()},
        "fraction_within_censored": {
            k: bool(v > context.duration and np.any(~np.isfinite(settle)))
            for k, v in bounds.items()
        },
        "settling_time_delta": _distribution(settle, context.duration),
        "settling_time_tolerance": _distribution(runs["settling_time_tolerance"], context.duration),
        "late_meaning": f"settled only within the last {LATE_SHARE:.0%} of the run: held too "
        "briefly to tell from a ripple that crosses the threshold",
        "reaching_time": _distribution(runs["reaching_time"]),
        "worst_run": worst,
        "worst_settling_time": float(settle[worst]),
        "worst_settling_time_tolerance": float(runs["settling_time_tolerance"][worst]),
        "worst_initial_state": {
            "q": runs["q0"][worst].tolist(),
            "v": runs["v0"][worst].tolist(),
            "draw": int(runs["draw"][worst]),
            "mass_factor": float(runs["mass_factor"][worst]),
        },
        "worst_final_abs_error": runs["final_abs_error"][worst].tolist(),
        "diverged": int(diverged.size),
        "diverged_runs": [
            {
                "run": int(r),
                "t": float(runs["diverged_at"][r]),
                "reason": str(runs["divergence"][r]),
                "q0": runs["q0"][r].tolist(),
                "v0": runs["v0"][r].tolist(),
                "mass_factor": float(runs["mass_factor"][r]),
            }
            for r in diverged[:20]
        ],
        "effort_limits": bool(context.effort_limits),
        "saturated": int(over.size),
        "saturated_runs": over[:100].tolist(),
        "saturated_meaning": "runs whose command exceeded the URDF effort limit at some sample ("
        + ("clipped: effort_limits = true" if context.effort_limits else "not clipped")
        + ")",
        "max_abs_torque": runs["max_abs_torque"].max(axis=0).tolist(),
        "peak_effort_ratio": _effort_ratio(runs["max_abs_torque"].max(axis=0), plan.robot),
        "saturated_fraction": {
            "median": float(np.median(runs["saturated_fraction"])),
            "max": float(np.max(runs["saturated_fraction"])),
        },
        "sensing": dataclasses.asdict(plan.sensing),
        "reference_online": plan.online is not None,
        "unplanned": int(np.sum(runs["unplanned"])),
        "unplanned_meaning": "online reference only: starts from which ruckig found no motion "
        "within the joint limits (held at their start instead)",
        "velocity_error": {
            "rms_max": float(np.nanmax(runs["velocity_error_rms"])),
            "max": float(np.nanmax(runs["velocity_error_max"])),
            "meaning": "over the runs, the largest RMS and the largest |v_measured - v| the "
            "controllers saw [rad/s] (0: the true state)",
        },
        "throughput": throughput,
        "runs_per_second": throughput["runs_per_second"],
        "out": str(out),
        "versions": versions(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "null": NULL_MEANING,
    }


def _own_bound(runs: dict[str, np.ndarray], duration: float) -> dict[str, Any] | None:
    """settling / T_max(e0, v0) over the runs: how close each came to its own bound. A run
    shorter than its own bound that has not settled is not judged (censored)."""
    ratio = runs.get("settling_ratio")
    if ratio is None or not np.any(np.isfinite(runs["T_max_run"])):
        return None
    ratio = np.where(np.isfinite(ratio), ratio, np.inf)
    judged = (runs["T_max_run"] <= duration + 1e-9) | (ratio <= 1.0)
    missed = judged & (ratio > 1.0)
    settled = ratio[np.isfinite(ratio)]
    return {
        "fraction": float(np.mean(ratio[judged] <= 1.0)) if judged.any() else None,
        "missed": int(missed.sum()),
        "censored": int((~judged).sum()),
        "worst_ratio": float(settled.max()) if settled.size else None,
        "p95_ratio": float(np.percentile(settled, 95)) if settled.size else None,
        "median_ratio": float(np.median(settled)) if settled.size else None,
        "T_max_run_max": float(np.max(runs["T_max_run"])),
        "meaning": "settling time to delta over the bound from the run's own start, T_max(e0, "
        "v0) (readings item 37); above 1: the run broke its own bound; censored: shorter than "
        "its bound and not settled",
    }


def _verdict_counts(robot, context, runs: dict[str, np.ndarray]) -> dict[str, int]:
    """Runs that did not track by the verdict's rules (:func:`sfsmc.cases.verdict.assess`)."""
    scale = np.asarray(robot.joint_scale, dtype=float)
    ball, tol = context.delta * scale, context.tolerance * scale
    live = ~runs["diverged"]
    left = np.any(runs["limit_excursion"] > tol, axis=1) & live
    final = np.nan_to_num(runs["final_abs_error"], nan=0.0)
    grew = np.any(final > np.maximum(runs["initial_abs_error"], ball), axis=1) & live
    over = (runs["saturated_fraction"] > SATURATED_LIMIT) & live
    return {
        "left_limits": int(left.sum()),
        "error_grew": int(grew.sum()),
        "over_saturated": int(over.sum()),
        "failed": int((left | grew | over | runs["diverged"]).sum()),
    }


def _effects(plant: dict[str, Any]) -> bool:
    """A [plant] table (as summary.json holds it) declares an effect."""
    from ..plant_settings import SCALED

    return any(np.any(np.asarray(plant.get(k, 0)) > 0) for k in SCALED)


def _effort_ratio(peak: np.ndarray, robot) -> list[float | None]:
    """max |tau_i| / effort_i per joint (None where the URDF gives no limit)."""
    effort = np.asarray(robot.effort_limit, dtype=float)
    return [float(p / e) if np.isfinite(e) else None for p, e in zip(peak, effort, strict=True)]


def format_report(summary: dict[str, Any]) -> str:
    """The printed summary of a campaign."""

    def seconds(value: Any) -> str:
        return "never" if value is None else f"{value:.3f} s"

    s = summary
    tp = s["throughput"]
    lines = [
        f"certify {s['name']}: {s['runs']} runs ({s['initial_states']} initial states x "
        f"{s['uncertainty_draws']} plant draws"
        + (f" x {s['plant_draws']} plant-effect draws" if s.get("plant_draws", 1) > 1 else "")
        + f"), {s['duration']:g} s each at dt = {s['dt'] * 1e3:g} ms, form {s['form']}",
    ]
    if s.get("duration_rule") and s["duration_rule"] != "given":
        lines.append(f"  duration: {s['duration_rule']}")
    plant = s.get("plant")
    if plant and (plant["engine"] != "pinocchio" or s.get("plant_draws", 1) > 1 or _effects(plant)):
        from ..plant_settings import PlantSettings

        described = PlantSettings.from_mapping(plant).describe()
        drawn = (
            f"; draws 2..{s['plant_draws']} scale each effect by a factor in "
            f"[{s['plant_range'][0]:g}, {s['plant_range'][1]:g}]"
            if s.get("plant_draws", 1) > 1
            else ""
        )
        lines.append(f"  plant: {described}{drawn}")
    for key, label in (
        ("settling_time_delta", f"to |e_i| <= delta = {s['delta']:g}"),
        ("settling_time_tolerance", f"to |e_i| <= {s['tolerance']:g}"),
    ):
        d = s[key]
        text = (
            f"median {d['median']:.3f} s, p95 {d['p95']:.3f} s, max {d['max']:.3f} s"
            if d["settled"]
            else "none settled"
        )
        late = d.get("late", 0)
        late = f", only in the last {LATE_SHARE:.0%} of the run: {late}" if late else ""
        lines.append(f"  settling {label:24s} {text}; never: {d['never']}{late}")
    lines.append(
        f"  worst settling time {seconds(s['worst_settling_time'])} (run {s['worst_run']}) "
        f"against T_max = {s['T_max']:.3f} s ({s['law_reading']})"
    )
    for name, value in s["T_max_readings"].items():
        censored = " (lower bound: T_max > duration)" if s["fraction_within_censored"][name] else ""
        of = "the law that ran" if name == s["law_reading"] else "the paper's law"
        lines.append(
            f"  within T_max {name:9s} {value:8.3f} s: {s['fraction_within'][name]:.1%}{censored}"
            f"   ({of})"
        )
    own = s.get("within_own_bound")
    if own is not None:

        def ratio(value: float | None) -> str:  # JSON null: no run settled
            return "none settled" if value is None else f"{value:.3f}"

        within = "no run covers its bound" if own["fraction"] is None else f"{own['fraction']:.1%}"
        censored = f" ({own['censored']} runs shorter than their bound)" if own["censored"] else ""
        lines.append(
            f"  within each run's own T_max(e0, v0): {within}{censored}; settling / T_max(e0, "
            f"v0) worst {ratio(own['worst_ratio'])}, p95 {ratio(own['p95_ratio'])}"
        )
    v = s["verdict"]
    lines.append(
        f"  not tracked: {v['failed']} (diverged {s['diverged']}, left the limits "
        f"{v['left_limits']}, error grew {v['error_grew']}, saturated over half "
        f"{v['over_saturated']})"
    )
    w = s["worst_initial_state"]
    lines += [
        f"  diverged {s['diverged']}, command over the effort limit {s['saturated']}, "
        f"peak |tau| / effort {_largest(s['peak_effort_ratio'])}, saturated samples median "
        f"{s['saturated_fraction']['median']:.1%}, max {s['saturated_fraction']['max']:.1%}",
        *(
            [f"  online reference: {s['unplanned']} starts could not be planned (held instead)"]
            if s["reference_online"]
            else []
        ),
        *(
            [
                f"  sensing {describe_sensing(s['sensing'])}: velocity error RMS up to "
                f"{s['velocity_error']['rms_max']:.3g} rad/s, max {s['velocity_error']['max']:.3g}"
            ]
            if s["velocity_error"]["max"] > 0 or s["sensing"]["delay"] > 0
            else []
        ),
        f"  worst initial state q = {_vector(w['q'])}, v = {_vector(w['v'])}, "
        f"true masses x {w['mass_factor']:.4g}",
        f"  replay: sfsmc track {s['worst_scenario']}"
        + ("" if s["worst_replay_exact"] else "  (drawn plant, rebuilt from its URDF)"),
        f"  histogram {s['histogram']}",
    ]
    rate = tp["runs_per_second"]
    lines.append(
        f"  throughput {rate:.1f} runs/s ({tp['runs_this_session']} runs in "
        f"{tp['wall_time']:.1f} s, {tp['executor']}, {_count(tp['workers'], 'worker')})"
        if rate
        else "  throughput: nothing left to run (resumed a finished campaign)"
    )
    lines.append(s["settling_time_meaning"])
    return "\n".join(lines)


def _seconds(value: float | None) -> str:
    return "never" if value is None else f"{value:.3f} s"


def _count(value: int | None, noun: str) -> str:
    return f"? {noun}s" if value is None else f"{value} {noun}" + ("" if value == 1 else "s")


def _vector(values: Sequence[float]) -> str:
    return "[" + ", ".join(f"{x:.3f}" for x in values) + "]"


def t_max_readings(design) -> dict[str, float]:
    """T_max by each reading [s]: eqs 46-48 as printed, rigorous, tight, and the implicit law's
    bound as shipped when it runs (readings items 4, 15, 28)."""
    s = design.settling
    out = {"paper": s.T_max, "rigorous": s.T_max_rigorous, "tight": s.T_max_tight}
    if design.implicit is not None:
        out["implicit"] = design.implicit.T_max
    return out


def law_reading(design) -> str:
    """The reading whose T_max the law that runs must keep."""
    return "paper" if design.implicit is None else "implicit"


def plot_histogram(
    runs: dict[str, np.ndarray], design, context: CampaignContext, path: Path
) -> Path:
    """Histograms of the settling times (to delta, to the tolerance) with each T_max marked."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.2), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    styles = {
        "paper": ("C3", "--"),
        "tight": ("C2", ":"),
        "rigorous": ("C4", "-."),
        "implicit": ("C1", "-"),
    }
    marks = [(name, value, *styles[name]) for name, value in t_max_readings(design).items()]
    panels = (
        (runs["settling_time_delta"], f"to |e_i| <= delta = {context.delta:g} rad"),
        (runs["settling_time_tolerance"], f"to |e_i| <= {context.tolerance:g} rad"),
    )
    for ax, (values, label) in zip(axes, panels, strict=True):
        finite = values[np.isfinite(values)]
        if finite.size:
            ax.hist(finite, bins=min(50, max(5, int(math.sqrt(finite.size)) * 2)), color="C0")
        for name, value, color, style in marks:
            if value <= context.duration * 1.05:
                ax.axvline(
                    value, color=color, ls=style, lw=1.2, label=f"T_max {name} {value:.2f} s"
                )
        never = values.size - finite.size
        ax.set_title(f"settling time {label}" + (f"  ({never} never)" if never else ""))
        ax.set_xlabel("time [s]")
        ax.set_ylabel("runs")
        ax.set_xlim(0.0, context.duration)
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize="small")
    fig.suptitle(
        f"sfsmc certify: {len(values)} runs of {context.duration:g} s; T_max assumes ideal "
        "sliding (readings item 6)",
        fontsize="medium",
    )
    fig.savefig(path, format="png")
    return path


def _largest(ratios: Sequence[float | None]) -> str:
    known = [r for r in ratios if r is not None]
    return f"{max(known):.2f}" if known else "(no effort limits)"
