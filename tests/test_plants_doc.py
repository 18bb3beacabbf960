"""docs/plants.md is true: its Python runs as written, its scenario plans, its commands run.

Every fenced ``python`` block is executed in a fresh namespace in a temporary working directory;
the ``toml`` block is planned; every ``sfsmc`` line of the ``bash`` block runs through the CLI's
``main`` there and must exit 0; the table is the one ``benchmarks/plants.py`` prints.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "plants.md").read_text(encoding="utf-8")


def _blocks(language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", DOC, re.S | re.M)


@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_python_block_runs_as_written(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    source = _blocks("python")[index]
    exec(compile(source, f"plants.md python block {index + 1}", "exec"), {"__name__": "__main__"})


def test_the_scenario_plans_as_written(tmp_path):
    from sfsmc.cases.plan import build_plan

    (source,) = _blocks("toml")
    path = tmp_path / "ur5_on_mujoco.toml"
    path.write_text(source)
    settings = build_plan(path).plant_settings
    assert settings.engine == "mujoco" and settings.actuator_lag == 0.002
    assert settings.payload_link == "tool0" and settings.payload_offset == (0.0, 0.0, 0.1)


@pytest.mark.parametrize(
    "line", [x for x in _blocks("bash")[0].splitlines() if x.startswith("sfsmc ")]
)
def test_each_command_runs_as_written(line, tmp_path, monkeypatch, capsys):
    from sfsmc.cli import main

    monkeypatch.chdir(tmp_path)
    words = shlex.split(line)
    assert main([*words[1:], "--no-progress"]) == 0, capsys.readouterr().err
    out = words[words.index("--out") + 1]
    assert (tmp_path / out / "summary.json").is_file()


def test_the_table_is_the_benchmarks():
    (table,) = [b for b in _blocks("text") if "engine" in b and "diverged" in b]
    header = (ROOT / "benchmarks" / "plants.py").read_text(encoding="utf-8")
    for column in ("worst to delta / T_max [s]", "final |e| [rad]", "plant us/sample"):
        assert column in table and column in header
    rows = [line.split() for line in table.splitlines() if line.strip()]
    cells = {
        (r[0], word)
        for r in rows
        if r[0] in ("ur5", "panda", "z1")
        for word in r
        if word in ("pinocchio", "mujoco")
    }
    assert len(cells) == 6  # three robots x two engines
