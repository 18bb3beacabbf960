"""``[plant]``: the simulated plant, and the effects it has that the law's nominal model does not.

Every run integrates a true plant; by default it is the URDF's rigid bodies on Pinocchio's ABA
(:mod:`sfsmc.simulation.plant_step`). ``[plant]`` (or ``--plant KEY=VALUE,...`` on ``track``,
``certify`` and ``compare``) changes that plant only: the design's bounds (sigma, a0, a1 of eqs
27-29) and the law's nominal model never see these effects, so they are matched uncertainty the
law must reject. :class:`PlantSettings` is the frozen, validated table; the plants that apply it
live in :mod:`sfsmc.simulation.effects` (Pinocchio) and :mod:`sfsmc.simulation.mujoco_plant`.

Keys (each per-joint value is one number for every joint, or a list of one per joint):

- ``engine``: ``pinocchio`` (default) or ``mujoco`` (the same URDF through MuJoCo's own parser,
  its own dynamics and RK4; ``pip install "sfsmc[mujoco]"``);
- ``coulomb_friction``: F_c [N m, or N on a prismatic joint], set-valued at rest;
- ``viscous_friction``: F_v [N m s/rad or N s/m];
- ``damping``: b [N m s/rad or N s/m], a joint damper (the URDF's ``<dynamics damping>``, MuJoCo's
  joint damping); the plant's joint torque is tau + d - F_v v - b v - F_c sign(v);
- ``armature``: added to the URDF's rotor inertia (``model.armature``) [kg m^2 or kg];
- ``actuator_lag``: a first-order actuator, T tau_a' = tau - tau_a, T [s] (one value or one
  a joint); the actuator starts at the first command;
- ``payload``: a point mass [kg] at ``payload_offset`` [m] in the frame of ``payload_link``
  (default: the child link of the last moving joint).

This module is the bottom layer (no Pinocchio): the design (control) and the plants
(simulation) both read it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .exceptions import ScenarioError

if TYPE_CHECKING:
    import numpy as np

#: Engines a plant can run on.
ENGINES = ("pinocchio", "mujoco")

#: Effects that are per joint (a number, or one a joint).
PER_JOINT = ("coulomb_friction", "viscous_friction", "damping", "armature", "actuator_lag")

#: The effects a draw of ``certify --plant-draws`` scales (every one but the engine).
SCALED = (*PER_JOINT, "payload")

#: Units of each key, for messages and the docs.
UNITS = {
    "coulomb_friction": "N m",
    "viscous_friction": "N m s/rad",
    "damping": "N m s/rad",
    "armature": "kg m^2",
    "actuator_lag": "s",
    "payload": "kg",
    "payload_offset": "m",
}

#: certify: plant draws 1..K-1 scale each declared effect by a factor drawn in this range.
DEFAULT_PLANT_RANGE = (0.0, 1.0)


@dataclass(frozen=True)
class PlantSettings:
    """``[plant]``: the engine and the effects the nominal model leaves out (module docstring).

    Per-joint fields hold a number (every joint) or a tuple (one a joint; its length is checked
    against the robot by :meth:`per_joint`).
    """

    engine: str = "pinocchio"
    coulomb_friction: float | tuple[float, ...] = 0.0
    viscous_friction: float | tuple[float, ...] = 0.0
    damping: float | tuple[float, ...] = 0.0
    armature: float | tuple[float, ...] = 0.0
    actuator_lag: float | tuple[float, ...] = 0.0
    payload: float = 0.0
    payload_offset: tuple[float, ...] = (0.0, 0.0, 0.0)
    payload_link: str | None = None

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ScenarioError(
                f"plant.engine = {self.engine!r} is not one of {', '.join(ENGINES)}"
            )
        for key in (*PER_JOINT, "payload"):
            value = getattr(self, key)
            values = value if isinstance(value, tuple) else (value,)
            for x in values:
                if isinstance(x, bool) or not isinstance(x, int | float):
                    raise ScenarioError(f"plant.{key} = {value!r} must be a number or numbers")
                if not (math.isfinite(x) and x >= 0):
                    raise ScenarioError(
                        f"plant.{key} = {_text(value)} must be finite and >= 0 [{UNITS[key]}]"
                    )
            if isinstance(value, tuple) and not value:
                raise ScenarioError(f"plant.{key} = [] must hold one value a joint")
        offset = self.payload_offset
        if len(offset) != 3 or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in offset
        ):
            raise ScenarioError(
                f"plant.payload_offset = {_text(offset)} must be three finite numbers [m]"
            )
        if self.payload_link is not None and not self.payload_link:
            raise ScenarioError("plant.payload_link = '' must name a link")
        if (self.payload_link is not None or any(offset)) and self.payload == 0:
            raise ScenarioError(
                "plant.payload_offset and plant.payload_link place a payload: give payload [kg]"
            )

    # -- reading -------------------------------------------------------------------------------
    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], where: str = "plant") -> PlantSettings:
        """From a ``[plant]`` table (or the ``--plant`` pairs); unknown keys refused, listed."""
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{where} must be a table")
        accepted = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(table) - set(accepted))
        if unknown:
            raise ScenarioError(
                f"{where}: unknown key '{unknown[0]}' (accepted: {', '.join(accepted)})"
            )
        values: dict[str, Any] = {}
        for key, value in table.items():
            if value is None and key == "payload_link":  # as to_dict() writes the default
                continue
            if key in ("engine", "payload_link"):
                if not isinstance(value, str):
                    raise ScenarioError(f"{where}.{key} = {value!r} must be a string")
                values[key] = value
            elif key == "payload_offset" or (key in PER_JOINT and isinstance(value, list)):
                if not isinstance(value, list | tuple) or not all(
                    isinstance(x, int | float) and not isinstance(x, bool) for x in value
                ):
                    raise ScenarioError(f"{where}.{key} = {value!r} must be a list of numbers")
                values[key] = tuple(float(x) for x in value)
            else:
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ScenarioError(f"{where}.{key} = {value!r} must be a number")
                values[key] = float(value)
        try:
            return cls(**values)
        except ScenarioError as error:
            raise ScenarioError(str(error).replace("plant.", f"{where}.", 1)) from None

    @classmethod
    def from_option(cls, text: str, base: PlantSettings | None = None) -> PlantSettings:
        """``--plant KEY=VALUE,...`` over ``base`` (a scenario's ``[plant]``). A per-joint list
        is written in brackets: ``coulomb_friction=[1,2,0.5]``."""
        import tomllib

        table: dict[str, Any] = {} if base is None else base.to_table()
        for pair in split_pairs(text):
            key, sep, value = pair.partition("=")
            if not sep or not key.strip() or not value.strip():
                raise ScenarioError(f"--plant: '{pair}' is not KEY=VALUE")
            try:
                table[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
            except tomllib.TOMLDecodeError:
                table[key.strip()] = value.strip()
        return cls.from_mapping(table, "--plant")

    # -- what it holds -------------------------------------------------------------------------
    @property
    def is_nominal(self) -> bool:
        """No effect beyond the URDF's rigid bodies (the engine may still be MuJoCo)."""
        return not self.declared()

    @property
    def is_default(self) -> bool:
        """The plant every run had before ``[plant]``: Pinocchio, no effect."""
        return self.engine == "pinocchio" and self.is_nominal

    def declared(self) -> tuple[str, ...]:
        """The effects set above zero, in key order."""
        return tuple(k for k in SCALED if any(x > 0 for x in _values(getattr(self, k))))

    def per_joint(self, key: str, joint_names: Sequence[str]) -> np.ndarray:
        """``key`` as one value a joint [its unit], the length checked against the robot."""
        import numpy as np  # here, not at import: the CLI's help and robots load no numpy

        value = getattr(self, key)
        n = len(joint_names)
        if isinstance(value, tuple):
            if len(value) != n:
                raise ScenarioError(
                    f"plant.{key} has {len(value)} values; the robot has {n} joints "
                    f"({', '.join(joint_names)})"
                )
            return np.array(value, dtype=float)
        return np.full(n, float(value))

    def check_joints(self, joint_names: Sequence[str]) -> None:
        """Every per-joint value has one entry a joint (before any work)."""
        for key in PER_JOINT:
            self.per_joint(key, joint_names)

    def scaled(self, factors: Mapping[str, float]) -> PlantSettings:
        """The effects multiplied by ``factors`` (key -> factor; certify's plant draws)."""
        changes: dict[str, Any] = {}
        for key, factor in factors.items():
            value = getattr(self, key)
            changes[key] = (
                tuple(float(x) * factor for x in value)
                if isinstance(value, tuple)
                else float(value) * factor
            )
        if changes.get("payload", self.payload) == 0 and self.payload > 0:
            changes["payload_offset"], changes["payload_link"] = (0.0, 0.0, 0.0), None
        return dataclasses.replace(self, **changes)

    def to_table(self) -> dict[str, Any]:
        """The ``[plant]`` table that builds these settings again (keys left at their default
        out)."""
        default = PlantSettings()
        table = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value != getattr(default, f.name):
                table[f.name] = list(value) if isinstance(value, tuple) else value
        return table

    def to_dict(self) -> dict[str, Any]:
        return {
            f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
            for f in dataclasses.fields(self)
        }

    def describe(self) -> str:
        """One line: the engine and each declared effect with its unit."""
        parts = [self.engine]
        for key in self.declared():
            parts.append(f"{key} {_text(getattr(self, key))} {UNITS[key]}")
        if self.payload > 0:
            where = self.payload_link or "the last link"
            parts[-1] += f" at {_text(self.payload_offset)} m in {where}"
        return ", ".join(parts) if len(parts) > 1 else f"{self.engine}, no effect beyond the URDF"


def _values(value: float | tuple[float, ...]) -> tuple[float, ...]:
    return value if isinstance(value, tuple) else (value,)


def split_pairs(text: str) -> list[str]:
    """``KEY=VALUE`` pairs split at commas outside brackets."""
    pairs, depth, current = [], 0, ""
    for char in text:
        depth += char == "["
        depth -= char == "]"
        if char == "," and depth == 0:
            pairs.append(current.strip())
            current = ""
        else:
            current += char
    pairs.append(current.strip())
    return [p for p in pairs if p]


def _text(value: Any) -> str:
    if isinstance(value, tuple | list):
        return "[" + ", ".join(f"{float(x):g}" for x in value) + "]"
    return f"{value:g}" if isinstance(value, float) else repr(value)
