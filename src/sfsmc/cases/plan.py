"""The plan: everything a command runs, resolved once from a scenario or a bare robot name.

::

    scenario / robot name ──▶ Plan ──▶ Design ──▶ Law ──▶ Loop ──▶ Result ──▶ outputs

:func:`build_plan` turns what the user typed (a scenario file or bundled scenario name, a URDF
path, a robot folder, a ``robots/`` or example-robot-data name) into one :class:`Plan` of frozen
values: the robot (or closed-form plant), the reference, the disturbance, the cases to run
(gains and initial state), the controller, simulation, metrics and sampling settings. ``bound``,
``track``, ``compare``, ``certify`` and certify's workers all build their case here, so a setting
is added once, here, and read where it is used. Overrides (``--duration``, ``--seed``, ...) are
applied while building, so what depends on them (a seeded disturbance, say) is built with them;
:attr:`Plan.rebuild` holds what :func:`build_plan` needs to build the same plan again in another
process.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..control.design import SPEED_HORIZON, default_velocity_cap, reference_peak_speed
from ..control.gains import SFSMCGains
from ..control.measurement import DEFAULT_OBSERVER_RATE
from ..control.switching import f, sig, switching_constants
from ..exceptions import ArgumentError, ScenarioError, SensingError
from ..model.plant import PLANTS, Plant
from ..model.robot import Robot, load_robot
from ..model.sources import holds_robot
from ..plant_settings import PlantSettings
from ..settings import (
    ControllerSettings,
    MetricsSettings,
    SamplingSettings,
    SimulationSettings,
    check_number,
    check_seed,
    from_table,
)
from ..simulation.disturbances import (
    Disturbance,
    NoDisturbance,
    default_disturbance,
    disturbance_from_spec,
)
from ..simulation.online_reference import online_reference
from ..simulation.references import Quintic, Reference, reference_from_spec
from ..simulation.sensing import SensingSettings, first_measurement
from .scenario import Scenario, find_scenario, load_scenario

__all__ = [
    "Case",
    "ControllerEntry",
    "Plan",
    "RobotOptions",
    "build_plan",
    "classify_target",
    "default_move",
    "rebuild_plan",
    "robot_source",
]

PURPOSES = ("track", "bound", "compare")

#: The default move of a bare robot: from the start pose by these offsets [rad], in 3 s.
DEFAULT_MOVE = 0.5
DEFAULT_MOVE_TIME = 3.0
#: A bare robot's case starts this many delta-balls off its reference on every joint (issue 20):
#: outside the ball T_max bounds the time to, so every run measures the reaching it bounds.
DEFAULT_INITIAL_OFFSET = 2.5

_INITIAL_KEYS = ("q", "v")
_VARIANT_KEYS = ("label", "gains", "initial_state")
_ENTRY_KEYS = ("kind", "label", "gains")


@dataclass(frozen=True, eq=False)
class Case:
    """One closed-loop run of a plan: its label, gains and initial state [rad, rad/s]."""

    label: str
    gains: SFSMCGains
    q0: np.ndarray
    v0: np.ndarray


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of a comparison: registry kind, table label, gains table."""

    kind: str
    label: str
    gains: Mapping[str, Any]


@dataclass(frozen=True)
class RobotOptions:
    """How the robot is loaded (:func:`sfsmc.model.robot.load_robot`), from the CLI or a
    scenario."""

    srdf: str | None = None
    gravity: tuple[float, ...] | None = None
    lock: tuple[str, ...] | None = None
    keep: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class Plan:
    """A resolved, validated case; see the module docstring.

    Attributes:
        name: The case's name (the scenario's, or the robot's for a bare name).
        plant: The robot (true and nominal models) or a closed-form plant (``compare``).
        cases: The runs of ``track`` (one, or one per ``[[variants]]``); ``compare`` and
            ``certify`` use the first case's initial state.
        controllers: The ``[[controllers]]`` of a comparison (empty otherwise).
        seed: Seeds everything random in the case (a noise disturbance; the bounds sampling
            unless ``[bounds].seed`` is given).
        paper: Published numbers to print beside ours.
        scenario: The scenario file, or None for a bare robot name.
        rebuild: Plain values (JSON) from which :func:`rebuild_plan` builds this plan again.
        resolved: The case as resolved, for summary.json.
        sensing: What the controller measures (``[sensing]``; a differentiator's ``"auto"``
            gain resolved); the default is the true state.
        online: The ``[reference]`` table of ``kind = "online"`` (a reference planned from
            each run's measured initial state, :meth:`reference_from`), else None.
        plant_settings: The plant integrated (``[plant]`` with ``--plant`` over it): its engine
            and the effects the nominal model leaves out (:mod:`sfsmc.plant_settings`).
        auto_differentiator_gain: The differentiator's gain was ``"auto"`` (resolved for the
            plan's case; :func:`campaign_sensing` resolves it for a campaign's runs).
        auto_tracking_gain: So was its tracking gain (the default with an automatic gain).
    """

    name: str
    plant: Robot | Plant
    reference: Reference
    disturbance: Disturbance
    cases: tuple[Case, ...]
    controller: ControllerSettings
    simulation: SimulationSettings
    metrics: MetricsSettings
    sampling: SamplingSettings
    seed: int
    description: str = ""
    controllers: tuple[ControllerEntry, ...] = ()
    paper: Mapping[str, Any] = field(default_factory=dict)
    scenario: Path | None = None
    rebuild: Mapping[str, Any] = field(default_factory=dict)
    resolved: Mapping[str, Any] = field(default_factory=dict)
    sensing: SensingSettings = field(default_factory=SensingSettings)
    online: Mapping[str, Any] | None = None
    plant_settings: PlantSettings = field(default_factory=PlantSettings)
    auto_differentiator_gain: bool = False
    auto_tracking_gain: bool = False

    def reference_from(self, q0: np.ndarray, v0: np.ndarray, stream: int = 0) -> Reference:
        """The reference of a run that starts at (q0, v0) and draws noise stream ``stream``:
        for ``kind = "online"``, planned by ruckig from the first measurement of that state
        (:func:`sfsmc.simulation.online_reference.online_reference`); else :attr:`reference`."""
        if self.online is None:
            return self.reference
        from ..simulation.online_reference import online_reference

        q_seen, v_seen = first_measurement(self.sensing, self.simulation.dt, q0, v0, stream)
        return online_reference(self.online, q_seen, v_seen, self.robot)

    @property
    def robot(self) -> Robot:
        """The plant as a :class:`Robot` (a closed-form plant has no URDF)."""
        if not isinstance(self.plant, Robot):
            raise ScenarioError(f"{self.name}: the plant {self.plant!r} is not a URDF robot")
        return self.plant

    def replace(self, **changes: Any) -> Plan:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


def classify_target(target: str | Path) -> tuple[str, Path | str]:
    """``("scenario", path)`` or ``("robot", target)`` for what the user typed.

    A ``.toml`` file, or a bare name of a bundled scenario, is a scenario; anything else (a URDF
    file, a robot folder, a robot name) is a robot. Only the suffix decides for a file, so a
    URDF is never read as TOML.
    """
    text = str(target)
    path = Path(text).expanduser()
    if path.is_file():
        return ("scenario", path) if path.suffix.lower() == ".toml" else ("robot", text)
    found = find_scenario(text)
    if path.is_dir() and found is not None and not holds_robot(path):
        # a run directory named like a bundled scenario (`sfsmc track paper_table2 --out
        # paper_table2`) does not hide the scenario
        return "scenario", found
    if path.is_dir() or path.suffix.lower() in (".urdf", ".xml"):
        return "robot", text
    return ("scenario", found) if found is not None else ("robot", text)


def build_plan(
    target: str | Path | Scenario | Robot,
    *,
    purpose: str = "track",
    robot_options: RobotOptions | None = None,
    gains: SFSMCGains | None = None,
    duration: float | None = None,
    form: str | None = None,
    seed: int | None = None,
    samples: int | None = None,
    rho_w: float | None = None,
    discretization: str | None = None,
    sensing: Mapping[str, Any] | None = None,
    plant: Mapping[str, Any] | str | PlantSettings | None = None,
) -> Plan:
    """Resolve ``target`` into a :class:`Plan` for ``purpose`` (``track``, ``bound``, ``compare``).

    Args:
        target: A scenario (TOML path, bundled name or :class:`Scenario`), or a robot (URDF
            path, robot folder, known name, or a loaded :class:`Robot`).
        purpose: ``compare`` needs a scenario with ``[[controllers]]``; ``track`` and ``bound``
            refuse one (and a closed-form plant), pointing at ``sfsmc compare``.
        robot_options: ``--srdf``, ``--lock``, ``--keep`` (over the scenario's).
        gains: Replace the base gains (``--gains FILE``); variants still apply theirs on top.
        duration, form, seed, samples, rho_w, discretization: Overrides of
            ``[simulation].duration``, ``[controller].form``, the seed, ``[bounds].samples``,
            every case's rho_w and ``[controller].discretization``.
        sensing: Keys of ``[sensing]`` set over the scenario's (``--sensing``).
        plant: Keys of ``[plant]`` set over the scenario's (a table, or ``--plant``'s
            ``KEY=VALUE,...`` text), or a :class:`PlantSettings` that replaces it.

    Raises:
        ScenarioError, MissingFileError, RobotNotFoundError, ModelFileError: Bad input, one line.
    """
    if purpose not in PURPOSES:
        raise ValueError(f"purpose = {purpose!r} is not one of {', '.join(PURPOSES)}")
    for name, value, unit in (("duration", duration, "[s]"), ("rho_w", rho_w, "")):
        if value is not None:
            check_number(name, value, unit)
    for name, value in (("form", form), ("discretization", discretization)):
        if value is not None and not isinstance(value, str):
            raise ArgumentError(f"{name} = {value!r} must be a string")
    if robot_options is not None and not isinstance(robot_options, RobotOptions):
        raise ArgumentError(f"robot_options = {robot_options!r} must be a RobotOptions")
    if sensing is not None and not isinstance(sensing, Mapping):
        raise ArgumentError(f"sensing = {sensing!r} must be a table of [sensing] keys")
    if seed is not None:
        check_seed(seed, "--seed")
    if samples is not None and (isinstance(samples, bool) or not isinstance(samples, int)):
        raise ScenarioError(f"--samples = {samples!r} must be an integer >= 1")
    overrides = {
        "duration": duration,
        "form": form,
        "seed": seed,
        "samples": samples,
        "rho_w": rho_w,
        "discretization": discretization,
        "sensing": dict(sensing) if sensing else None,
        "plant": _plant_override(plant),
    }
    rebuild: dict[str, Any] = {
        "purpose": purpose,
        **{k: v for k, v in overrides.items() if v is not None},
    }
    if robot_options is not None:
        rebuild["robot_options"] = dataclasses.asdict(robot_options)
    if gains is not None:
        rebuild["gains"] = gains.to_dict()
    if isinstance(target, Robot):
        return _plan_for_robot(target, target.name, overrides, gains, rebuild)
    if isinstance(target, Scenario):
        scenario = target
    else:
        kind, where = classify_target(target)
        if kind == "robot":
            if purpose == "compare":
                raise ScenarioError(
                    f"{target}: compare needs a comparison scenario ([[controllers]]), not a robot"
                )
            options = robot_options or RobotOptions()
            robot = load_robot(
                where,
                srdf=options.srdf,
                gravity=options.gravity,
                lock=options.lock,
                keep=options.keep,
            )
            name = _rebuild_target(str(where))
            return _plan_for_robot(robot, name, overrides, gains, {**rebuild, "target": name})
        scenario = load_scenario(where)
    if scenario.path is not None:
        rebuild["target"] = str(scenario.path.resolve())
    return _plan_from_scenario(scenario, purpose, robot_options, overrides, gains, rebuild)


def rebuild_plan(spec: Mapping[str, Any]) -> Plan:
    """The plan :attr:`Plan.rebuild` describes, built again (certify's workers do this)."""
    spec = dict(spec)
    if "target" not in spec:
        raise ScenarioError("this plan was built from a scenario in memory and cannot be rebuilt")
    target = spec.pop("target")
    options = spec.pop("robot_options", None)
    gains = spec.pop("gains", None)
    return build_plan(
        target,
        robot_options=RobotOptions(**_tuples(options)) if options is not None else None,
        gains=SFSMCGains.from_mapping(gains) if gains is not None else None,
        **spec,
    )


def _tuples(values: Mapping[str, Any]) -> dict[str, Any]:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}


def default_effort_limits(plant: Robot | Plant) -> bool:
    """Whether the command is clipped at the efforts when the scenario does not say.

    The robot folder's ``robot.toml`` decides (``effort_limits = false`` for the paper's robots:
    its laws exceed their URDF's 200 N m, and its figures need them to); otherwise the limits
    are on when the URDF declares any (every example-robot-data arm).
    """
    if not isinstance(plant, Robot):
        return False
    chosen = plant.source.defaults.get("effort_limits")
    return bool(np.isfinite(plant.effort_limit).any()) if chosen is None else chosen


def _with_effort_limits(simulation: SimulationSettings, plant: Robot | Plant) -> SimulationSettings:
    if simulation.effort_limits is not None:
        return simulation
    return dataclasses.replace(simulation, effort_limits=default_effort_limits(plant))


def _rebuild_target(target: str) -> str:
    """A robot target that names the same robot from any working directory."""
    path = Path(target).expanduser()
    return str(path.resolve()) if path.exists() else target


# -- a bare robot -------------------------------------------------------------------------------
#: A reference stays this share of each joint's range inside its limits: a reference on a limit
#: leaves it by the tracking error (certify, Panda, differentiator, noisy, 2 samples of delay:
#: 17 of 50 runs whose quintic ended on a limit left it by 1-2 mrad).
REFERENCE_INSET = 0.1


def reference_box(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """The joint limits shrunk by :data:`REFERENCE_INSET` of each range [rad or m]: where the
    default move and certify's references start and end (a continuous joint's are infinite)."""
    span = robot.upper - robot.lower
    return robot.lower + REFERENCE_INSET * span, robot.upper - REFERENCE_INSET * span


def default_move(robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A bare robot's case: start pose, goal and initial position, all inside the limits.

    The start pose is the neutral pose clipped into the limits shrunk by
    :data:`REFERENCE_INSET` of each range (:func:`reference_box`);
    the goal moves every joint by 0.5 rad (a prismatic joint by 0.5 of its length per radian,
    :attr:`Robot.joint_scale`; alternating sign, or back where that would leave the shrunk
    box); the arm starts :data:`DEFAULT_INITIAL_OFFSET` delta-balls off the start pose on every
    joint, on the side away from the move (the other side where the shrunk box ends first; a
    joint whose box is too short for it starts as far as the box allows), so the run measures
    the reaching phase T_max bounds. The move must stay within reach: where following it (the
    true plant's inverse dynamics along the quintic, sampled) would take more than
    :data:`REACH_MARGIN` of a joint's effort limit, or its speed more than that share of the
    velocity limit, the move is halved, up to 4 times.
    """
    inner_lo, inner_hi = reference_box(robot)
    start = np.clip(np.zeros(robot.nv), inner_lo, inner_hi)
    signs = np.where(np.arange(robot.nv) % 2 == 0, 1.0, -1.0)
    scale = np.asarray(robot.joint_scale, dtype=float)
    for halving in range(5):
        move = DEFAULT_MOVE / 2**halving * scale
        goal = start + signs * move
        outside = (goal < inner_lo) | (goal > inner_hi)
        goal[outside] = (start - signs * move)[outside]
        goal = np.clip(goal, inner_lo, inner_hi)
        if _within_reach(robot, start, goal):
            break
    offset = DEFAULT_INITIAL_OFFSET * SFSMCGains().delta * scale
    away = np.where(goal >= start, -1.0, 1.0)  # start on the side away from the move
    initial = start + away * offset
    outside = (initial < inner_lo) | (initial > inner_hi)
    initial[outside] = (start - away * offset)[outside]
    initial = np.clip(initial, inner_lo, inner_hi)
    return start, goal, initial


#: The default move asks at most this share of each joint's effort and velocity limits.
REACH_MARGIN = 0.5


def _within_reach(robot: Robot, start: np.ndarray, goal: np.ndarray) -> bool:
    times = np.linspace(0.0, DEFAULT_MOVE_TIME, 61)
    q, v, a = Quintic(start=start, goal=goal, duration=DEFAULT_MOVE_TIME).evaluate(times)
    torque = np.array([robot.inverse_dynamics(*row) for row in zip(q, v, a, strict=True)])
    velocity_limit = np.asarray(robot.model.velocityLimit, dtype=float)
    speed_limit = np.where(velocity_limit > 0, velocity_limit, np.inf)  # 0: none given
    return bool(
        np.all(np.abs(torque).max(axis=0) <= REACH_MARGIN * robot.effort_limit)
        and np.all(np.abs(v).max(axis=0) <= REACH_MARGIN * speed_limit)
    )


def _plan_for_robot(
    robot: Robot,
    target: str,
    overrides: Mapping[str, Any],
    gains: SFSMCGains | None,
    rebuild: dict[str, Any],
) -> Plan:
    """The default case of a bare robot name (documented in the README).

    A quintic move of 0.5 rad per joint in 3 s from the (clipped) neutral pose, the arm starting
    2.5 delta (0.75 rad) off it at rest (:func:`default_move`); Table 1 gains with a0, a1
    estimated by eq 29 from the robot's own
    models, K1, K2 and rho_w ``"auto"`` (Table 1's for the implicit law, capped per joint for
    the sampling period for the explicit one), ``switching = "auto"`` (the set-valued sign for
    the implicit inertia-shaped law, tanh else); the robot's default uncertainty; eq 72
    generalised to n joints and scaled to the efforts; 10 s at 1 kHz, 2 RK4 substeps;
    ``form = auto``, the implicit law.
    """
    start, goal, initial = default_move(robot)
    reference = Quintic(start=start, goal=goal, duration=DEFAULT_MOVE_TIME)
    controller = ControllerSettings(
        **_present({"form": overrides["form"], "discretization": overrides["discretization"]})
    )
    base = gains or SFSMCGains(a0=None, a1=None, rho_w=None, k1=None, k2=None, switching="auto")
    base = _with_rho_w(base, overrides["rho_w"])
    seed = overrides["seed"] if overrides["seed"] is not None else 0
    simulation = _with_effort_limits(
        SimulationSettings(**_present({"duration": overrides["duration"]})), robot
    )
    sampling = SamplingSettings(seed=seed, **_present({"samples": overrides["samples"]}))
    base.check_joints(robot.nv)
    disturbance = default_disturbance(robot.nv, robot.effort_limit)
    case = Case("sfsmc", base, initial, np.zeros(robot.nv))
    sensing = _sensing(
        {},
        overrides["sensing"],
        robot,
        simulation,
        reference,
        robot.name,
        gains=base,
        start=(initial, np.zeros(robot.nv)),
        disturbance=disturbance,
    )
    plant_settings = _plant_settings(
        PlantSettings(), overrides["plant"], robot, simulation, robot.name
    )
    resolved = {
        "scenario": None,
        "target": target,
        "robot": robot.name,
        "urdf": str(robot.source.urdf),
        "reference": {
            "kind": "quintic",
            "start": start.tolist(),
            "goal": goal.tolist(),
            "duration": DEFAULT_MOVE_TIME,
        },
        "disturbance": {"kind": "default"},
        "initial_state": {"q": initial.tolist(), "v": [0.0] * robot.nv},
        "gains": base.to_dict(),
        "defaults": "bare robot name: see sfsmc.cases.plan.build_plan",
    }
    rebuild.setdefault("target", target)
    return Plan(
        name=robot.name,
        plant=robot,
        reference=reference,
        disturbance=disturbance,
        cases=(case,),
        controller=controller,
        simulation=simulation,
        metrics=MetricsSettings(),
        sampling=sampling,
        seed=seed,
        description=robot.source.description,
        rebuild=rebuild,
        resolved={
            **resolved,
            "sensing": dataclasses.asdict(sensing),
            "plant": plant_settings.to_dict(),
        },
        sensing=sensing,
        plant_settings=plant_settings,
        auto_differentiator_gain=_auto_gain(sensing, {}, overrides["sensing"]),
        auto_tracking_gain=_auto_gain(sensing, {}, overrides["sensing"], tracking=True),
    )


# -- a scenario ---------------------------------------------------------------------------------
def _plan_from_scenario(
    scenario: Scenario,
    purpose: str,
    robot_options: RobotOptions | None,
    overrides: Mapping[str, Any],
    gains: SFSMCGains | None,
    rebuild: dict[str, Any],
) -> Plan:
    where = str(scenario.path or scenario.name)
    comparison = bool(scenario.controllers or scenario.plant or scenario.analysis)
    if purpose == "compare":
        if scenario.analysis:
            raise ScenarioError(f"{where}: an analysis scenario has no closed loop to plan")
        if not scenario.controllers:
            raise ScenarioError(f"{where}: a comparison needs [[controllers]] tables")
    elif comparison:
        raise ScenarioError(
            f"{where}: a comparison or analysis scenario; run it with `sfsmc compare`"
        )
    seed = scenario.seed if overrides["seed"] is None else overrides["seed"]
    plant = _load_plant(scenario, robot_options)
    n = plant.nv
    simulation = from_table(SimulationSettings, scenario.simulation, f"{where}: simulation")
    if overrides["duration"] is not None:
        simulation = dataclasses.replace(simulation, duration=float(overrides["duration"]))
    simulation = _with_effort_limits(simulation, plant)
    metrics = from_table(MetricsSettings, scenario.metrics, f"{where}: metrics")
    if purpose == "compare" and metrics.delta is None:
        metrics = dataclasses.replace(metrics, delta=0.3)  # the paper's delta for every row
    sampling = from_table(SamplingSettings, {"seed": seed, **scenario.bounds}, f"{where}: bounds")
    if overrides["seed"] is not None:
        sampling = dataclasses.replace(sampling, seed=seed)
    if overrides["samples"] is not None:
        sampling = dataclasses.replace(sampling, samples=overrides["samples"])
    controller_table = dict(scenario.controller)
    for key in ("form", "discretization"):
        if overrides[key] is not None:
            controller_table[key] = overrides[key]
    controller = from_table(ControllerSettings, controller_table, f"{where}: controller")
    online = scenario.reference if scenario.reference.get("kind") == "online" else None
    disturbance = _disturbance(scenario, plant, seed)
    if online is not None:
        if not isinstance(plant, Robot):
            raise ScenarioError(f"{where}: reference kind = 'online' needs a URDF robot")
        q0, v0 = _initial_state(
            scenario.initial_state, n, f"{where}: initial_state", default_move(plant)[0]
        )
        sensing = _sensing(
            scenario.sensing,
            overrides["sensing"],
            plant,
            simulation,
            None,
            where,
            gains=gains or scenario.gains,
            reference_acceleration=_online_acceleration(online),
            disturbance=disturbance,
        )
        q_seen, v_seen = first_measurement(sensing, simulation.dt, q0, v0)
        reference = online_reference(online, q_seen, v_seen, plant, where=f"{where}: reference")
    elif scenario.reference:
        reference = reference_from_spec(scenario.reference, n, scenario.base_dir)
    elif purpose == "compare":
        raise ScenarioError(f"{where}: a comparison needs a [reference]")
    elif isinstance(plant, Robot):
        start, goal, _ = default_move(plant)
        reference = Quintic(start=start, goal=goal, duration=DEFAULT_MOVE_TIME)
    else:
        raise ScenarioError(f"{where}: a closed-form plant needs a [reference]")
    q0, v0 = _initial_state(
        scenario.initial_state, n, f"{where}: initial_state", reference.evaluate(0.0)[0]
    )
    if online is None:
        sensing = _sensing(
            scenario.sensing,
            overrides["sensing"],
            plant,
            simulation,
            reference,
            where,
            gains=gains or scenario.gains,
            start=(q0, v0),
            disturbance=disturbance,
        )
    base = _with_rho_w(gains or scenario.gains, overrides["rho_w"])
    cases = _cases(scenario, base, q0, v0, n, where, overrides["rho_w"])
    plant_settings = _plant_settings(
        scenario.plant_settings, overrides["plant"], plant, simulation, where
    )
    plan_rebuild = {**rebuild}
    if scenario.path is None:
        plan_rebuild.pop("target", None)
    return Plan(
        name=scenario.name,
        plant=plant,
        reference=reference,
        disturbance=disturbance,
        cases=cases,
        controller=controller,
        simulation=simulation,
        metrics=metrics,
        sampling=sampling,
        seed=seed,
        description=scenario.description,
        controllers=_entries(scenario, where) if purpose == "compare" else (),
        paper=scenario.paper,
        scenario=scenario.path.resolve() if scenario.path else None,
        rebuild=plan_rebuild,
        resolved={
            "scenario": str(scenario.path.resolve()) if scenario.path else None,
            "robot": getattr(plant, "name", repr(plant)),
            "urdf": str(plant.source.urdf) if isinstance(plant, Robot) else None,
            "reference": scenario.reference or {"kind": "quintic (default move)"},
            "disturbance": scenario.disturbance or {"kind": "default"},
            "initial_state": {"q": q0.tolist(), "v": v0.tolist()},
            "variants": scenario.variants,
            "gains": base.to_dict(),
            "sensing": dataclasses.asdict(sensing),
            "plant": plant_settings.to_dict(),
        },
        sensing=sensing,
        online=online,
        plant_settings=plant_settings,
        auto_differentiator_gain=_auto_gain(sensing, scenario.sensing, overrides["sensing"]),
        auto_tracking_gain=_auto_gain(
            sensing, scenario.sensing, overrides["sensing"], tracking=True
        ),
    )


def _load_plant(scenario: Scenario, options: RobotOptions | None) -> Robot | Plant:
    """The scenario's closed-form plant (``plant = "sip"``) or its robot."""
    if scenario.plant:
        if scenario.plant not in PLANTS:
            raise ScenarioError(
                f"{scenario.path}: unknown plant '{scenario.plant}' (accepted: "
                f"{', '.join(PLANTS)}; or give a robot)"
            )
        return PLANTS[scenario.plant]()
    if options is None:
        return scenario.load_robot()
    if not scenario.robot:
        raise ScenarioError(f"{scenario.path or scenario.name}: names no robot")
    return load_robot(
        scenario.robot,
        srdf=options.srdf or scenario.srdf,
        gravity=options.gravity or scenario.gravity,
        lock=options.lock if options.lock is not None else scenario.lock,
        keep=[*options.keep, *scenario.keep],
        uncertainty=scenario.uncertainty,
    )


def _plant_override(plant: Mapping[str, Any] | str | PlantSettings | None) -> Any:
    """``plant=`` as plain values (a table, the option's text, or a PlantSettings' table)."""
    if plant is None:
        return None
    if isinstance(plant, PlantSettings):
        return {"replace": plant.to_table()}
    if isinstance(plant, str):
        return plant
    if not isinstance(plant, Mapping):
        raise ScenarioError(f"plant = {plant!r} must be a [plant] table or KEY=VALUE,... text")
    return dict(plant)


def _plant_settings(
    base: PlantSettings,
    override: Any,
    plant: Robot | Plant,
    simulation: SimulationSettings,
    where: str,
) -> PlantSettings:
    """``[plant]`` with the ``plant=`` override over it, checked on the robot before any work:
    per-joint lengths, the payload's link, and for MuJoCo its model built once (installed, the
    file compiled, the same joints in the same order)."""
    if isinstance(override, str):
        settings = PlantSettings.from_option(override, base)
    elif isinstance(override, Mapping) and set(override) == {"replace"}:
        settings = PlantSettings.from_mapping(override["replace"], f"{where}: plant")
    elif isinstance(override, Mapping):
        settings = PlantSettings.from_mapping({**base.to_table(), **override}, f"{where}: plant")
    else:
        settings = base
    if settings.is_default:
        return settings
    if not isinstance(plant, Robot):
        raise ScenarioError(f"{where}: [plant] needs a URDF robot, not the closed-form {plant!r}")
    from ..simulation.effects import plant_effects

    effects = plant_effects(plant, settings)
    if settings.engine == "mujoco":
        from ..simulation.mujoco_plant import build_mujoco_model

        build_mujoco_model(plant, effects, simulation.dt / simulation.substeps)
    return settings


#: The velocity estimator of a ``[sensing]`` setup with noise, quantization or a delay that
#: names none: the one the sampled-loop analysis and ``benchmarks/envelope.py`` favour
#: (readings item 35); a closed-form plant has no nominal model for it: the difference.
DEFAULT_ESTIMATOR = "observer"


def _sensing(
    table: Mapping[str, Any],
    override: Mapping[str, Any] | None,
    plant: Robot | Plant,
    simulation: SimulationSettings,
    reference: Reference | None,
    where: str,
    *,
    gains: SFSMCGains | None = None,
    reference_acceleration: float | None = None,
    start: tuple[np.ndarray, np.ndarray] | None = None,
    disturbance: Disturbance | None = None,
) -> SensingSettings:
    """``[sensing]`` with the ``--sensing`` keys over it, checked against the run and the robot.

    A setup with noise, quantization or a delay that names no velocity estimator takes
    :data:`DEFAULT_ESTIMATOR`. Refused before the work: a delay of as many samples as the run
    or more, a quantization step coarser than a joint's range. A differentiator's ``"auto"``
    gain is set from the accelerations the run needs (:func:`needed_acceleration`).
    """
    merged = {**table, **(override or {})}
    if not merged:
        return SensingSettings()
    measures = any(merged.get(k) for k in ("position_noise", "position_resolution", "delay"))
    if measures and "velocity" not in merged:
        merged["velocity"] = DEFAULT_ESTIMATOR if isinstance(plant, Robot) else "difference"
    settings = SensingSettings.from_mapping(merged, f"{where}: sensing")
    samples = round(simulation.duration / simulation.dt)
    if settings.delay >= samples:
        raise SensingError(
            f"{where}: sensing.delay = {settings.delay} samples is as long as the run or longer "
            f"({samples} samples of {simulation.dt:g} s): the controller would never see a "
            "measurement of the run"
        )
    if settings.position_resolution > 0 and isinstance(plant, Robot):
        span = np.asarray(plant.upper) - np.asarray(plant.lower)
        coarse = np.flatnonzero(np.isfinite(span) & (settings.position_resolution > span))
        if coarse.size:
            j = int(coarse[0])
            raise SensingError(
                f"{where}: sensing.position_resolution = {settings.position_resolution:g} is "
                f"coarser than joint '{plant.joint_names[j]}''s whole range ({span[j]:.4g}): "
                "the encoder could not tell its positions apart"
            )
    if settings.velocity == "observer" and not isinstance(plant, Robot):
        raise ScenarioError(
            f"{where}: sensing.velocity = 'observer' runs the nominal model of a URDF robot; "
            f"{plant.name} has none (use difference, filtered or differentiator)"
        )
    if settings.velocity == "observer":
        settings = tone_settings(settings, plant, disturbance, simulation, where)
        rate = settings.observer_rate
        if isinstance(rate, tuple) and len(rate) != plant.nv:
            raise SensingError(
                f"{where}: sensing.observer_rate has {len(rate)} values, expected 1 or "
                f"n = {plant.nv} (one per joint of {plant.name})"
            )
        if rate is None or rate == "auto":  # the default: each joint's, from the disturbance
            auto = dataclasses.replace(settings, observer_rate="auto")
            rates = disturbance_rate(plant, disturbance, simulation.duration)
            # a term that acts in antiphase is not followed: the torque made from the estimate
            # acts (delay + 3/2) h after it was measured (the delay, the sample, half a sample
            # of the held torque); at omega times that >= pi it lands half a period late
            age = (settings.delay + 1.5) * simulation.dt
            frequency = disturbance_frequency(plant, disturbance, simulation.duration)
            return auto.resolve_rate(np.where(age * frequency < math.pi, rates, 0.0))
        return settings
    automatic = "auto" in (settings.differentiator_gain, settings.differentiator_tracking_gain)
    if settings.velocity != "differentiator" or not automatic:
        return settings
    gains = gains or SFSMCGains()
    if reference is not None:
        runs = [(reference, *start)] if start is not None else [(reference, None, None)]
        needed, tracking = (
            run_accelerations(plant, gains, runs, simulation.duration, disturbance, reaching=r)
            for r in (True, False)
        )
    else:  # an online reference starts where the robot is: no reaching to follow
        peak = np.full(plant.nv, reference_acceleration or 0.0)
        needed = run_accelerations(plant, gains, [], simulation.duration, disturbance, peak)
        tracking = needed
    return settings.resolve_gain(needed, simulation.dt, tracking)


def _auto_gain(
    sensing: SensingSettings,
    table: Mapping[str, Any],
    override: Mapping[str, Any] | None,
    *,
    tracking: bool = False,
) -> bool:
    """Whether a differentiator's gain (``tracking``: its tracking gain) was left ``"auto"``
    by the scenario and ``--sensing``."""
    merged = {**table, **(override or {})}
    gain = merged.get("differentiator_gain", "auto")
    if tracking:
        gain = merged.get("differentiator_tracking_gain", "auto" if gain == "auto" else None)
    return sensing.velocity == "differentiator" and gain == "auto"


def campaign_sensing(
    plan: Plan, q0: np.ndarray, v0: np.ndarray, references: Sequence[Reference] | None
) -> Plan:
    """``plan`` with a differentiator's ``"auto"`` gain resolved for a whole campaign.

    The plan resolves it for its own case (:func:`needed_acceleration` at the case's start);
    the runs of ``certify`` start anywhere in the limits at up to the velocity limits, and a
    gain sized for the default start lets the differentiator lose its sliding mode there
    (UR5, clean: L = 44 rad/s^2, 3 of 4 runs from such starts diverged with a velocity
    error RMS of 21 rad/s). So the gain covers every run: per joint, the largest reference
    acceleration and |S0| over the runs (``references``, one per run, or the plan's own).
    The gain is written into :attr:`Plan.rebuild`, so the workers and the worst case's replay
    measure with it. Any other plan is returned as it is.
    """
    if not plan.auto_differentiator_gain or plan.online is not None:
        return plan
    robot, gains = plan.robot, plan.cases[0].gains
    references = references if references is not None else [plan.reference] * len(q0)
    needed, tracking = (
        run_accelerations(
            robot,
            gains,
            zip(references, q0, v0, strict=True),
            plan.simulation.duration,
            plan.disturbance,
            reaching=reaching,
        )
        for reaching in (True, False)
    )
    # the tracking gain is the campaign's too, unless it was given
    unpinned = plan.auto_tracking_gain and plan.sensing.differentiator_tracking_gain is not None
    auto_settings = dataclasses.replace(
        plan.sensing,
        differentiator_gain="auto",
        differentiator_tracking_gain="auto"
        if unpinned
        else plan.sensing.differentiator_tracking_gain,
    )
    sensing = auto_settings.resolve_gain(needed, plan.simulation.dt, tracking)
    if plan.sensing.differentiator_tracking_gain is None:  # one gain, as resolved before
        sensing = dataclasses.replace(
            sensing, differentiator_tracking_gain=None, differentiator_switch_time=None
        )
    override = {**(plan.rebuild.get("sensing") or {})}
    override["differentiator_gain"] = list(sensing.differentiator_gain)
    if unpinned:
        override["differentiator_tracking_gain"] = list(sensing.differentiator_tracking_gain)
    return dataclasses.replace(
        plan,
        sensing=sensing,
        rebuild={**plan.rebuild, "sensing": override},
        resolved={**plan.resolved, "sensing": dataclasses.asdict(sensing)},
    )


def with_switch_time(plan: Plan, design) -> Plan:
    """``plan`` with a differentiator's ``differentiator_switch_time = "auto"`` set to the
    design's sampled bound on the reaching phase, T_r of the implicit law
    (:attr:`sfsmc.control.design.Design.implicit`, valid from any start, readings item 37):
    after it the surface is reached and the reaching law's acceleration at the start is not
    needed, so the differentiator takes its tracking gain (docs/measurements.md). A law
    without that bound (the explicit one) keeps one gain. The values are written into
    :attr:`Plan.rebuild`, so a campaign's workers and the worst case's replay measure with
    them. Any other plan is returned as it is."""
    if plan.sensing.differentiator_switch_time != "auto":
        return plan
    bound = None if design.implicit is None else float(design.implicit.T_r_sampled)
    sensing = plan.sensing.resolve_switch_time(bound)
    override = {**(plan.rebuild.get("sensing") or {})}
    override["differentiator_gain"] = list(np.atleast_1d(sensing.differentiator_gain))
    if sensing.differentiator_tracking_gain is None:
        override.pop("differentiator_tracking_gain", None)
        override.pop("differentiator_switch_time", None)
    else:
        override["differentiator_tracking_gain"] = list(
            np.atleast_1d(sensing.differentiator_tracking_gain)
        )
        override["differentiator_switch_time"] = sensing.differentiator_switch_time
    return dataclasses.replace(
        plan,
        sensing=sensing,
        rebuild={**plan.rebuild, "sensing": override},
        resolved={**plan.resolved, "sensing": dataclasses.asdict(sensing)},
    )


def run_accelerations(
    plant: Robot | Plant,
    gains: SFSMCGains,
    runs: Iterable[tuple[Reference, np.ndarray | None, np.ndarray | None]],
    duration: float,
    disturbance: Disturbance | None,
    peak: np.ndarray | None = None,
    *,
    reaching: bool = True,
) -> np.ndarray:
    """What a differentiator must follow over ``runs`` [rad/s^2] per joint:
    :func:`needed_acceleration` at the largest reference peak |a_d| over ``duration`` and the
    largest |S0| of the runs' starts (q0, v0; None: no reaching), plus the disturbance's
    :func:`disturbance_acceleration`. ``peak``: a reference peak to start from (an online
    reference's declared acceleration). ``reaching = False``: once the surface is reached,
    the reaching law's part at the 1 rad/s floor of |S| (the tracking gain's; readings item
    35)."""
    times = np.linspace(0.0, duration, 2001)
    peak = np.zeros(plant.nv) if peak is None else np.asarray(peak, dtype=float)
    speed = np.ones(plant.nv)
    for reference, q0, v0 in runs:
        peak = np.maximum(peak, np.abs(np.asarray(reference.evaluate(times)[2])).max(axis=0))
        if q0 is not None and reaching:
            speed = np.maximum(speed, reaching_speed(plant, gains, q0, v0, reference))
    needed = needed_acceleration(peak, gains, plant.nv, speed)
    return needed + disturbance_acceleration(plant, disturbance, duration)


def needed_acceleration(
    reference_peak: np.ndarray, gains: SFSMCGains, n: int, reaching_speed: np.ndarray
) -> np.ndarray:
    """The accelerations a run needs per joint [rad/s^2]: twice the reference's peak |a_d| and
    the reaching law's K1 |S0|^nu1 + K2 |S0|^nu2 at the |S| the run starts from (at least
    1 rad/s; the inertia-shaped form's gains are accelerations; Table 1's 5 where "auto").
    The disturbance and the model error are cancelled by the torque, not by the joint's motion
    (what the joint feels of the disturbance before the estimate cancels it is
    :func:`disturbance_acceleration`), so the worst case of effort over inertia (which set L to
    2e6-2.4e7 on UR5 and Panda) is not what the differentiator has to follow (readings item
    35)."""
    k1 = np.broadcast_to(np.asarray(5.0 if gains.k1 is None else gains.k1, float), (n,))
    k2 = np.broadcast_to(np.asarray(5.0 if gains.k2 is None else gains.k2, float), (n,))
    s = np.maximum(np.asarray(reaching_speed, dtype=float), 1.0)
    return 2.0 * np.asarray(reference_peak, float) + k1 * s**gains.nu1 + k2 * s**gains.nu2


def disturbance_acceleration(
    plant: Robot | Plant, disturbance: Disturbance | None, duration: float
) -> np.ndarray:
    """What the disturbance does to each joint before the estimate cancels it [rad/s^2]:
    max_t |d_i(t)| over the run over 1 / (M^-1)_ii at the robot's neutral position, the
    inertia joint i presents to its own torque (0 for a closed-form plant or no disturbance).

    The one-sample estimate cancels d a sample late, and a light wrist follows what is left:
    xArm7's last joint (1e-4 kg m^2) under eq 72 scaled to its 20 N m, 0.5 N m at its peak,
    accelerates at up to 5000 rad/s^2, and a differentiator sized for the reference alone
    (L = 300) loses its sliding mode and the run diverges (readings item 35).
    """
    if disturbance is None or not isinstance(plant, Robot):
        return np.zeros(plant.nv)
    times = np.arange(0.0, min(duration, 10.0), 2.5e-4)  # 40 samples per period at 100 Hz
    peak = np.abs(np.asarray(disturbance(times))).max(axis=0)
    return peak * np.diag(np.linalg.inv(plant.mass_matrix(plant.neutral())))


def disturbance_rate(
    plant: Robot | Plant, disturbance: Disturbance | None, duration: float
) -> np.ndarray:
    """How fast the disturbance changes each joint's acceleration [rad/s^3]: max_t |d_i'(t)|
    over the run (central differences at 40 samples per period of 100 Hz) times (M^-1)_ii at
    the robot's neutral position, as :func:`disturbance_acceleration` (0 without one): the
    part of the acceleration the observer's model misses that moves fastest
    (:meth:`sfsmc.simulation.sensing.SensingSettings.resolve_rate`)."""
    if disturbance is None or not isinstance(plant, Robot):
        return np.zeros(plant.nv)
    rate = np.abs(_disturbance_derivative(disturbance, duration))
    return rate.max(axis=0) * np.diag(np.linalg.inv(plant.mass_matrix(plant.neutral())))


#: Sampling step of the disturbance's derivatives [s]: 40 samples per period of 100 Hz.
_DERIVATIVE_STEP = 2.5e-4


def _disturbance_derivative(disturbance: Disturbance, duration: float) -> np.ndarray:
    """d'(t) over the run (its first 10 s), central differences at :data:`_DERIVATIVE_STEP`,
    shape (samples, nv)."""
    times = np.arange(0.0, min(duration, 10.0) + _DERIVATIVE_STEP, _DERIVATIVE_STEP)
    return np.gradient(np.asarray(disturbance(times), dtype=float), _DERIVATIVE_STEP, axis=0)


#: How much of its amplitude a disturbance's tone may change by in one sample, as the
#: observer's resonant mode models it (its ``observer_resonance_rate``, :func:`tone_settings`):
#: measured on Z1 and xArm7 behind 0 and 5 samples, the velocity error moved by under 10 %
#: between 1e-3 and 1e-2.
TONE_DRIFT = 3e-3

#: Share of the disturbance's derivative's power its dominant tone must hold to be modelled.
TONE_SHARE = 0.5


def disturbance_tone(
    plant: Robot | Plant, disturbance: Disturbance | None, duration: float, dt: float
) -> tuple[float, np.ndarray] | None:
    """The disturbance's dominant tone: its frequency [Hz] and each joint's amplitude of it
    through that joint's inertia [rad/s^2] ((M^-1)_ii at the neutral pose, as
    :func:`disturbance_acceleration`), or None when it has none.

    The tone is the largest peak of d'(t)'s power spectrum summed over the joints (the run's
    first 10 s at 4 kHz, the frequency refined between bins by a parabola through the peak's
    magnitudes), kept if it holds at least :data:`TONE_SHARE` of that power and lies below the
    control rate's Nyquist frequency: eq 72's 0.5 sin(200 pi t), 100 Hz, holds 99.99 % of it.
    A disturbance of many comparable tones, a state-dependent one (a closed-form plant's) or
    none has no tone.
    """
    if disturbance is None or not isinstance(plant, Robot):
        return None
    span = min(duration, 10.0)
    times = np.arange(0.0, span, _DERIVATIVE_STEP)
    values = np.asarray(disturbance(times), dtype=float)
    spectrum = np.fft.rfft(values - values.mean(axis=0), axis=0)
    frequency = np.fft.rfftfreq(len(times), _DERIVATIVE_STEP)
    power = (np.abs(spectrum) ** 2).sum(axis=1) * frequency**2  # of d': (omega |D|)^2
    if len(power) < 4 or power[1:].sum() <= 0:
        return None
    k = int(np.argmax(power[1:-1])) + 1
    band = slice(k - 1, k + 2)
    if power[band].sum() < TONE_SHARE * power[1:].sum():
        return None
    magnitude = np.sqrt(power[band])
    curve = magnitude[0] - 2 * magnitude[1] + magnitude[2]
    shift = 0.5 * (magnitude[0] - magnitude[2]) / curve if curve < 0 else 0.0
    tone = float((k + shift) * (frequency[1] - frequency[0]))
    if not 0 < tone < 0.5 / dt:
        return None
    amplitude = 2 * np.sqrt((np.abs(spectrum[band]) ** 2).sum(axis=0)) / len(times)  # [N m]
    inertia = np.diag(np.linalg.inv(plant.mass_matrix(plant.neutral())))
    return tone, amplitude * inertia


def tone_settings(
    settings: SensingSettings,
    plant: Robot | Plant,
    disturbance: Disturbance | None,
    simulation: SimulationSettings,
    where: str,
) -> SensingSettings:
    """An observer's ``observer_resonance`` and ``observer_resonance_rate`` resolved: "auto"
    takes the disturbance's dominant tone (:func:`disturbance_tone`; "none" without one), and
    the rate per joint :data:`TONE_DRIFT` times that joint's amplitude of it, per sample.

    The automatic rate models the tone only on the joints where the observer's random walk at
    its default rate would not follow it (amplitude times omega above
    :data:`~sfsmc.control.measurement.DEFAULT_OBSERVER_RATE`: the light wrists), and only while
    (delay + 3/2) h omega < pi, as the automatic observer rate follows a term
    (:func:`disturbance_frequency`): behind five samples the analysis found the loop with
    xArm7's modelled tone unstable (radius 1.0118 for the default settings) and the
    filters it then needed left the default case 2.5e-2 rad off. Elsewhere a joint gets rate 0
    (no mode there; a nearly undriven mode would only be a pole at 1). "none" if no joint
    keeps one. A frequency given is the user's: it is modelled on every joint the disturbance
    reaches, whatever the delay, and checked against the Nyquist frequency before the work."""
    tone, drift = settings.observer_resonance, settings.observer_resonance_rate
    if settings.velocity != "observer" or tone == "none":
        return settings
    found = disturbance_tone(plant, disturbance, simulation.duration, simulation.dt)
    none = dataclasses.replace(settings, observer_resonance="none", observer_resonance_rate=None)
    automatic = tone == "auto"
    if automatic:
        if found is None:
            return none
        tone = found[0]
    nyquist = 0.5 / simulation.dt
    if tone >= nyquist:
        raise SensingError(
            f"{where}: sensing.observer_resonance = {tone:g} Hz must be below the Nyquist "
            f"frequency {nyquist:g} Hz of dt = {simulation.dt:g} s"
        )
    if drift == "auto":
        if found is not None and abs(found[0] - tone) <= 1.0 / min(simulation.duration, 10.0):
            amplitude = found[1]
        else:  # a tone given that d(t) does not show: its peak through the inertia, at most
            amplitude = disturbance_acceleration(plant, disturbance, simulation.duration)
        omega = 2 * math.pi * tone
        age = (settings.delay + 1.5) * simulation.dt
        followed = (amplitude * omega > DEFAULT_OBSERVER_RATE) & (age * omega < math.pi)
        if not automatic:  # a tone the user asked for: on every joint that feels it
            followed = amplitude > 0
            if not np.any(followed):
                raise SensingError(
                    f"{where}: sensing.observer_resonance = {tone:g} Hz: the disturbance gives "
                    "it no amplitude to model (give observer_resonance_rate, or 'none')"
                )
        if not np.any(followed):
            return none
        drift = tuple(
            float(x) for x in np.where(followed, TONE_DRIFT * amplitude, 0.0) / simulation.dt
        )
    elif isinstance(drift, tuple) and len(drift) != plant.nv:
        raise SensingError(
            f"{where}: sensing.observer_resonance_rate has {len(drift)} values, expected 1 or "
            f"n = {plant.nv} (one per joint of {plant.name})"
        )
    tone = float(tone)
    return dataclasses.replace(settings, observer_resonance=tone, observer_resonance_rate=drift)


def disturbance_frequency(
    plant: Robot | Plant, disturbance: Disturbance | None, duration: float
) -> np.ndarray:
    """The angular frequency of each joint's fastest disturbance term [rad/s]: max_t |d_i''|
    / max_t |d_i'| over the run, sampled as :func:`disturbance_rate` (for one sinusoid its
    angular frequency, within 1 % at 40 samples a period; 622 rad/s for eq 72's 100 Hz term); 0
    where d_i does not move.

    The observer's ``"auto"`` rate follows the disturbance only on the joints where (delay +
    3/2) h omega < pi, as the plan resolves ``[sensing]``: the torque made from an estimate
    acts that long after the measurement (the delay, the sample, half a sample of the held
    torque), and a term it lands on half a period late is made worse, not cancelled. Measured
    on xArm7's and Z1's light wrists under eq 72 (omega = 622 rad/s): following it behind 0 to
    3 samples lowered the largest tracking error over the last 2 s (xArm7, quarter reaching
    step: 3.6e-3 -> 2.0e-3 rad behind none, 8.7e-3 -> 5.6e-3 behind three; the limit there is
    at 3.55 samples), behind 4 and 5 it raised it (1.1e-2 -> 2.6e-2, 1.4e-2 -> 3.0e-2)."""
    if disturbance is None or not isinstance(plant, Robot):
        return np.zeros(plant.nv)
    rate = _disturbance_derivative(disturbance, duration)
    curvature = np.abs(np.gradient(rate, _DERIVATIVE_STEP, axis=0)).max(axis=0)
    slope = np.abs(rate).max(axis=0)
    return np.divide(curvature, slope, out=np.zeros_like(slope), where=slope > 0)


def reaching_speed(
    robot: Robot, gains: SFSMCGains, q0: np.ndarray, v0: np.ndarray, reference: Reference
) -> np.ndarray:
    """|S_i| of eq 36 at a run's start (q0, v0) [rad/s]: |e_dot| plus the e-part, capped as the
    implicit law caps it (:func:`sfsmc.control.design.default_velocity_cap`)."""
    q_d, v_d, _ = (np.asarray(x, dtype=float).reshape(-1) for x in reference.evaluate(0.0))
    c = switching_constants(gains.delta, gains.alpha, gains.r)
    e = np.asarray(q0, float) - q_d
    part = np.abs(
        gains.vector("c1", robot.nv) * f(e, c) + gains.vector("c2", robot.nv) * sig(e, gains.beta)
    )
    speed = reference_peak_speed(reference, SPEED_HORIZON, 1e-2)
    cap = np.asarray(default_velocity_cap(robot, speed), dtype=float)
    return np.abs(np.asarray(v0, float) - v_d) + np.minimum(part, cap)


def _online_acceleration(online: Mapping[str, Any]) -> float:
    """The largest acceleration an online reference's ``max_acceleration`` allows [rad/s^2]."""
    value = online.get("max_acceleration", 2.0)
    return float(np.max(np.abs(np.asarray(value, dtype=float))))


def _disturbance(scenario: Scenario, plant: Robot | Plant, seed: int) -> Disturbance:
    """The scenario's d(t); a closed-form plant carries its own (the SIP's eq 91), so none.

    The default (no table, or ``kind = "default"``) is eq 72 on n joints scaled to the robot's
    effort limits (:func:`sfsmc.simulation.disturbances.default_disturbance`).
    """
    n = plant.nv
    effort = plant.effort_limit if isinstance(plant, Robot) else None
    if not scenario.disturbance:
        return NoDisturbance(n) if scenario.plant else default_disturbance(n, effort)
    return disturbance_from_spec(scenario.disturbance, n, seed, effort=effort)


def _cases(
    scenario: Scenario,
    base: SFSMCGains,
    q0: np.ndarray,
    v0: np.ndarray,
    n: int,
    where: str,
    rho_w: float | None,
) -> tuple[Case, ...]:
    cases = []
    for i, variant in enumerate(scenario.variants or [{}]):
        vwhere = f"{where}: variants[{i}]"
        unknown = sorted(set(variant) - set(_VARIANT_KEYS))
        if unknown:
            raise ScenarioError(
                f"{vwhere}: unknown key '{unknown[0]}' (accepted: {', '.join(_VARIANT_KEYS)})"
            )
        gains = base
        if "gains" in variant:
            merged = {**_gain_fields(base), **variant["gains"]}
            gains = _with_rho_w(SFSMCGains.from_mapping(merged, where=f"{vwhere}.gains"), rho_w)
        gains.check_joints(n)
        initial = variant.get("initial_state", {})
        vq0, vv0 = _initial_state(initial, n, vwhere, q0)
        if "v" not in initial:  # the scenario's [initial_state] v, not zero
            vv0 = v0
        label = str(variant.get("label", "sfsmc" if not scenario.variants else f"case{i + 1}"))
        cases.append(Case(check_label(label, f"{vwhere}.label"), gains, vq0, vv0))
    labels = [c.label for c in cases]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"{where}: variant labels must be unique, got {labels}")
    return tuple(cases)


def _entries(scenario: Scenario, where: str) -> tuple[ControllerEntry, ...]:
    from ..control.controllers import CONTROLLERS

    entries = []
    for i, table in enumerate(scenario.controllers):
        unknown = sorted(set(table) - set(_ENTRY_KEYS))
        if unknown:
            raise ScenarioError(
                f"{where}: controllers[{i}]: unknown key '{unknown[0]}' (accepted: "
                f"{', '.join(_ENTRY_KEYS)})"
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
        label = check_label(str(table.get("label", kind)), f"{where}: controllers[{i}].label")
        entries.append(ControllerEntry(kind, label, dict(gains)))
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"{where}: controller labels must be unique, got {labels}")
    return tuple(entries)


# -- small helpers ------------------------------------------------------------------------------
_LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9 _.+=,()-]{0,63}")


def check_label(label: str, where: str) -> str:
    """A case or controller label, which names a folder or file of the run directory: letters,
    digits, spaces and ``_.+=,()-``, starting with a letter or digit, at most 64 characters
    (so never ``..``, a ``/`` or a hidden name)."""
    if not _LABEL.fullmatch(label) or ".." in label:
        raise ScenarioError(
            f"{where} = {label!r} cannot name a file of the run: use letters, digits, spaces "
            "and _.+=,()- (starting with a letter or digit, at most 64 characters, no '..')"
        )
    return label


def _present(values: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in values.items() if v is not None}


def _with_rho_w(gains: SFSMCGains, rho_w: float | None) -> SFSMCGains:
    return gains if rho_w is None else dataclasses.replace(gains, rho_w=rho_w)


def _gain_fields(gains: SFSMCGains) -> dict[str, Any]:
    return {f.name: getattr(gains, f.name) for f in dataclasses.fields(gains)}


def _vector(value: Any, n: int, where: str) -> np.ndarray:
    items = value if isinstance(value, list | tuple) else [value]
    if any(isinstance(x, bool) or not isinstance(x, int | float) for x in items):
        raise ScenarioError(f"{where} = {value!r} must be a number or a list of {n} numbers")
    array = np.array(value if isinstance(value, list | tuple) else [value] * n, dtype=float)
    if array.shape != (n,):
        raise ScenarioError(f"{where} has {array.size} entries but the robot has {n} joints")
    if not np.all(np.isfinite(array)):
        raise ScenarioError(f"{where} = {array.tolist()} must be finite")
    return array


def _initial_state(
    spec: Mapping[str, Any], n: int, where: str, default_q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    unknown = sorted(set(spec) - set(_INITIAL_KEYS))
    if unknown:
        raise ScenarioError(f"{where}: unknown key '{unknown[0]}' (accepted: q, v)")
    q0 = _vector(spec["q"], n, f"{where}.q") if "q" in spec else np.asarray(default_q, float)
    v0 = _vector(spec["v"], n, f"{where}.v") if "v" in spec else np.zeros(n)
    return q0, v0


def robot_source(robot: Robot) -> dict[str, Any]:
    """How to load ``robot`` again (summary.json's ``robot_source``; the viewer reads it)."""
    return {
        "name": robot.name,
        "urdf": str(Path(robot.source.urdf).resolve()),
        "srdf": str(Path(robot.source.srdf).resolve()) if robot.source.srdf else None,
        "lock": list(robot.locked_joints),
        "keep": [],
        "gravity": robot.gravity.tolist(),
        "package_dirs": [str(Path(p).resolve()) for p in robot.source.package_dirs],
        "files_sha256": robot.file_digests(),  # `sfsmc view` refuses a file edited since
    }
