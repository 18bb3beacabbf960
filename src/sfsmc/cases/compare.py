"""``sfsmc compare``: several controllers on the same plant, reference, disturbance and start.

A comparison scenario lists its controllers as ``[[controllers]]`` tables (``kind``, ``label``,
``gains``) and the paper's published numbers as ``[paper.<label>]`` tables (``iae``, ``eci``);
:func:`compare` simulates each and :func:`compare_table` prints the layout of the paper's
Tables 2, 4 and 5 with our value beside the paper's. The plant is the scenario's robot, or
``plant = "sip"`` for the single inverted pendulum of Section IV.B.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..control.controllers import DesignContext
from ..control.registry import build_controller
from ..exceptions import SimulationError
from ..model.robot import Robot
from ..plant_settings import PlantSettings
from ..simulation.results import SimulationResult
from ..version import versions
from .case import design_case, simulate_case, with_plant_warnings
from .metrics import Metrics
from .plan import ControllerEntry, Plan, build_plan, robot_source, with_switch_time
from .serialize import NULL_MEANING
from .track import Progress
from .verdict import Verdict, assess


@dataclass(frozen=True)
class CompareOutcome:
    """One controller of a comparison, simulated and measured; a runaway has no result and
    ``verdict.failures`` says when and how it diverged."""

    entry: ControllerEntry
    result: SimulationResult | None
    metrics: Metrics | None
    controller: str
    verdict: Verdict = field(default_factory=Verdict)
    plant: PlantSettings | None = None

    @property
    def diverged(self) -> bool:
        return self.result is None


@dataclass(frozen=True)
class CompareRun:
    """Every controller of a comparison on the same case: what ``sfsmc compare`` prints."""

    plan: Plan
    outcomes: tuple[CompareOutcome, ...]

    def __str__(self) -> str:
        return compare_table(self.plan, list(self.outcomes))

    def summary(self) -> dict[str, Any]:
        return compare_summary(self.plan, list(self.outcomes))

    @property
    def tracked(self) -> bool:
        """No controller diverged."""
        return not any(o.verdict.failures for o in self.outcomes)

    def problems(self) -> list[tuple[str, str]]:
        """(controller label, text) of every failure, then every warning."""
        failures = [(o.entry.label, f) for o in self.outcomes for f in o.verdict.failures]
        return failures + [(o.entry.label, w) for o in self.outcomes for w in o.verdict.warnings]

    def write(self, out: Path) -> Path:
        """summary.json, table.txt and overlay figures (Figs. 4-6, 10-12), written atomically."""
        from .rundir import write_compare_run

        return write_compare_run(self, Path(out))


def compare(
    target: str | Path | Plan, *, progress: Progress | None = None, **overrides: Any
) -> CompareRun:
    """Build and simulate every controller of a comparison scenario on the same case.

    ``overrides`` are those of :func:`sfsmc.cases.plan.build_plan` (``duration``, ``seed``, ...).
    """
    plan = (
        target if isinstance(target, Plan) else build_plan(target, purpose="compare", **overrides)
    )
    sim, met = plan.simulation, plan.metrics
    context = DesignContext(
        plan.plant,
        dt=sim.dt,
        disturbance_bound=plan.disturbance.bound,
        **plan.sampling.design_options(),
        measurement=plan.sensing.setup(),
    )
    case = plan.cases[0]
    if plan.sensing.differentiator_switch_time == "auto":  # every row measures the same way
        plan = with_switch_time(plan, design_case(plan, case))
    outcomes = []
    for entry in plan.controllers:
        controller = build_controller(entry.kind, entry.gains, context)
        callback = progress(entry.label, sim.steps) if progress is not None else None
        try:
            result, metrics = simulate_case(
                plan, controller, case.q0, case.v0, delta=met.delta, progress=callback
            )
        except SimulationError as error:  # a runaway is a row of the table, not the end of it
            verdict = Verdict(failures=(str(error),))
            outcomes.append(CompareOutcome(entry, None, None, repr(controller), verdict))
            continue
        verdict = assess(
            plan.plant, metrics, duration=sim.duration, effort_limits=sim.effort_limits
        )
        outcomes.append(CompareOutcome(entry, result, metrics, repr(controller), verdict))
    return CompareRun(plan, tuple(outcomes))


def plant_comparison_target(target: str | Path) -> bool:
    """Whether ``compare TARGET --plant ...`` puts one law on several plants: TARGET is a robot
    or a track scenario (no ``[[controllers]]``), not a comparison scenario."""
    from .plan import classify_target
    from .scenario import load_scenario

    kind, where = classify_target(target)
    if kind == "robot":
        return True
    scenario = load_scenario(where)
    return not (scenario.controllers or scenario.plant or scenario.analysis)


def plant_label(settings: PlantSettings) -> str:
    """A short, file-name-safe row label: the engine and the effects declared."""
    short = {
        "coulomb_friction": "coulomb",
        "viscous_friction": "viscous",
        "damping": "damping",
        "armature": "armature",
        "actuator_lag": "lag",
        "payload": "payload",
    }
    return "+".join([settings.engine, *(short[k] for k in settings.declared())])


def compare_plants(
    plan: Plan,
    plants: list[str | Mapping[str, Any] | PlantSettings],
    *,
    progress: Progress | None = None,
) -> CompareRun:
    """One law, designed once on the plan's robot, on several plants side by side.

    ``plants`` are ``--plant`` texts (over the plan's own ``[plant]``), tables or settings; with
    one, the plan's own plant (by default Pinocchio, no effect) runs first, so that one
    ``--plant engine=mujoco`` compares the engines and one ``--plant coulomb_friction=2``
    compares with and without the effect.
    """
    from .plan import _plant_settings

    where = plan.name
    chosen = [
        p
        if isinstance(p, PlantSettings)
        else _plant_settings(plan.plant_settings, p, plan.plant, plan.simulation, where)
        for p in plants
    ]
    if len(chosen) == 1:
        chosen.insert(0, plan.plant_settings)
    case = plan.cases[0]
    law_design = design_case(plan, case)
    plan = with_switch_time(plan, law_design)
    sim, met = plan.simulation, plan.metrics
    delta = met.delta if met.delta is not None else case.gains.delta
    outcomes, labels = [], []
    for settings in chosen:
        label = plant_label(settings)
        if label in labels:
            label = f"{label}-{len(labels) + 1}"
        labels.append(label)
        entry = ControllerEntry("sfsmc", label, {})
        controller = law_design.controller()
        callback = progress(label, sim.steps) if progress is not None else None
        row_plan = plan.replace(plant_settings=settings)
        try:
            result, metrics = simulate_case(
                row_plan, controller, case.q0, case.v0, delta=delta, progress=callback
            )
        except SimulationError as error:
            verdict = Verdict(failures=(str(error),))
            outcomes.append(
                CompareOutcome(entry, None, None, repr(controller), verdict, plant=settings)
            )
            continue
        verdict = assess(
            plan.plant,
            metrics,
            duration=sim.duration,
            effort_limits=sim.effort_limits,
            t_max=law_design.t_max,
        )
        verdict = with_plant_warnings(verdict, row_plan, law_design)
        outcomes.append(
            CompareOutcome(entry, result, metrics, repr(controller), verdict, plant=settings)
        )
    return CompareRun(plan, tuple(outcomes))


def _published(plan: Plan, label: str, key: str) -> float | None:
    row = plan.paper.get(label, {})
    value = row.get(key) if isinstance(row, dict) else None
    return float(value) if isinstance(value, int | float) else None


def compare_table(plan: Plan, outcomes: list[CompareOutcome]) -> str:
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
        f"{plan.simulation.duration:g} s at dt = {plan.simulation.dt * 1e3:g} ms; "
        f"indices over t >= {plan.metrics.start:g} s",
        header,
        "-" * len(header),
    ]
    for o in outcomes:
        if o.diverged:
            lines.append(f"{o.entry.label:12s} DIVERGED: {o.verdict.failures[0]}")
            continue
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
        "IAE is eq 87 (an RMS error, readings item 10); ECI floor: the ECI of exact inverse "
        "dynamics along the reference; chatter: max over joints of mean |tau_k - tau_k-1|."
    )
    return "\n".join(lines)


def compare_summary(plan: Plan, outcomes: list[CompareOutcome]) -> dict[str, Any]:
    robot = plan.plant if isinstance(plan.plant, Robot) else None
    case = plan.cases[0]
    return {
        "name": plan.name,
        "description": plan.description,
        "plant": getattr(plan.plant, "name", repr(plan.plant)),
        "robot": robot.name if robot else None,
        "robot_source": robot_source(robot) if robot else None,
        "scenario": {
            "scenario": str(plan.scenario) if plan.scenario else None,
            "urdf": str(robot.source.urdf) if robot else None,
        },
        "joints": list(plan.plant.joint_names),
        "seed": plan.seed,
        "initial_state": {"q": case.q0.tolist(), "v": case.v0.tolist()},
        "simulation": _fields(plan.simulation),
        "metrics_settings": _fields(plan.metrics),
        "controllers": {
            o.entry.label: {
                "kind": o.entry.kind,
                "gains": dict(o.entry.gains),
                "controller": o.controller,
                "diverged": o.diverged,
                "metrics": o.metrics.to_dict() if o.metrics is not None else None,
                "problems": o.verdict.to_dict(),
                "paper": plan.paper.get(o.entry.label),
                "plant": (o.plant or plan.plant_settings).to_dict(),
            }
            for o in outcomes
        },
        "versions": versions(),
        "null": NULL_MEANING,
    }


def _fields(settings: Any) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(settings)
