"""``sfsmc track``: a scenario (or a bare robot) turned into closed-loop runs, metrics and files.

:func:`plan_from_scenario` and :func:`plan_for_robot` resolve everything a run needs into a
:class:`TrackPlan` (robot, reference, disturbance, the cases to run, settings);
:func:`run_plan` designs the controller and simulates each case; :func:`write_run` writes the
run directory atomically: ``trajectory.npz``, ``summary.json`` and the PNG figures, built in a
temporary folder beside the target and renamed into place only when complete.

A scenario's ``[[variants]]`` (each a ``label`` with ``gains`` and/or ``initial_state``
overrides) runs several cases on the same plant and reference: the paper's Figure 7 (three
initial states) and Figure 8 (three gain sets).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import platform
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bound_report import resolve_disturbance
from .controllers.controller import Controller
from .controllers.sfsmc import SFSMCDesign, design
from .disturbances import Disturbance
from .exceptions import ScenarioError
from .gains import SFSMCGains
from .metrics import Metrics, compute_metrics
from .robot import Robot, load_robot
from .rundir import staged_directory
from .scenario import Scenario
from .serialize import jsonable
from .simulate import SimulationResult, simulate
from .trajectories import Quintic, Reference, reference_from_spec

SIMULATION_KEYS = {"dt": 1e-3, "substeps": 4, "duration": 10.0, "effort_limits": False}
METRICS_KEYS = {"start": 2.0, "tolerance": 1e-3, "s_tolerance": 1e-2}
CONTROLLER_KEYS = {"kind": "sfsmc", "form": "auto", "paper_literal": False}
INITIAL_KEYS = ("q", "v")
VARIANT_KEYS = ("label", "gains", "initial_state")

#: The default move of a bare robot: from the start pose by these offsets [rad], in 3 s.
DEFAULT_MOVE = 0.5
DEFAULT_MOVE_TIME = 3.0
DEFAULT_INITIAL_OFFSET = -0.1


@dataclass(frozen=True)
class TrackCase:
    """One closed-loop run of a plan: its gains and initial state."""

    label: str
    gains: SFSMCGains
    q0: np.ndarray
    v0: np.ndarray


@dataclass
class TrackPlan:
    """Everything resolved for ``sfsmc track``; ``resolved`` is what summary.json records."""

    name: str
    robot: Robot
    reference: Reference
    disturbance: Disturbance
    cases: list[TrackCase]
    controller: dict[str, Any]
    simulation: dict[str, Any]
    metrics: dict[str, Any]
    seed: int
    samples: int
    paper: dict[str, Any] = field(default_factory=dict)
    resolved: dict[str, Any] = field(default_factory=dict)


@dataclass
class CaseResult:
    """A simulated case: the arrays, their metrics and the controller's design."""

    case: TrackCase
    result: SimulationResult
    metrics: Metrics
    design: SFSMCDesign


def _settings(table: dict[str, Any], defaults: dict[str, Any], where: str) -> dict[str, Any]:
    unknown = sorted(set(table) - set(defaults))
    if unknown:
        raise ScenarioError(
            f"{where}: unknown key '{unknown[0]}' (accepted: {', '.join(defaults)})"
        )
    merged = {**defaults, **table}
    for key, default in defaults.items():
        value = merged[key]
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ScenarioError(f"{where}.{key} = {value!r} must be true or false")
        elif isinstance(default, int | float) and (
            isinstance(value, bool) or not isinstance(value, int | float)
        ):
            raise ScenarioError(f"{where}.{key} = {value!r} must be a number")
        elif isinstance(default, str) and not isinstance(value, str):
            raise ScenarioError(f"{where}.{key} = {value!r} must be a string")
    if "start" in merged and not (math.isfinite(merged["start"]) and merged["start"] >= 0):
        raise ScenarioError(f"{where}.start = {merged['start']} must be >= 0 [s]")
    for key in ("tolerance", "s_tolerance"):
        if key in merged and not merged[key] > 0:
            raise ScenarioError(f"{where}.{key} = {merged[key]} must be > 0")
    return merged


def _vector(value: Any, n: int, where: str) -> np.ndarray:
    if isinstance(value, bool) or not isinstance(value, list | tuple | int | float):
        raise ScenarioError(f"{where} = {value!r} must be a number or a list of {n} numbers")
    array = np.array(value if isinstance(value, list | tuple) else [value] * n, dtype=float)
    if array.shape != (n,):
        raise ScenarioError(f"{where} has {array.size} entries but the robot has {n} joints")
    if not np.all(np.isfinite(array)):
        raise ScenarioError(f"{where} = {array.tolist()} must be finite")
    return array


def _initial_state(spec: dict[str, Any], n: int, where: str, default_q: np.ndarray):
    unknown = sorted(set(spec) - set(INITIAL_KEYS))
    if unknown:
        raise ScenarioError(f"{where}: unknown key '{unknown[0]}' (accepted: q, v)")
    q0 = _vector(spec["q"], n, f"{where}.q") if "q" in spec else default_q
    v0 = _vector(spec["v"], n, f"{where}.v") if "v" in spec else np.zeros(n)
    return q0, v0


def default_move(robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A bare robot's case: start pose, goal and initial position, all inside the limits.

    The start pose is the neutral pose clipped into the limits shrunk by 10 % of each range;
    the goal moves every joint by 0.5 rad (alternating sign, or back where that would leave the
    shrunk box); the arm starts 0.1 rad off the start pose so the reaching phase shows.
    """
    span = robot.upper - robot.lower
    inner_lo, inner_hi = robot.lower + 0.1 * span, robot.upper - 0.1 * span
    start = np.clip(np.zeros(robot.nv), inner_lo, inner_hi)
    signs = np.where(np.arange(robot.nv) % 2 == 0, 1.0, -1.0)
    goal = start + signs * DEFAULT_MOVE
    outside = (goal < inner_lo) | (goal > inner_hi)
    goal[outside] = (start - signs * DEFAULT_MOVE)[outside]
    goal = np.clip(goal, inner_lo, inner_hi)
    initial = np.clip(start + DEFAULT_INITIAL_OFFSET, inner_lo, inner_hi)
    return start, goal, initial


def plan_for_robot(robot: str | Path | Robot, *, seed: int = 0, samples: int = 4096) -> TrackPlan:
    """The default case of a bare robot name (documented in the README).

    A quintic move of 0.5 rad per joint in 3 s from the (clipped) neutral pose, the arm starting
    0.1 rad off it at rest; Table 1 gains with a0, a1 estimated by eq 29 from the robot's own
    models, and K1, K2 and rho_w chosen per joint for the sampling period
    (``auto_reaching_gains``, ``auto_switching_slope``: Table 1's values on the paper's arm);
    the robot's default uncertainty (0.8 x link masses unless its folder says otherwise); the
    eq-72 disturbance generalised to n joints; 10 s at 1 kHz, 4 RK4 substeps; ``form = auto``.
    """
    loaded = robot if isinstance(robot, Robot) else load_robot(robot)
    start, goal, initial = default_move(loaded)
    reference = Quintic(start=start, goal=goal, duration=DEFAULT_MOVE_TIME)
    gains = SFSMCGains(a0=None, a1=None, rho_w=None, k1=None, k2=None)
    plan = TrackPlan(
        name=loaded.name,
        robot=loaded,
        reference=reference,
        disturbance=resolve_disturbance(None, loaded.nv),
        cases=[TrackCase("sfsmc", gains, initial, np.zeros(loaded.nv))],
        controller=dict(CONTROLLER_KEYS),
        simulation=dict(SIMULATION_KEYS),
        metrics=dict(METRICS_KEYS),
        seed=seed,
        samples=samples,
    )
    plan.resolved = {
        "robot": loaded.name,
        "reference": {
            "kind": "quintic",
            "start": start.tolist(),
            "goal": goal.tolist(),
            "duration": DEFAULT_MOVE_TIME,
        },
        "disturbance": {"kind": "default"},
        "initial_state": {"q": initial.tolist(), "v": [0.0] * loaded.nv},
        "gains": gains.to_dict(),
        "defaults": "bare robot name: see sfsmc.tracking.plan_for_robot",
    }
    return plan


def plan_from_scenario(scenario: Scenario, robot: Robot | None = None) -> TrackPlan:
    """Resolve and validate every section ``track`` reads from a scenario."""
    where = str(scenario.path or scenario.name)
    if scenario.plant or scenario.analysis or scenario.controllers:
        raise ScenarioError(
            f"{where}: a comparison or analysis scenario; run it with `sfsmc compare`"
        )
    loaded = robot or scenario.load_robot()
    n = loaded.nv
    controller = _settings(scenario.controller, CONTROLLER_KEYS, f"{where}: controller")
    if controller["kind"] != "sfsmc":
        raise ScenarioError(
            f"{where}: controller.kind = {controller['kind']!r}: track runs sfsmc; use "
            "`sfsmc compare` for other controllers"
        )
    simulation = _settings(scenario.simulation, SIMULATION_KEYS, f"{where}: simulation")
    metrics = _settings(scenario.metrics, METRICS_KEYS, f"{where}: metrics")
    if scenario.reference:
        reference = reference_from_spec(scenario.reference, n, scenario.base_dir)
    else:
        start, goal, _ = default_move(loaded)
        reference = Quintic(start=start, goal=goal, duration=DEFAULT_MOVE_TIME)
    default_q = reference.evaluate(0.0)[0]
    q0, v0 = _initial_state(scenario.initial_state, n, f"{where}: initial_state", default_q)
    cases = []
    for i, variant in enumerate(scenario.variants or [{}]):
        vwhere = f"{where}: variants[{i}]"
        unknown = sorted(set(variant) - set(VARIANT_KEYS))
        if unknown:
            raise ScenarioError(
                f"{vwhere}: unknown key '{unknown[0]}' (accepted: {', '.join(VARIANT_KEYS)})"
            )
        gains = scenario.gains
        if "gains" in variant:
            merged = {**_gain_fields(scenario.gains), **variant["gains"]}
            gains = SFSMCGains.from_mapping(merged, where=f"{vwhere}.gains")
        gains.check_joints(n)
        vq0, vv0 = _initial_state(variant.get("initial_state", {}), n, vwhere, q0)
        if "initial_state" in variant and "v" not in variant["initial_state"]:
            vv0 = v0
        label = str(variant.get("label", "sfsmc" if not scenario.variants else f"case{i + 1}"))
        cases.append(TrackCase(label, gains, vq0, vv0))
    labels = [c.label for c in cases]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"{where}: variant labels must be unique, got {labels}")
    samples = int(scenario.bounds.get("samples", 4096))
    plan = TrackPlan(
        name=scenario.name,
        robot=loaded,
        reference=reference,
        disturbance=resolve_disturbance(scenario, n),
        cases=cases,
        controller=controller,
        simulation=simulation,
        metrics=metrics,
        seed=scenario.seed,
        samples=samples,
        paper=scenario.paper,
    )
    plan.resolved = {
        "scenario": str(scenario.path) if scenario.path else None,
        "robot": loaded.name,
        "urdf": str(loaded.source.urdf),
        "reference": scenario.reference or {"kind": "quintic (default move)"},
        "disturbance": scenario.disturbance or {"kind": "default"},
        "initial_state": {"q": q0.tolist(), "v": v0.tolist()},
        "variants": scenario.variants,
        "gains": scenario.gains.to_dict(),
    }
    return plan


def _gain_fields(gains: SFSMCGains) -> dict[str, Any]:
    return {f.name: getattr(gains, f.name) for f in dataclasses.fields(gains)}


def design_case(plan: TrackPlan, case: TrackCase) -> tuple[Controller, SFSMCDesign]:
    """SFSMC designed for one case of ``plan`` (bounds sampled, form and auto gains chosen)."""
    return design(
        plan.robot,
        case.gains,
        form=plan.controller["form"],
        disturbance_bound=plan.disturbance.bound,
        samples=plan.samples,
        seed=plan.seed,
        paper_literal=plan.controller["paper_literal"],
        dt=plan.simulation["dt"],
    )


def simulate_and_measure(
    plant,
    controller: Controller,
    reference: Reference,
    disturbance: Disturbance,
    q0: np.ndarray,
    v0: np.ndarray,
    simulation: dict[str, Any],
    metrics: dict[str, Any],
    *,
    delta: float,
    progress: Callable[[int], None] | None = None,
) -> tuple[SimulationResult, Metrics]:
    """One closed-loop run with a plan's ``[simulation]`` settings, and its ``[metrics]``."""
    result = simulate(
        plant,
        controller,
        reference,
        disturbance,
        q0,
        v0,
        dt=simulation["dt"],
        substeps=simulation["substeps"],
        duration=simulation["duration"],
        effort_limits=simulation["effort_limits"],
        progress=progress,
    )
    measured = compute_metrics(
        result,
        plant,
        start=metrics["start"],
        delta=delta,
        tolerance=metrics["tolerance"],
        s_tolerance=metrics["s_tolerance"],
    )
    return result, measured


def run_plan(
    plan: TrackPlan,
    progress: Callable[[str, int], Callable[[int], None] | None] | None = None,
    wrap: Callable[[Controller], Controller] | None = None,
) -> list[CaseResult]:
    """Design SFSMC and simulate every case of ``plan``.

    ``progress(label, total_samples)`` may return a callback fed the samples done; ``wrap``
    may wrap each controller (the live viewer taps the joint positions this way).
    """
    outcomes = []
    for case in plan.cases:
        controller, sfsmc_design = design_case(plan, case)
        if wrap is not None:
            controller = wrap(controller)
        callback = (
            progress(case.label, round(plan.simulation["duration"] / plan.simulation["dt"]))
            if progress is not None
            else None
        )
        result, metrics = simulate_and_measure(
            plan.robot,
            controller,
            plan.reference,
            plan.disturbance,
            case.q0,
            case.v0,
            plan.simulation,
            plan.metrics,
            delta=case.gains.delta,
            progress=callback,
        )
        outcomes.append(CaseResult(case, result, metrics, sfsmc_design))
    return outcomes


def versions() -> dict[str, str]:
    """Versions of what produced a run."""
    import matplotlib
    import pinocchio
    import scipy

    from . import __version__

    return {
        "sfsmc": __version__,
        "pinocchio": pinocchio.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "matplotlib": matplotlib.__version__,
        "python": platform.python_version(),
    }


def summary(plan: TrackPlan, outcomes: list[CaseResult]) -> dict[str, Any]:
    """The summary.json payload."""
    cases = {}
    for o in outcomes:
        d = o.design
        cases[o.case.label] = {
            "gains": SFSMCGains.to_dict(o.case.gains),
            "initial_state": {"q": o.case.q0.tolist(), "v": o.case.v0.tolist()},
            "design": d.to_dict(),
            "T_max": d.settling.T_max,
            "T_max_rigorous": d.settling.T_max_rigorous,
            "T_max_tight": d.settling.T_max_tight,
            "metrics": o.metrics.to_dict(),
            "controller": o.result.controller,
        }
    first = outcomes[0]
    return {
        "name": plan.name,
        "robot": plan.robot.name,
        "nv": plan.robot.nv,
        "joints": list(plan.robot.joint_names),
        "seed": plan.seed,
        "scenario": plan.resolved,
        "uncertainty": plan.robot.uncertainty.to_dict(),
        "gravity": plan.robot.gravity.tolist(),
        "simulation": plan.simulation,
        "metrics_settings": plan.metrics,
        "controller": plan.controller,
        "form": first.design.form,
        "form_reason": first.design.reason,
        "T_max": first.design.settling.T_max,
        "metrics": first.metrics.to_dict(),
        "cases": cases,
        "paper": plan.paper,
        "versions": versions(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def write_run(plan: TrackPlan, outcomes: list[CaseResult], out: Path) -> Path:
    """Write the run directory ``out`` atomically; an existing ``out`` is never touched."""
    import json

    from .plots import plot_overlay, write_run_plots

    with staged_directory(out) as staging:
        several = len(outcomes) > 1
        for o in outcomes:
            folder = staging / o.case.label if several else staging
            folder.mkdir(exist_ok=True)
            o.result.save(folder / "trajectory.npz")
            write_run_plots(
                o.result,
                folder,
                delta=o.case.gains.delta,
                effort_limit=plan.robot.effort_limit,
                zoom_after=plan.metrics["start"],
            )
        if several:
            results = {o.case.label: o.result for o in outcomes}
            plot_overlay(
                results, staging / "errors.png", signal="e", zoom_after=plan.metrics["start"]
            )
            plot_overlay(results, staging / "torques.png", signal="tau")
        payload = jsonable(summary(plan, outcomes))
        (staging / "summary.json").write_text(json.dumps(payload, indent=2))
    return out
