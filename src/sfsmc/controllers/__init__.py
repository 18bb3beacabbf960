"""Controllers: one module each, all implementing :class:`Controller`.

``CONTROLLERS`` maps a name to its class; importing this package registers the built-in ones.
"""

from .controller import CONTROLLERS, Controller, ReferenceSample, register
from .sfsmc import SFSMC, SFSMCDesign, design

__all__ = [
    "CONTROLLERS",
    "SFSMC",
    "Controller",
    "ReferenceSample",
    "SFSMCDesign",
    "design",
    "register",
]
