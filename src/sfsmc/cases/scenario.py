"""Scenarios: one TOML file that says everything about a case.

A scenario names the robot and sets its gravity, locked joints, model uncertainty, disturbance,
reference, initial state, controller and gains, sampling, duration and metrics. Any section may
be left out; what is left out takes the documented default (the paper's Table 1 gains, the
robot folder's defaults, the paper's eq-72 disturbance on n joints, ...). Unknown keys are
refused, with the accepted ones listed. Paths inside a scenario are relative to its file.

Layout (every key optional but ``robot``)::

    name = "paper_table2"
    description = "Section IV.A, SFSMC"
    robot = "paper_2dof"            # URDF path, robot folder, or a known robot name
    srdf = "arm.srdf"               # rotor parameters (default: found beside the URDF)
    gravity = [0.0, 0.0, -9.8]      # [m/s^2]
    lock = ["finger"]               # joints to lock (default: names with finger/gripper)
    keep = []                       # joints never locked
    seed = 0

    [uncertainty]   mass_scale = 0.8 | {link = factor, ...}  or  nominal_urdf = "..."
    [disturbance]   kind = "paper" | "none" | "sinusoid" | "noise" | "default", ...
    [reference]     kind = "paper" | "sinusoid" | "quintic" | "minimum_jerk" | "csv" | "online", ...
    [initial_state] q = [...], v = [...]
    [controller]    kind = "sfsmc", form = "auto" | "paper" | "inertia_shaped",
                    discretization = "implicit" | "explicit", velocity_cap, tde, tde_filter, ...
    [gains]         delta = 0.3, beta = 1.9, c1 = 3.0, ... (Table 1 fields) [simulation]    dt =
    0.001, substeps = 2, duration = 10.0, effort_limits = false [sensing]       position_resolution,
    position_noise, velocity, delay, ... (sfsmc.simulation.sensing) [metrics]       start = 2.0,
    tolerance = 1e-3 [bounds]        samples = 4096 [paper]         published numbers to print
    beside ours (iae, eci, ...) [[variants]]    label = "case 2", initial_state = {q = [...]}, gains
    = {beta = 1.5} plant = "sip"   a closed-form plant instead of a robot (sfsmc compare)
    [plant]         engine = "pinocchio" | "mujoco", coulomb_friction, viscous_friction,
                    damping, armature, actuator_lag, payload, payload_offset, payload_link
                    (sfsmc.plant_settings; the plant only, never the law's model)
    [[controllers]] kind = "ftsmc", label = "FTSMC", gains = {...}   (sfsmc compare) analysis =
    "sliding_phase" | "switching_functions"   Figures 2 and 1 (sfsmc compare)
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ..control.gains import SFSMCGains
from ..exceptions import MissingFileError, ScenarioError
from ..model.uncertainty import Uncertainty
from ..plant_settings import PlantSettings
from ..settings import SamplingSettings

_TOP_LEVEL = {
    "name": str,
    "description": str,
    "robot": str,
    "srdf": str,
    "gravity": list,
    "lock": list,
    "keep": list,
    "seed": int,
    "uncertainty": dict,
    "disturbance": dict,
    "reference": dict,
    "initial_state": dict,
    "controller": dict,
    "gains": dict,
    "simulation": dict,
    "sensing": dict,
    "metrics": dict,
    "bounds": dict,
    "paper": dict,
    "variants": list,
    "plant": (str, dict),
    "controllers": list,
    "analysis": str,
}

_BOUNDS_KEYS = tuple(f.name for f in fields(SamplingSettings))


@dataclass(frozen=True)
class Scenario:
    """A parsed, validated scenario file; sections the toolkit reads later stay as tables."""

    name: str
    robot: str
    path: Path | None = None
    description: str = ""
    srdf: Path | None = None
    gravity: tuple[float, ...] | None = None
    lock: tuple[str, ...] | None = None
    keep: tuple[str, ...] = ()
    seed: int = 0
    uncertainty: Uncertainty | None = None
    gains: SFSMCGains = field(default_factory=SFSMCGains)
    disturbance: dict[str, Any] = field(default_factory=dict)
    reference: dict[str, Any] = field(default_factory=dict)
    initial_state: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)
    simulation: dict[str, Any] = field(default_factory=dict)
    sensing: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    bounds: dict[str, Any] = field(default_factory=dict)
    paper: dict[str, Any] = field(default_factory=dict)
    variants: list[dict[str, Any]] = field(default_factory=list)
    plant: str = ""
    plant_settings: PlantSettings = field(default_factory=PlantSettings)
    controllers: list[dict[str, Any]] = field(default_factory=list)
    analysis: str = ""

    @property
    def base_dir(self) -> Path:
        return self.path.parent if self.path is not None else Path.cwd()

    def load_robot(self):
        """The scenario's robot, with its gravity, locks and uncertainty applied."""
        from ..model.robot import load_robot

        if not self.robot:
            raise ScenarioError(
                f"{self.path or self.name}: names no robot (a plant or analysis scenario is "
                "for `sfsmc compare`)"
            )
        return load_robot(
            self.robot,
            srdf=self.srdf,
            gravity=self.gravity,
            lock=self.lock,
            keep=self.keep,
            uncertainty=self.uncertainty,
        )


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Read a TOML file; a missing or malformed file is one clear error."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: no such {what} file")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: is not UTF-8 text; a {what} file is TOML") from None
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{path}: not valid TOML: {error}") from None


def scenario_folders() -> list[Path]:
    """Folders searched for a scenario given by bare name: ./scenarios, then the bundled ones."""
    package = Path(__file__).resolve().parents[1]  # src/sfsmc, or site-packages/sfsmc
    found = []
    for folder in (
        Path.cwd() / "scenarios",
        package / "data" / "scenarios",
        package.parents[1] / "scenarios",
    ):
        if folder.is_dir() and folder.resolve() not in [f.resolve() for f in found]:
            found.append(folder)
    return found


def find_scenario(name: str) -> Path | None:
    """The scenario file ``name`` refers to (a path, or a bare name like ``paper_table2``)."""
    path = Path(name)
    if path.is_file():
        return path
    if path.suffix == ".toml" or "/" in name:
        return None
    for folder in scenario_folders():
        candidate = folder / f"{name}.toml"
        if candidate.is_file():
            return candidate
    return None


def load_scenario(path: str | Path) -> Scenario:
    """Parse and validate the scenario file at ``path`` (or a bundled scenario's name)."""
    found = find_scenario(str(path))
    if found is None:
        raise MissingFileError(f"{path}: no such scenario file")
    return scenario_from_mapping(read_toml(found, "scenario"), found)


def scenario_from_mapping(spec: dict[str, Any], path: Path | None = None) -> Scenario:
    """Validate a scenario table (as read from TOML)."""
    where = str(path) if path is not None else "scenario"
    for key, value in spec.items():
        if key not in _TOP_LEVEL:
            raise ScenarioError(f"{where}: unknown key '{key}' (accepted: {', '.join(_TOP_LEVEL)})")
        expected = _TOP_LEVEL[key]
        if expected is int and (isinstance(value, bool) or not isinstance(value, int)):
            raise ScenarioError(f"{where}: {key} = {value!r} must be an integer")
        if key == "plant" and not isinstance(value, str | dict):
            raise ScenarioError(
                f'{where}: plant must be a closed-form plant\'s name (plant = "sip") or a '
                "[plant] table (engine, friction, damping, armature, actuator_lag, payload)"
            )
        if expected is not int and key != "plant" and not isinstance(value, expected):
            kind = {str: "a string", list: "a list", dict: "a table"}[expected]
            raise ScenarioError(f"{where}: {key} must be {kind}")
    closed_form = spec.get("plant") if isinstance(spec.get("plant"), str) else ""
    plant_settings = (
        PlantSettings.from_mapping(spec["plant"], f"{where}: plant")
        if isinstance(spec.get("plant"), dict)
        else PlantSettings()
    )
    if not ({"robot", "analysis"} & set(spec) or closed_form):
        raise ScenarioError(f"{where}: the scenario has no 'robot' key")
    base = path.parent if path is not None else Path.cwd()
    robot = spec.get("robot", "")
    if robot and (base / robot).exists():  # a path relative to the scenario file
        robot = str((base / robot).resolve())
    bounds = spec.get("bounds", {})
    unknown = sorted(set(bounds) - set(_BOUNDS_KEYS))
    if unknown:
        raise ScenarioError(
            f"{where}: bounds: unknown key '{unknown[0]}' (accepted: {', '.join(_BOUNDS_KEYS)})"
        )
    if "gravity" in spec and len(spec["gravity"]) != 3:
        raise ScenarioError(f"{where}: gravity = {spec['gravity']} must have 3 entries")
    uncertainty = (
        Uncertainty.from_mapping(spec["uncertainty"], base, source=where)
        if "uncertainty" in spec
        else None
    )
    return Scenario(
        name=spec.get("name", path.stem if path is not None else "scenario"),
        robot=robot,
        path=path,
        description=spec.get("description", ""),
        srdf=base / spec["srdf"] if "srdf" in spec else None,
        gravity=tuple(spec["gravity"]) if "gravity" in spec else None,
        lock=tuple(spec["lock"]) if "lock" in spec else None,
        keep=tuple(spec.get("keep", ())),
        seed=spec.get("seed", 0),
        uncertainty=uncertainty,
        gains=SFSMCGains.from_mapping(spec.get("gains", {}), where=f"{where}: gains"),
        disturbance=spec.get("disturbance", {}),
        reference=spec.get("reference", {}),
        initial_state=spec.get("initial_state", {}),
        controller=spec.get("controller", {}),
        simulation=spec.get("simulation", {}),
        sensing=spec.get("sensing", {}),
        metrics=spec.get("metrics", {}),
        bounds=bounds,
        paper=spec.get("paper", {}),
        variants=_tables(spec.get("variants", []), where, "variants"),
        plant=closed_form,
        plant_settings=plant_settings,
        controllers=_tables(spec.get("controllers", []), where, "controllers"),
        analysis=spec.get("analysis", ""),
    )


def _tables(items: list[Any], where: str, key: str) -> list[dict[str, Any]]:
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ScenarioError(f"{where}: {key}[{i}] must be a table ([[{key}]])")
    return items


def load_gains(path: str | Path) -> SFSMCGains:
    """Gains from a TOML file: Table 1 keys at top level, or inside a ``[gains]`` table."""
    spec = read_toml(path, "gains")
    if set(spec) == {"gains"} and isinstance(spec["gains"], dict):
        spec = spec["gains"]
    return SFSMCGains.from_mapping(spec, where=str(path))
