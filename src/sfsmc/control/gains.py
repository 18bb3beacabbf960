"""SFSMC gains (the paper's Table 1 fields), validated on construction.

A gain that breaks one of the paper's rules is refused with a :class:`GainError` naming the
field, its value and the rule. Diagonal gains (C1, C2, K1, K2) are one number for every joint or
one per joint; :meth:`SFSMCGains.vector` expands them to length n.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import GainError, ScenarioError

Diagonal = float | tuple[float, ...]

SWITCHING_KINDS = ("unit", "tanh", "auto")


@dataclass(frozen=True)
class SFSMCGains:
    """Gains of the singularity-free fixed-time SMC (eqs 30, 36, 40-44; Table 1 defaults).

    Attributes:
        delta: Radius of the ball |e_i| <= delta where f switches branch (eq 30), 0 < delta < 1/e.
        alpha: Power of f outside the ball; the paper fixes alpha = 1 - delta.
        r: Power of f inside the ball; alpha + 1 unless set, 1 < r < 2 (Remark 2).
        beta: Power of the surface's Sig^beta term (eq 36), beta > 1.
        c1, c2: Diagonal surface gains C1, C2 (eq 36), positive.
        k1, k2: Diagonal reaching-law gains K1, K2 (eq 41) [N m; rad/s^2 in the implicit
            inertia-shaped law], positive. None (``"auto"`` in TOML): Table 1's 5.0; for the
            explicit law capped per joint by :func:`sfsmc.control.design.design` where a light joint
            sampled at dt could not follow it (``auto_reaching_gains``).
        nu1, nu2: Reaching-law powers (eq 41), nu1 > 1 and 0 < nu2 < 1.
        a0, a1: Bound of the lumped uncertainty (eq 29) [N m], [N m s^2]; None (``"estimate"``
            in TOML): estimated from the models by
            :func:`sfsmc.model.bounds.estimate_uncertainty_bounds` (readings item 9).
        switching: ``unit`` for b(S) = S/||S|| (eq 43; element-wise set-valued sign in the
            implicit law), ``tanh`` for psi(rho_w, S) (eq 66-67), ``auto``: chosen by
            :func:`sfsmc.control.design.design` (unit for the implicit inertia-shaped law, tanh
            else).
        rho_w: Slope of psi (eq 67), one number or one per joint; the paper does not give it
            for the manipulator, our default 100 is FFSMC's rho (Table 3, readings item 12).
            None (``"auto"`` in TOML): 100 for the implicit law; for the explicit one chosen per
            joint by :func:`sfsmc.control.design.design` so that the sampled loop stays stable (see
            ``auto_switching_slope``).
    """

    delta: float = 0.3
    alpha: float | None = None
    r: float | None = None
    beta: float = 1.9
    c1: Diagonal = 3.0
    c2: Diagonal = 3.0
    k1: Diagonal | None = 5.0
    k2: Diagonal | None = 5.0
    nu1: float = 2.5
    nu2: float = 0.5
    a0: float | None = 12.0
    a1: float | None = 2.2
    switching: str = "tanh"
    rho_w: Diagonal | None = 100.0

    def __post_init__(self) -> None:
        for name in ("delta", "beta", "nu1", "nu2"):
            _check_number(name, getattr(self, name))
        delta = self.delta
        if not 0 < delta < math.exp(-1):
            raise GainError(f"delta = {delta} breaks 0 < delta < 1/e (eq 30)")
        alpha = 1.0 - delta if self.alpha is None else _check_number("alpha", self.alpha)
        if not math.isclose(alpha, 1.0 - delta, rel_tol=0, abs_tol=1e-12):
            raise GainError(f"alpha = {alpha} breaks alpha = 1 - delta = {1 - delta:g} (eq 30)")
        object.__setattr__(self, "alpha", alpha)
        r = alpha + 1.0 if self.r is None else _check_number("r", self.r)
        if not 1 < r < 2:
            raise GainError(f"r = {r} breaks 1 < r < 2 (eq 30, Remark 2)")
        object.__setattr__(self, "r", r)
        if not self.beta > 1:
            raise GainError(f"beta = {self.beta} breaks beta > 1 (eq 36)")
        if not self.nu1 > 1:
            raise GainError(f"nu1 = {self.nu1} breaks nu1 > 1 (eq 41)")
        if not 0 < self.nu2 < 1:
            raise GainError(f"nu2 = {self.nu2} breaks 0 < nu2 < 1 (eq 41)")
        for name in ("c1", "c2", "k1", "k2"):
            if getattr(self, name) is not None or name in ("c1", "c2"):
                object.__setattr__(self, name, _check_diagonal(name, getattr(self, name)))
        for name in ("a0", "a1"):
            value = getattr(self, name)
            if value is not None and _check_number(name, value) < 0:
                raise GainError(f"{name} = {value} breaks {name} >= 0 (eq 29)")
        if self.switching not in SWITCHING_KINDS:
            raise GainError(
                f"switching = {self.switching!r} is not one of {', '.join(SWITCHING_KINDS)}"
            )
        if self.rho_w is not None:
            object.__setattr__(self, "rho_w", _check_diagonal("rho_w", self.rho_w))

    def vector(self, name: str, n: int) -> np.ndarray:
        """Diagonal gain ``name`` (c1, c2, k1, k2) as a length-``n`` vector."""
        value = getattr(self, name)
        if value is None:
            raise GainError(f"{name} is 'auto': it is set when the controller is designed")
        if isinstance(value, tuple):
            if len(value) != n:
                raise GainError(f"{name} has {len(value)} entries but the robot has {n} joints")
            return np.array(value)
        return np.full(n, float(value))

    def smallest(self, name: str) -> float:
        """Smallest entry of a diagonal gain: lambda_min of eqs 47-48."""
        value = getattr(self, name)
        if value is None:
            raise GainError(f"{name} is 'auto': it is set when the controller is designed")
        return float(min(value)) if isinstance(value, tuple) else float(value)

    def check_joints(self, n: int) -> None:
        """Refuse per-joint gains whose length is not ``n``."""
        for name in ("c1", "c2", "k1", "k2", "rho_w"):
            if getattr(self, name) is not None:
                self.vector(name, n)

    def to_dict(self) -> dict[str, Any]:
        return {
            k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()
        }

    @classmethod
    def from_mapping(cls, spec: Mapping[str, Any], where: str = "gains") -> SFSMCGains:
        """Build from a TOML table; an unknown key is refused with the accepted ones listed."""
        accepted = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(spec) - set(accepted))
        if unknown:
            raise ScenarioError(
                f"{where}: unknown key '{unknown[0]}' (accepted: {', '.join(accepted)})"
            )
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in spec.items()}
        for key in ("a0", "a1"):  # TOML has no null: "estimate" asks for eq 29's estimate
            if values.get(key) == "estimate":
                values[key] = None
        for key in ("rho_w", "k1", "k2"):  # "auto": chosen for the sampling period by design()
            if values.get(key) == "auto":
                values[key] = None
        return cls(**values)


def _check_number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise GainError(f"{name} = {value!r} must be a number")
    if not math.isfinite(value):
        raise GainError(f"{name} = {value} must be finite")
    return float(value)


def _check_diagonal(name: str, value: Any) -> Diagonal:
    if isinstance(value, Sequence) and not isinstance(value, str):
        entries = tuple(_check_number(f"{name}[{i}]", v) for i, v in enumerate(value))
        if not entries:
            raise GainError(f"{name} is empty")
        if min(entries) <= 0:
            raise GainError(f"{name} = {list(entries)} breaks {name} > 0 (positive)")
        return entries
    number = _check_number(name, value)
    if number <= 0:
        raise GainError(f"{name} = {number} breaks {name} > 0 (positive)")
    return number
