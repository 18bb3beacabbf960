"""sfsmc: fixed-time sliding mode control of robot manipulators, built on Pinocchio.

Implements Zhang, Wang, Hou and Li, *Fixed-Time Sliding Mode Control for Uncertain Robot
Manipulators* (SFSMC) on any fixed-base robot described by a URDF. Equation numbers in the
docstrings are the paper's; ``shared/paper/NOTES.md`` lists where the toolkit reads the text
differently, and each such place says why.
"""

from .bound_report import BoundReport, bound
from .bounds import (
    InertiaBounds,
    UncertaintyBounds,
    estimate_inertia_bounds,
    estimate_uncertainty_bounds,
)
from .exceptions import SfsmcError
from .fixed_time import SettlingBounds, settling_bounds
from .gains import SFSMCGains
from .metrics import Metrics, compute_metrics
from .robot import Robot, load_robot
from .robot_sources import resolve_robot
from .scenario import Scenario, load_scenario
from .simulate import SimulationResult, simulate
from .uncertainty import Uncertainty

__version__ = "0.1.0"

__all__ = [
    "BoundReport",
    "InertiaBounds",
    "Metrics",
    "Robot",
    "SFSMCGains",
    "Scenario",
    "SettlingBounds",
    "SfsmcError",
    "SimulationResult",
    "Uncertainty",
    "UncertaintyBounds",
    "bound",
    "compute_metrics",
    "estimate_inertia_bounds",
    "estimate_uncertainty_bounds",
    "load_robot",
    "load_scenario",
    "resolve_robot",
    "settling_bounds",
    "simulate",
]
