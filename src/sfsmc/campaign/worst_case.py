"""The worst run of a campaign written as a scenario for ``sfsmc track`` (worst_case.toml)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ScenarioError
from .chunks import CampaignContext


def write_worst_scenario(
    out: Path, plan, context: CampaignContext, runs, worst: int, plant=None
) -> tuple[str, bool]:
    """``out/worst_case.toml``: the worst run as a scenario for ``sfsmc track``.

    The gains, sigma and m0 are pinned to the designed values and the form to the one chosen;
    on draw 0 (the URDF) track then rebuilds the very same closed loop. On another draw the
    scenario points at ``worst_plant.urdf`` (the scaled true plant) with the nominal model as a
    second URDF: the same law on a plant rebuilt from text, equal to the drawn one to rounding.
    Returns (path, exact): exact is False for such a rebuilt plant.
    """
    from ..cases.scenario import read_toml
    from ..model.uncertainty import scale_link_inertias, scale_mjcf_inertias

    robot = plan.robot
    scenario_path = plan.scenario
    if scenario_path is not None:
        spec = read_toml(scenario_path, "scenario")
        base = scenario_path.parent
        for key in ("variants", "paper"):
            spec.pop(key, None)
        if (base / spec["robot"]).exists():
            spec["robot"] = str((base / spec["robot"]).resolve())
        if "srdf" in spec:
            spec["srdf"] = str((base / spec["srdf"]).resolve())
        reference = spec.get("reference", {})
        if "file" in reference:
            reference["file"] = str((base / reference["file"]).resolve())
        nominal = spec.get("uncertainty", {}).get("nominal_urdf")
        if nominal is not None:
            spec["uncertainty"]["nominal_urdf"] = str((base / nominal).resolve())
    else:
        resolved = plan.resolved
        spec = {
            "robot": plan.rebuild["target"],
            "gravity": robot.gravity.tolist(),
            "lock": list(robot.locked_joints),
            "uncertainty": robot.uncertainty.to_spec(),
            "disturbance": {"kind": "default"},
            "reference": resolved["reference"],
        }
        if robot.source.srdf is not None:
            spec["srdf"] = str(Path(robot.source.srdf).resolve())
    if "q_d0" in runs:  # the run's own quintic (certify samples where references start)
        spec["reference"] = {
            **spec.get("reference", {}),
            "kind": "quintic",
            "start": runs["q_d0"][worst].tolist(),
            "goal": runs["q_d_goal"][worst].tolist(),
            "duration": float(plan.reference.duration),
        }
    factor = float(runs["mass_factor"][worst])
    exact = factor == 1.0
    if not exact:
        # an MJCF robot's drawn plant and nominal model are MJCF files too
        mjcf = robot.source.mjcf
        scale = scale_mjcf_inertias if mjcf else scale_link_inertias
        suffix = ".xml" if mjcf else ".urdf"
        (out / f"worst_plant{suffix}").write_text(scale(robot.urdf_xml, factor))
        if robot.uncertainty.nominal_urdf is not None:
            nominal_urdf = str(Path(robot.uncertainty.nominal_urdf).resolve())
        else:
            nominal_urdf = f"worst_nominal{suffix}"
            text = scale(robot.urdf_xml, robot.uncertainty.mass_scale)
            (out / nominal_urdf).write_text(text)
        spec.update(
            robot=f"worst_plant{suffix}",
            gravity=robot.gravity.tolist(),
            lock=list(robot.locked_joints),
            uncertainty={"nominal_urdf": nominal_urdf},
        )
        if robot.source.srdf is not None:
            spec["srdf"] = str(Path(robot.source.srdf).resolve())
    spec.update(
        name=f"{plan.name}-certify-worst",
        description=(
            f"worst run {worst} of sfsmc certify {plan.name}: settling time to delta "
            f"{runs['settling_time_delta'][worst]:.4g} s (plant draw {int(runs['draw'][worst])}, "
            f"true link masses x {factor:.6g})"
        ),
        seed=plan.seed,
        initial_state={"q": runs["q0"][worst].tolist(), "v": runs["v0"][worst].tolist()},
        controller=_controller_spec(json.loads(context.law)),
        gains=json.loads(context.law)["gains"],
        simulation={
            "dt": context.dt,
            "substeps": context.substeps,
            "duration": context.duration,
            "effort_limits": context.effort_limits,
        },
        metrics={k: v for k, v in asdict(plan.metrics).items() if v is not None},
        sensing=_sensing_spec(plan.sensing, int(runs["runs"][worst])),
        bounds={k: v for k, v in asdict(plan.sampling).items() if v is not None},
    )
    plant = plan.plant_settings if plant is None else plant
    # Coulomb friction's held joints are solved by numpy in a batch, by Eigen in track's
    # compiled step: the same plant to round-off, not to the bit
    exact = exact and not np.any(np.asarray(plant.coulomb_friction) > 0)
    spec.pop("plant", None)
    if not plant.is_default:  # the drawn plant's engine and effects (certify --plant-draws)
        spec["plant"] = plant.to_table()
    path = out / "worst_case.toml"
    path.write_text(toml_text(spec))
    return str(path), exact


def _sensing_spec(sensing, run: int) -> dict[str, Any]:
    """``[sensing]`` as the campaign resolved it, drawing run ``run``'s noise stream (empty:
    the true state)."""
    if sensing.is_identity:
        return {}
    table = {k: v for k, v in asdict(sensing).items() if v is not None}
    return {**table, "stream": sensing.stream + run}


def _controller_spec(law: dict[str, Any]) -> dict[str, Any]:
    """The ``[controller]`` table that designs the same law again."""
    spec = {
        "kind": "sfsmc",
        "form": law["form"],
        "paper_literal": law["paper_literal"],
        "discretization": law["discretization"],
        "sigma": law["sigma"],  # pinned: a drawn plant replays the law that ran on it
    }
    if law["m0"] is not None:
        spec["m0"] = law["m0"]
    if law["discretization"] == "implicit":
        cap = law["velocity_cap"]  # the caps that ran, not re-derived from the run's reference
        spec.update(
            velocity_cap=False if cap is None else cap,
            tde=law["tde"],
            tde_filter=law["tde_filter"],
            step=law["step"],
        )
    return spec


def toml_text(spec: dict[str, Any]) -> str:
    """A TOML document of plain values: top-level keys, then one table per dict value."""
    scalars = [f"{k} = {_toml_value(v)}" for k, v in spec.items() if not isinstance(v, dict)]
    tables = [
        f"\n[{k}]\n" + "\n".join(f"{kk} = {_toml_value(vv)}" for kk, vv in v.items())
        for k, v in spec.items()
        if isinstance(v, dict) and v
    ]
    return "\n".join(scalars) + "\n" + "\n".join(tables) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise ScenarioError(f"cannot write {value!r} to TOML")
