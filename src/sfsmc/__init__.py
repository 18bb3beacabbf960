"""sfsmc: fixed-time sliding mode control of robot manipulators, built on Pinocchio.

Implements Zhang, Wang, Hou and Li, *Fixed-Time Sliding Mode Control for Uncertain Robot
Manipulators* (SFSMC) on any fixed-base robot described by a URDF. Equation numbers in the
docstrings are the paper's; ``docs/paper_readings.md`` says where the toolkit reads the text
differently, and each such place says why ("readings item N").

The flow, one value handed on at each arrow::

    scenario / robot name ──▶ Plan ──▶ Design ──▶ Law ──▶ Loop ──▶ Result ──▶ outputs
    (sfsmc.plan)            (sfsmc.design) (controllers) (sfsmc.loop, sfsmc.batch)

The names below are imported on first use, so ``import sfsmc`` (and ``sfsmc --help``) costs
no Pinocchio, SciPy or matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.2.0"

#: Public name -> the module that defines it.
_EXPORTS = {
    "BoundReport": "bound_report",
    "CertifyReport": "campaign",
    "CompareRun": "comparison",
    "Design": "design",
    "InertiaBounds": "bounds",
    "Metrics": "metrics",
    "Plan": "plan",
    "Robot": "robot",
    "SFSMCGains": "gains",
    "Scenario": "scenario",
    "SettlingBounds": "fixed_time",
    "SfsmcError": "exceptions",
    "SimulationResult": "results",
    "TrackRun": "tracking",
    "Uncertainty": "uncertainty",
    "UncertaintyBounds": "bounds",
    "bound": "bound_report",
    "build_plan": "plan",
    "certify": "campaign",
    "compare": "comparison",
    "compute_metrics": "metrics",
    "estimate_inertia_bounds": "bounds",
    "estimate_uncertainty_bounds": "bounds",
    "load_robot": "robot",
    "load_scenario": "scenario",
    "resolve_robot": "robot_sources",
    "settling_bounds": "fixed_time",
    "simulate": "loop",
    "simulate_batch": "batch",
    "track": "tracking",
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
