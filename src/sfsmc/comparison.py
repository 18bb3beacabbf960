"""``sfsmc compare``: several controllers on the same plant, reference, disturbance and start.

A comparison scenario lists its controllers as ``[[controllers]]`` tables (``kind``, ``label``,
``gains``) and the paper's published numbers as ``[paper.<label>]`` tables (``iae``, ``eci``);
:func:`run_compare` simulates each and :func:`compare_table` prints the layout of the paper's
Tables 2, 4 and 5 with our value beside the paper's. The plant is the scenario's robot, or
``plant = "sip"`` for the single inverted pendulum of Section IV.B.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bound_report import resolve_disturbance
from .controllers import CONTROLLERS, DesignContext, build_controller
from .disturbances import Disturbance, NoDisturbance
from .exceptions import ScenarioError
from .metrics import Metrics
from .plants import PLANTS
from .robot import Robot
from .rundir import staged_directory
from .scenario import Scenario
from .serialize import jsonable
from .simulate import SimulationResult
from .tracking import (
    METRICS_KEYS,
    SIMULATION_KEYS,
    _initial_state,
    _settings,
    simulate_and_measure,
    versions,
)
from .trajectories import Reference, reference_from_spec

ENTRY_KEYS = ("kind", "label", "gains")
COMPARE_METRICS = {**METRICS_KEYS, "delta": 0.3}


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of a comparison: registry kind, table label, gains table."""

    kind: str
    label: str
    gains: dict[str, Any]


@dataclass
class ComparePlan:
    """Everything resolved for ``sfsmc compare``."""

    name: str
    plant: Any
    reference: Reference
    disturbance: Disturbance
    q0: np.ndarray
    v0: np.ndarray
    entries: list[ControllerEntry]
    simulation: dict[str, Any]
    metrics: dict[str, Any]
    seed: int
    samples: int
    paper: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    path: Path | None = None


@dataclass
class CompareOutcome:
    entry: ControllerEntry
    result: SimulationResult
    metrics: Metrics
    controller: str


def load_plant(scenario: Scenario):
    """The scenario's plant: a named closed-form plant (``plant = "sip"``) or its robot."""
    if scenario.plant:
        if scenario.plant not in PLANTS:
            raise ScenarioError(
                f"{scenario.path}: unknown plant '{scenario.plant}' (accepted: "
                f"{', '.join(PLANTS)}; or give a robot)"
            )
        return PLANTS[scenario.plant]()
    return scenario.load_robot()


def plan_compare(scenario: Scenario) -> ComparePlan:
    """Resolve and validate a comparison scenario."""
    where = str(scenario.path or scenario.name)
    if not scenario.controllers:
        raise ScenarioError(f"{where}: a comparison needs [[controllers]] tables")
    plant = load_plant(scenario)
    n = plant.nv
    entries = []
    for i, table in enumerate(scenario.controllers):
        unknown = sorted(set(table) - set(ENTRY_KEYS))
        if unknown:
            raise ScenarioError(
                f"{where}: controllers[{i}]: unknown key '{unknown[0]}' (accepted: "
                f"{', '.join(ENTRY_KEYS)})"
            )
        kind = table.get("kind")
        if kind not in CONTROLLERS:
            raise ScenarioError(
                f"{where}: controllers[{i}]: unknown controller '{kind}' (accepted: "
                f"{', '.join(sorted(CONTROLLERS))})"
            )
        gains = table.get("gains", {})
        if not isinstance(gains, dict):
            raise ScenarioError(f"{where}: controllers[{i}].gains must be a table")
        entries.append(ControllerEntry(kind, str(table.get("label", kind)), dict(gains)))
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"{where}: controller labels must be unique, got {labels}")
    if not scenario.reference:
        raise ScenarioError(f"{where}: a comparison needs a [reference]")
    reference = reference_from_spec(scenario.reference, n, scenario.base_dir)
    q0, v0 = _initial_state(
        scenario.initial_state, n, f"{where}: initial_state", reference.evaluate(0.0)[0]
    )
    return ComparePlan(
        name=scenario.name,
        plant=plant,
        reference=reference,
        disturbance=_disturbance(scenario, n),
        q0=q0,
        v0=v0,
        entries=entries,
        simulation=_settings(scenario.simulation, SIMULATION_KEYS, f"{where}: simulation"),
        metrics=_settings(scenario.metrics, COMPARE_METRICS, f"{where}: metrics"),
        seed=scenario.seed,
        samples=int(scenario.bounds.get("samples", 4096)),
        paper=scenario.paper,
        description=scenario.description,
        path=scenario.path.resolve() if scenario.path else None,
    )


def _disturbance(scenario: Scenario, n: int) -> Disturbance:
    """The scenario's d(t); a closed-form plant carries its own (the SIP's eq 91), so none."""
    if scenario.plant and not scenario.disturbance:
        return NoDisturbance(n)
    return resolve_disturbance(scenario, n)


def run_compare(plan: ComparePlan, progress=None) -> list[CompareOutcome]:
    """Build and simulate every controller of ``plan`` on the same case."""
    sim, met = plan.simulation, plan.metrics
    context = DesignContext(
        plan.plant,
        dt=sim["dt"],
        disturbance_bound=plan.disturbance.bound,
        samples=plan.samples,
        seed=plan.seed,
    )
    outcomes = []
    for entry in plan.entries:
        controller = build_controller(entry.kind, entry.gains, context)
        steps = round(sim["duration"] / sim["dt"])
        callback = progress(entry.label, steps) if progress is not None else None
        result, metrics = simulate_and_measure(
            plan.plant,
            controller,
            plan.reference,
            plan.disturbance,
            plan.q0,
            plan.v0,
            sim,
            met,
            delta=met["delta"],
            progress=callback,
        )
        outcomes.append(CompareOutcome(entry, result, metrics, repr(controller)))
    return outcomes


def _published(plan: ComparePlan, label: str, key: str) -> float | None:
    row = plan.paper.get(label, {})
    value = row.get(key) if isinstance(row, dict) else None
    return float(value) if isinstance(value, int | float) else None


def compare_table(plan: ComparePlan, outcomes: list[CompareOutcome]) -> str:
    """The paper's Table 2/4/5 layout, our values beside the paper's."""

    def cell(value: float | None, fmt: str) -> str:
        return "—" if value is None else format(value, fmt)

    header = (
        f"{'controller':12s} {'IAE (eq 87)':>12s} {'paper':>11s} {'ECI (eq 88)':>12s} "
        f"{'paper':>9s} {'ECI floor':>10s} {'settle 1e-3':>12s} {'max|tau|':>10s} "
        f"{'chatter':>9s}"
    )
    lines = [
        f"{plan.name}: {getattr(plant := plan.plant, 'name', repr(plant))}, "
        f"{plan.simulation['duration']:g} s at dt = {plan.simulation['dt'] * 1e3:g} ms; "
        f"indices over t >= {plan.metrics['start']:g} s",
        header,
        "-" * len(header),
    ]
    for o in outcomes:
        m = o.metrics
        settle = (
            "never"
            if math.isinf(m.settling_time_tolerance)
            else (f"{m.settling_time_tolerance:.3f} s")
        )
        paper_iae = cell(_published(plan, o.entry.label, "iae"), "11.4e")
        paper_eci = cell(_published(plan, o.entry.label, "eci"), "9.4f")
        lines.append(
            f"{o.entry.label:12s} {m.iae:12.4e} {paper_iae:>11s}"
            f" {m.eci:12.4f} {paper_eci:>9s}"
            f" {m.eci_floor:10.4f} {settle:>12s} {max(m.max_abs_torque):10.4g}"
            f" {max(m.chattering):9.3g}"
        )
    lines.append(
        "IAE is eq 87 (an RMS error, NOTES item 10); ECI floor: the ECI of exact inverse dynamics "
        "along the reference; chatter: max over joints of mean |tau_k - tau_k-1|."
    )
    return "\n".join(lines)


def compare_summary(plan: ComparePlan, outcomes: list[CompareOutcome]) -> dict[str, Any]:
    robot = plan.plant if isinstance(plan.plant, Robot) else None
    return {
        "name": plan.name,
        "description": plan.description,
        "plant": getattr(plan.plant, "name", repr(plan.plant)),
        "robot": robot.name if robot else None,
        "scenario": {
            "scenario": str(plan.path) if plan.path else None,
            "urdf": str(robot.source.urdf) if robot else None,
        },
        "joints": list(plan.plant.joint_names),
        "seed": plan.seed,
        "initial_state": {"q": plan.q0.tolist(), "v": plan.v0.tolist()},
        "simulation": plan.simulation,
        "metrics_settings": plan.metrics,
        "controllers": {
            o.entry.label: {
                "kind": o.entry.kind,
                "gains": o.entry.gains,
                "controller": o.controller,
                "metrics": o.metrics.to_dict(),
                "paper": plan.paper.get(o.entry.label),
            }
            for o in outcomes
        },
        "versions": versions(),
    }


def write_compare(plan: ComparePlan, outcomes: list[CompareOutcome], out: Path) -> Path:
    """summary.json, table.txt and overlay figures (Figs. 4-6, 10-12), written atomically."""
    from .plots import plot_overlay

    with staged_directory(out) as staging:
        results = {o.entry.label: o.result for o in outcomes}
        zoom = plan.metrics["start"]
        plot_overlay(results, staging / "errors.png", signal="e", zoom_after=zoom)
        plot_overlay(results, staging / "positions.png", signal="q")
        plot_overlay(results, staging / "torques.png", signal="tau")
        for o in outcomes:
            o.result.save(staging / f"trajectory-{o.entry.label}.npz")
        (staging / "table.txt").write_text(compare_table(plan, outcomes) + "\n")
        payload = jsonable(compare_summary(plan, outcomes))
        (staging / "summary.json").write_text(json.dumps(payload, indent=2))
    return out
