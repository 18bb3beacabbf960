"""A controller by name, built from a scenario's ``[[controllers]]`` gains table.

Every registered controller (:data:`~sfsmc.control.controllers.CONTROLLERS`) builds itself with
its ``from_spec``, except SFSMC, whose gains need its design (bounds sampled, form and switching
chosen, a0 and a1 estimated): :func:`sfsmc.control.design.sfsmc_from_spec` builds it, so the
law's module never imports its design.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from ..exceptions import ScenarioError
from .controllers import CONTROLLERS, Controller, DesignContext
from .design import sfsmc_from_spec

#: Builders that replace a controller's own ``from_spec``.
_DESIGNED: dict[str, Callable[[Mapping[str, Any], DesignContext], Controller]] = {
    "sfsmc": sfsmc_from_spec,
}


def build_controller(kind: str, spec: Mapping[str, Any], context: DesignContext) -> Controller:
    """The registered controller ``kind`` built from its gains table."""
    if kind not in CONTROLLERS:
        raise ScenarioError(
            f"unknown controller '{kind}' (accepted: {', '.join(sorted(CONTROLLERS))})"
        )
    build = _DESIGNED.get(kind, CONTROLLERS[kind].from_spec)
    return build(spec, context)
