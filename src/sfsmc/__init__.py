"""sfsmc: fixed-time sliding mode control of robot manipulators, built on Pinocchio.

Implements Zhang, Wang, Hou and Li, *Fixed-Time Sliding Mode Control for Uncertain Robot
Manipulators* (SFSMC) on any fixed-base robot described by a URDF. Equation numbers in the
docstrings are the paper's; ``docs/paper_readings.md`` says where the toolkit reads the text
differently, and each such place says why ("readings item N").

The flow, one value handed on at each arrow::

    scenario / robot name ──▶ Plan ──▶ Design ──▶ Law ──▶ Loop ──▶ Result ──▶ outputs
                 sfsmc.cases       sfsmc.control      sfsmc.simulation     sfsmc.cases

The subpackages are layers; a module imports only from its own layer or those below it
(``tests/test_layers.py`` reads every import and says which line breaks the rule)::

    cli ─▶ campaign, viz ─▶ cases ─▶ simulation ─▶ control ─▶ model ─▶ exceptions, settings, specs

The names below are imported on first use, so ``import sfsmc`` (and ``sfsmc --help``) costs
no Pinocchio, SciPy or matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

from .version import __version__ as __version__

#: Public name -> the module that defines it.
_EXPORTS = {
    "BoundReport": "cases.bound",
    "CertifyReport": "campaign",
    "CompareRun": "cases.compare",
    "Design": "control.design",
    "InertiaBounds": "model.bounds",
    "Metrics": "cases.metrics",
    "Plan": "cases.plan",
    "PlantSettings": "plant_settings",
    "Robot": "model.robot",
    "SFSMCGains": "control.gains",
    "Scenario": "cases.scenario",
    "SettlingBounds": "control.fixed_time",
    "SfsmcError": "exceptions",
    "SimulationResult": "simulation.results",
    "TrackRun": "cases.track",
    "Uncertainty": "model.uncertainty",
    "UncertaintyBounds": "model.bounds",
    "bound": "cases.bound",
    "build_plan": "cases.plan",
    "certify": "campaign",
    "compare": "cases.compare",
    "compare_plants": "cases.compare",
    "compute_metrics": "cases.metrics",
    "design_case": "cases.case",
    "estimate_inertia_bounds": "model.bounds",
    "estimate_uncertainty_bounds": "model.bounds",
    "load_robot": "model.robot",
    "load_scenario": "cases.scenario",
    "resolve_robot": "model.sources",
    "settling_bounds": "control.fixed_time",
    "simulate": "simulation.loop",
    "simulate_batch": "simulation.batch",
    "track": "cases.track",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sfsmc' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # next time, no lookup
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
