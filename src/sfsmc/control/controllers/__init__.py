"""Controllers: one module each, all implementing :class:`Controller`.

``CONTROLLERS`` maps a name to its class; importing this package registers the built-in ones:
``sfsmc`` (eqs 36-44, both forms), ``ftsmc`` (eqs 75-78), ``itsmc`` (eqs 79-84),
``computed_torque`` (classical baseline), and for single-input plants with a known gain
``sfsmc_siso`` (eqs 94-95), ``ffsmc`` (eqs 96-98), ``nfsmc`` (eqs 99-102).
"""

from .computed_torque import ComputedTorque
from .controller import (
    CONTROLLERS,
    Controller,
    DesignContext,
    ReferenceSample,
    check_gains,
    register,
)
from .ffsmc import FFSMC
from .ftsmc import FTSMC
from .itsmc import ITSMC
from .nfsmc import NFSMC
from .sfsmc import SFSMC
from .sfsmc_siso import SFSMCSiso

__all__ = [
    "CONTROLLERS",
    "FFSMC",
    "FTSMC",
    "ITSMC",
    "NFSMC",
    "SFSMC",
    "ComputedTorque",
    "Controller",
    "DesignContext",
    "ReferenceSample",
    "SFSMCSiso",
    "check_gains",
    "register",
]
