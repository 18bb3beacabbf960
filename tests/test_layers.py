"""The package's layers: every import in src/sfsmc goes down a layer or stays in its own, and
no modules import each other in a circle. The imports are read with ast (nothing is imported),
function-local and ``TYPE_CHECKING`` imports included: each failure names the file and line.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "sfsmc"

#: Bottom first. A module may import from its own layer and the layers below.
LAYERS = (
    ("exceptions", "plant_settings", "settings", "specs", "version"),
    ("model",),
    ("control",),
    ("simulation",),
    ("cases",),
    ("campaign", "viz"),
    ("cli",),
)
RANK = {part: rank for rank, parts in enumerate(LAYERS) for part in parts}
#: Subpackages that share a layer but never import each other.
INDEPENDENT = {"campaign", "viz"}


@dataclass(frozen=True)
class Import:
    source: str  # importing module, dotted
    target: str  # imported module, dotted
    path: Path
    line: int

    def where(self) -> str:
        return f"{self.path.relative_to(SRC.parent)}:{self.line}"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(dotted: str) -> bool:
    file = SRC.joinpath(*dotted.split("."))
    return file.with_suffix(".py").exists() or (file / "__init__.py").exists()


def imports_of(path: Path) -> list[Import]:
    source = module_name(path)
    package = source if path.name == "__init__.py" else source.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            # `from pkg import submodule` imports the submodule
            targets = [
                f"{module}.{alias.name}" if is_module(f"{module}.{alias.name}") else module
                for alias in node.names
            ]
        else:
            continue
        for target in dict.fromkeys(targets):
            if target == "sfsmc" or target.startswith("sfsmc."):
                found.append(Import(source, target, path, node.lineno))
    return found


def layer_of(module: str) -> str | None:
    """The layer name of a module (its first part below sfsmc); None for the package itself."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


ALL_IMPORTS = [i for path in sorted(PACKAGE.rglob("*.py")) for i in imports_of(path)]


def test_every_module_is_in_a_layer():
    unplaced = sorted(
        {module_name(p) for p in PACKAGE.rglob("*.py")}
        - {"sfsmc"}
        - {m for m in (module_name(p) for p in PACKAGE.rglob("*.py")) if layer_of(m) in RANK}
    )
    assert not unplaced, f"modules in no layer of LAYERS: {unplaced}"


def test_imports_only_go_down():
    wrong = []
    for i in ALL_IMPORTS:
        if i.source == "sfsmc":
            continue  # the package's face re-exports every layer (lazily)
        source, target = layer_of(i.source), layer_of(i.target)
        if target is None:
            wrong.append(f"{i.where()}: {i.source} imports the package sfsmc itself")
        elif RANK[target] > RANK[source]:
            wrong.append(f"{i.where()}: {i.source} imports {i.target}, a layer above it")
        elif target != source and {source, target} <= INDEPENDENT:
            wrong.append(f"{i.where()}: {i.source} imports {i.target}, a peer of its layer")
    assert not wrong, "\n".join(wrong)


def find_circle(edges: dict[str, list[Import]]) -> list[Import] | None:
    """One circle of imports (each edge an Import), or None: depth-first search."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[Import] = []

    def visit(module: str) -> list[Import] | None:
        state[module] = 1
        for edge in edges.get(module, []):
            if state.get(edge.target) == 1:
                start = next(k for k, e in enumerate(path) if e.source == edge.target)
                return [*path[start:], edge] if path else [edge]
            if edge.target not in state:
                path.append(edge)
                circle = visit(edge.target)
                if circle:
                    return circle
                path.pop()
        state[module] = 2
        return None

    for module in sorted(edges):
        if module not in state:
            circle = visit(module)
            if circle:
                return circle
    return None


def test_no_circles():
    edges: dict[str, list[Import]] = {}
    for i in ALL_IMPORTS:
        if i.source != i.target and i.source != "sfsmc":
            edges.setdefault(i.source, []).append(i)
    circle = find_circle(edges)
    assert circle is None, (
        "a circle of imports: "
        + " -> ".join(f"{e.source} ({e.where()})" for e in circle)
        + f" -> {circle[-1].target}"
    )


def test_the_checks_catch_what_they_look_for(tmp_path):
    """The two rules fail on a circle and on an upward import (so the tests above can fail)."""
    a = Import("sfsmc.model.a", "sfsmc.model.b", tmp_path / "a.py", 1)
    b = Import("sfsmc.model.b", "sfsmc.model.a", tmp_path / "b.py", 2)
    assert find_circle({"sfsmc.model.a": [a], "sfsmc.model.b": [b]}) == [a, b]
    assert find_circle({"sfsmc.model.a": [a]}) is None
    assert RANK[layer_of("sfsmc.cases.plan")] > RANK[layer_of("sfsmc.simulation.loop")]


SUBPACKAGES = ("model", "control", "simulation", "cases", "campaign", "viz", "cli")


@pytest.mark.parametrize("package", SUBPACKAGES)
def test_each_layer_says_what_it_holds_and_may_import(package):
    doc = ast.get_docstring(ast.parse((PACKAGE / package / "__init__.py").read_text())) or ""
    assert "Imports:" in doc, f"sfsmc/{package}/__init__.py: its docstring has no 'Imports:' line"
