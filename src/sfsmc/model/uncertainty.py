"""The model-uncertainty spec: how the controller's nominal model differs from the true plant.

The paper's Assumption 1 (eq 3) splits M, C and g into nominal and uncertain parts; its
simulation builds the nominal model by replacing the true masses m1 = 0.5, m2 = 1.5 kg with
0.4 and 1.2 kg. sfsmc generalises that to any URDF: the nominal model is the true URDF with
each link's mass and inertia tensor scaled (one factor for all links, or one per link), or a
second URDF with the same joints. Rotor inertias (armature) are taken as known in both.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lxml import etree

from ..exceptions import ScenarioError

#: The paper's ratio of nominal to true mass (0.4/0.5 = 1.2/1.5 = 0.8), the default everywhere.
PAPER_MASS_SCALE = 0.8

_KEYS = ("mass_scale", "nominal_urdf")


@dataclass(frozen=True)
class Uncertainty:
    """How the nominal model is made from the true one.

    Attributes:
        mass_scale: Nominal/true factor on every link's mass and inertia tensor, either one
            number for all links or a mapping link name -> factor (links not named keep 1.0).
        nominal_urdf: A second URDF used as the nominal model instead (same joint names).
    """

    mass_scale: float | Mapping[str, float] = PAPER_MASS_SCALE
    nominal_urdf: Path | None = None
    #: Where the spec came from (``default``, a robot folder's defaults, a scenario file).
    source: str = field(default="default: the paper's ratio 0.8", compare=False)

    def __post_init__(self) -> None:
        scales = (
            self.mass_scale.items()
            if isinstance(self.mass_scale, Mapping)
            else [("*", self.mass_scale)]
        )
        for link, value in scales:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ScenarioError(f"uncertainty.mass_scale[{link}] = {value!r} must be a number")
            if not math.isfinite(value) or value <= 0:
                raise ScenarioError(
                    f"uncertainty.mass_scale[{link}] = {value} must be finite and > 0"
                )

    @classmethod
    def from_mapping(
        cls, spec: Mapping[str, Any], base_dir: Path | None = None, source: str = "scenario"
    ) -> Uncertainty:
        """Build from a TOML table ``{mass_scale = 0.8}`` or ``{nominal_urdf = "x.urdf"}``."""
        unknown = sorted(set(spec) - set(_KEYS))
        if unknown:
            raise ScenarioError(
                f"uncertainty: unknown key '{unknown[0]}' (accepted: {', '.join(_KEYS)})"
            )
        if "mass_scale" in spec and "nominal_urdf" in spec:
            raise ScenarioError("uncertainty: give mass_scale or nominal_urdf, not both")
        nominal = spec.get("nominal_urdf")
        if nominal is not None:
            path = Path(nominal)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            return cls(mass_scale=1.0, nominal_urdf=path, source=source)
        scale = spec.get("mass_scale", PAPER_MASS_SCALE)
        if isinstance(scale, Mapping):
            scale = dict(scale)
        return cls(mass_scale=scale, source=source)

    def describe(self) -> str:
        """One line for the user, saying where the spec came from."""
        if self.nominal_urdf is not None:
            what = f"nominal model from {self.nominal_urdf}"
        elif isinstance(self.mass_scale, Mapping):
            parts = ", ".join(f"{k} x{v:g}" for k, v in self.mass_scale.items())
            what = f"nominal link masses and inertias scaled: {parts}"
        else:
            what = f"nominal link masses and inertias = {self.mass_scale:g} x true"
        return f"{what} ({self.source})"

    def to_spec(self) -> dict[str, Any]:
        """The scenario table ``[uncertainty]`` that builds this spec again (paths absolute)."""
        if self.nominal_urdf is not None:
            return {"nominal_urdf": str(Path(self.nominal_urdf).resolve())}
        scale = self.mass_scale
        return {"mass_scale": dict(scale) if isinstance(scale, Mapping) else scale}

    def to_dict(self) -> dict[str, Any]:
        if self.nominal_urdf is not None:
            return {"nominal_urdf": str(self.nominal_urdf), "source": self.source}
        scale = self.mass_scale
        return {
            "mass_scale": dict(scale) if isinstance(scale, Mapping) else scale,
            "source": self.source,
        }


def scale_link_inertias(urdf_xml: str, mass_scale: float | Mapping[str, float]) -> str:
    """Return the URDF text with link masses and inertia tensors multiplied by ``mass_scale``.

    Scaling mass and tensor together keeps each link's centre of mass and radius of gyration,
    as the paper does for its point masses. Scaling is done on the URDF (not on Pinocchio's
    joint inertias) so that links merged by fixed joints are scaled one by one.

    Raises:
        ScenarioError: A per-link factor names a link the URDF does not have.
    """
    parser = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True)
    root = etree.fromstring(urdf_xml.encode("utf-8"), parser)
    links = {link.get("name"): link for link in root.iter("link")}
    if isinstance(mass_scale, Mapping):
        missing = sorted(set(mass_scale) - set(links))
        if missing:
            raise ScenarioError(
                f"uncertainty.mass_scale names link '{missing[0]}', which the URDF does not "
                f"have (links: {', '.join(sorted(links))})"
            )
        factors = {name: float(mass_scale.get(name, 1.0)) for name in links}
    else:
        factors = dict.fromkeys(links, float(mass_scale))
    for name, link in links.items():
        inertial = link.find("inertial")
        if inertial is None or factors[name] == 1.0:
            continue
        mass = inertial.find("mass")
        if mass is not None:
            mass.set("value", repr(float(mass.get("value")) * factors[name]))
        inertia = inertial.find("inertia")
        if inertia is not None:
            for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                if inertia.get(key) is not None:
                    inertia.set(key, repr(float(inertia.get(key)) * factors[name]))
    return etree.tostring(root, encoding="unicode")


def scale_mjcf_inertias(mjcf_xml: str, factor: float) -> str:
    """Return the MJCF text with every body's ``<inertial>`` mass and inertia times ``factor``
    (one factor for all bodies, as :func:`scale_link_inertias` on a URDF)."""
    parser = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True)
    root = etree.fromstring(mjcf_xml.encode("utf-8"), parser)
    for inertial in root.iter("inertial"):
        for key in ("mass", "diaginertia", "fullinertia"):
            raw = inertial.get(key)
            if raw is not None:
                inertial.set(key, " ".join(repr(float(x) * factor) for x in raw.split()))
    return etree.tostring(root, encoding="unicode")
