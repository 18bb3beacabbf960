"""The README, the front door, is true: its code runs as written and its commands are CI's.

Every fenced ``python`` block is executed as ``python snippet.py`` would run it, in a fresh
namespace and a temporary working directory (the blocks write ``runs/...``); the install and
test commands are the ones ``.ci/run`` runs; every verb and option the CLI tour shows exists.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from .doc_blocks import assert_prints, examples, run

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _blocks(language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", README, re.S | re.M)


@pytest.mark.parametrize("index", range(len(examples(README))))
def test_python_block_runs_as_written_and_prints_what_it_says(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    example = examples(README)[index]
    label = f"README.md python block {index + 1}"
    printed = run(example.code, label)
    source = example.code
    if example.prints is not None:
        assert_prints(printed, example.prints, label)
    if "run.write(" in source:  # what the block says it writes is there
        written = re.search(r'run\.write\("([^"]+)"\)', source).group(1)
        assert (tmp_path / written / "summary.json").is_file()


def test_the_two_commands_are_what_ci_runs():
    install, test = _blocks("bash")[:2]
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "pip install . && sfsmc track" in install
    for step in test.strip().split(" && ")[2:]:  # after venv creation and activation
        assert step.strip() in ci, f"the README's test step {step!r} is not in .ci/run"


def test_the_cli_tour_names_only_verbs_and_options_that_exist(capsys):
    from sfsmc.cli import build_parser

    parser = build_parser()
    verbs = parser._subparsers._group_actions[0].choices
    (tour,) = [b for b in _blocks("text") if re.match(r"\s*sfsmc bound\s+ROBOT", b)]
    for line in tour.splitlines():
        words = shlex.split(line.split("#")[0])
        if not words or words[0] != "sfsmc":
            continue
        verb = words[1]
        assert verb in verbs, f"README shows `sfsmc {verb}`"
        known = {o for a in verbs[verb]._actions for o in a.option_strings}
        shown = {w.strip("[]") for w in words if w.lstrip("[").startswith("--")}
        assert shown <= known, f"`sfsmc {verb}`: {sorted(shown - known)} are not options"


def test_the_robots_the_readme_lists_are_the_ones_the_cli_knows():
    from sfsmc.model.sources import known_robot_names

    listed = re.search(r"`sfsmc\s+robots` lists `([^`]+)`", README)
    assert listed, "the README no longer lists the known robots"
    names = set(listed.group(1).split())
    known = set(known_robot_names())
    assert names | {"paper_2dof", "paper_1dof"} == known
