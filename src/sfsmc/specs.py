"""Validation of scenario tables: one-line messages that name the key, the value and the rule.

Shared by the spec builders of :mod:`sfsmc.simulation.references` and
:mod:`sfsmc.simulation.disturbances`, so that their messages read the same (``reference.duration =
-1 must be > 0``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from .exceptions import ScenarioError


class FieldError(ScenarioError):
    """A bad constructor argument; the spec builders re-raise it under the spec's own key.

    ``str()`` reads ``Owner.key<rest>``, e.g. ``Quintic.duration = -1 must be > 0``.
    """

    def __init__(self, owner: str, key: str, rest: str) -> None:
        super().__init__(f"{owner}.{key}{rest}")
        self.key = key
        self.rest = rest


def fmt(value: Any) -> str:
    """Short text of a value for an error message (arrays as lists, 6 significant digits)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return repr(value)


def float_array(owner: str, key: str, value: Any, ndim: int) -> np.ndarray:
    """``value`` as a read-only float array with ``ndim`` dimensions (scalars promoted)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise FieldError(owner, key, f" = {fmt(value)} must be numbers") from None
    if arr.ndim > ndim:
        raise FieldError(owner, key, f" = {fmt(value)} must have at most {ndim} dimension(s)")
    while arr.ndim < ndim:
        arr = arr[np.newaxis]
    if not np.all(np.isfinite(arr)):
        raise FieldError(owner, key, f" = {fmt(arr)} must be finite")
    arr.setflags(write=False)  # frozen dataclasses should hold immutable data
    return arr


def finite_float(owner: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise FieldError(owner, key, f" = {fmt(value)} must be a number")
    if not math.isfinite(value):
        raise FieldError(owner, key, f" = {fmt(float(value))} must be finite")
    return float(value)


def check_kind(spec: Mapping[str, Any], where: str, kinds: Sequence[str]) -> str:
    if not isinstance(spec, Mapping):
        raise ScenarioError(f"{where} = {fmt(spec)} must be a table with a 'kind' key")
    if "kind" not in spec:
        raise ScenarioError(f"{where}.kind is missing; accepted kinds: {', '.join(kinds)}")
    kind = spec["kind"]
    if kind not in kinds:
        raise ScenarioError(
            f"{where}.kind = {fmt(kind)} is not known; accepted kinds: {', '.join(kinds)}"
        )
    return kind


def check_keys(
    spec: Mapping[str, Any], where: str, required: Sequence[str], optional: Sequence[str] = ()
) -> None:
    """Refuse unknown and missing keys (``kind`` is always accepted)."""
    accepted = ["kind", *required, *optional]
    for key in spec:
        if key not in accepted:
            raise ScenarioError(
                f"{where}.{key} is not a key of kind = {fmt(spec['kind'])}; "
                f"accepted keys: {', '.join(accepted)}"
            )
    for key in required:
        if key not in spec:
            raise ScenarioError(f"{where}.{key} is missing (required for kind = {spec['kind']!r})")


def as_scalar(value: Any, label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{label} = {fmt(value)} must be a number")
    if not math.isfinite(value):
        raise ScenarioError(f"{label} = {fmt(float(value))} must be finite")
    return float(value)


def as_vector(value: Any, label: str, n: int) -> np.ndarray:
    """A per-joint value: a scalar broadcast to n joints or a list of exactly n numbers."""
    values = [value] * n if isinstance(value, int | float) else value
    if not isinstance(values, list | tuple) or any(
        isinstance(v, bool) or not isinstance(v, int | float) for v in values
    ):
        raise ScenarioError(f"{label} = {fmt(value)} must be a number or a list of numbers")
    if len(values) != n:
        raise ScenarioError(f"{label} has {len(values)} values, expected n = {n} (one per joint)")
    arr = np.array(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{label} = {fmt(value)} must be finite")
    return arr


def spec_scalar(spec: Mapping[str, Any], key: str, where: str, default: Any = None) -> Any:
    return as_scalar(spec[key], f"{where}.{key}") if key in spec else default


def spec_vector(
    spec: Mapping[str, Any], key: str, where: str, n: int, default: Any = None
) -> np.ndarray:
    return as_vector(spec.get(key, default), f"{where}.{key}", n)


@contextmanager
def under(where: str, rename: Mapping[str, str] | None = None) -> Iterator[None]:
    """Re-raise a constructor's :class:`FieldError` under the spec table's name.

    ``rename`` maps constructor argument names to spec keys where they differ.
    """
    try:
        yield
    except FieldError as err:
        key = (rename or {}).get(err.key, err.key)
        raise ScenarioError(f"{where}.{key}{err.rest}") from None
