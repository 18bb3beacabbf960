"""The plant's RK4 sample compiled in C++ around Pinocchio's ABA (the closed loop's hot path).

:func:`native_plant` gives a :class:`NativePlant` for a model, or None where the compiled step
cannot run (no compiler, ``SFSMC_NATIVE=0``, a joint kind it does not rebuild); the loop then
runs its Python integrator, which gives the same numbers. :mod:`.build` compiles the step once
per machine and Pinocchio version.
"""

from .build import NativeUnavailable, enabled
from .plant import JOINT_KINDS, NativePlant, native_plant

__all__ = ["JOINT_KINDS", "NativePlant", "NativeUnavailable", "enabled", "native_plant"]
