"""The docs' real output is the current code's, and their scenario plans as written.

A fenced ``text`` block right after a line ``<!-- output: sfsmc VERB ARGS -->`` in the README
or a page of ``docs/`` is what that command prints on stdout. Each such command runs here
through the CLI's ``main`` (with ``--out`` a temporary folder where the verb writes one) and
must print those lines: words exactly, numbers within :data:`doc_blocks.RELATIVE`. Lines that
report wall time (``sampling ... s``) or where a run was written are left out of the match.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from .doc_blocks import assert_prints

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MARKED = re.compile(r"^<!-- output: (sfsmc [^>]*?) -->\n```text\n(.*?)^```", re.S | re.M)
EXCERPT = re.compile(r"^<!-- excerpt of: (sfsmc [^>]*?) -->\n```text\n(.*?)^```", re.S | re.M)
#: Lines that move with the machine, not the code: wall time, where a run was written.
VOLATILE = ("sampling ", "wrote ")


def _outputs(pattern: re.Pattern = MARKED) -> list[tuple[str, str, str]]:
    found = []
    for page in PAGES:
        for command, text in pattern.findall(page.read_text(encoding="utf-8")):
            found.append((page.name, command, text))
    return found


def _stable(text: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.startswith(VOLATILE))


OUTPUTS = _outputs()
EXCERPTS = _outputs(EXCERPT)


def _printed(command: str, tmp_path: Path, capsys) -> str:
    from sfsmc.cli import main

    words = shlex.split(command)[1:]
    if words[0] in ("track", "compare", "certify"):
        words += ["--out", str(tmp_path / "run"), "--no-progress"]
    assert main(words) == 0, capsys.readouterr().err
    return capsys.readouterr().out


def test_the_docs_show_real_output():
    commands = {command for _, command, _ in OUTPUTS}
    assert {"sfsmc bound ur5", "sfsmc track ur5"} <= commands


@pytest.mark.parametrize(("page", "command", "text"), OUTPUTS, ids=[c for _, c, _ in OUTPUTS])
def test_the_command_prints_what_the_page_shows(page, command, text, tmp_path, capsys):
    printed = _printed(command, tmp_path, capsys)
    assert_prints(_stable(printed), _stable(text), f"{page}: {command}")


@pytest.mark.parametrize(("page", "command", "text"), EXCERPTS, ids=[c for _, c, _ in EXCERPTS])
def test_an_excerpt_is_consecutive_lines_of_what_the_command_prints(
    page, command, text, tmp_path, capsys
):
    lines = _printed(command, tmp_path, capsys).splitlines()
    want = text.strip().splitlines()
    first = [i for i, line in enumerate(lines) if line.split()[:3] == want[0].split()[:3]]
    assert first, f"{page}: {command} prints no line like {want[0]!r}"
    got = "\n".join(lines[first[0] : first[0] + len(want)])
    assert_prints(got, "\n".join(want), f"{page}: {command}")


def test_the_scenario_page_plans_as_written(tmp_path):
    from sfsmc.cases.plan import build_plan

    page = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    (source,) = re.findall(r"^```toml\n(.*?)^```", page, re.S | re.M)
    path = tmp_path / "ur5_sensed.toml"
    path.write_text(source)
    plan = build_plan(path)
    assert plan.online is not None and plan.sensing.delay == 1
    assert plan.controller.discretization == "implicit"
    q0 = plan.cases[0].q0
    reference = plan.reference_from(q0, np.zeros_like(q0))  # from the first measurement:
    start = reference.evaluate(0.0)[0].reshape(-1)  # the true start plus noise and rounding
    assert 0 < np.abs(start - q0).max() < 10 * 5e-5


def test_every_relative_link_of_the_readme_and_the_docs_exists():
    missing = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if "://" in target:
                continue
            if not (page.parent / target).exists():
                missing.append(f"{page.name}: {target}")
    assert not missing, missing
