"""Plain-JSON conversion of sfsmc's results (numpy values, paths, non-finite floats)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

#: What null stands for in sfsmc's JSON (JSON has no infinity).
NULL_MEANING = (
    "null is a time never reached (a settling time of a run that never settles: infinite) or a "
    "value that does not exist (NaN)"
)


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays and scalars, tuples and paths made plain JSON.

    JSON has no inf or NaN: both become null (:data:`NULL_MEANING`, which every summary.json
    carries as ``"null"``).
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
