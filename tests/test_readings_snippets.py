"""The appendix snippets of docs/paper_readings.md run against the current code.

Each ``**[Sk]**`` snippet (the fenced ``python`` block after its caption, under "## Appendix")
is executed in a fresh namespace, as ``python snippet.py`` would run it; the snippets that read
``/tmp/table2`` get a run directory of ``sfsmc track paper_table2`` made here instead. A snippet
that no longer matches the API raises and fails its test, so the readings' measurements cannot
silently go stale. The items cite the snippets as [Sk]; every cited one must exist.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

READINGS = Path(__file__).resolve().parents[1] / "docs" / "paper_readings.md"
RUN_DIR = "/tmp/table2"  # where the snippets expect `sfsmc track paper_table2 --out`


def _split() -> tuple[str, str]:
    text = READINGS.read_text(encoding="utf-8")
    items, marker, appendix = text.partition("## Appendix")
    if not marker:
        raise AssertionError(f"{READINGS.name} has no '## Appendix' section")
    return items, appendix


def _snippets() -> dict[str, str]:
    _, appendix = _split()
    found = re.findall(r"^\*\*\[(S\d+)\]\*\*.*?^```python\n(.*?)^```", appendix, re.S | re.M)
    return dict(found)


SNIPPETS = _snippets()


def test_the_appendix_has_the_snippets_the_items_cite():
    items, appendix = _split()
    captions = re.findall(r"^\*\*\[(S\d+)\]\*\*", appendix, re.M)
    assert sorted(captions) == sorted(SNIPPETS), "a caption without its python block"
    cited = set(re.findall(r"\[(S\d+)\]", items))
    assert sorted(cited - set(SNIPPETS)) == [], "cited by an item but not in the appendix"
    assert sorted(set(SNIPPETS) - cited) == [], "in the appendix but cited by no item"


@pytest.fixture(scope="module")
def table2_run(tmp_path_factory) -> Path:
    """The run the snippets read from /tmp/table2, made in a temporary directory."""
    from sfsmc.cli import main

    out = tmp_path_factory.mktemp("readings") / "table2"
    assert main(["track", "paper_table2", "--out", str(out), "--no-progress"]) == 0
    assert (out / "trajectory.npz").is_file()
    return out


@pytest.mark.parametrize("label", sorted(SNIPPETS, key=lambda s: int(s[1:])))
def test_snippet_runs(label, request, capsys):
    source = SNIPPETS[label]
    if RUN_DIR in source:
        source = source.replace(RUN_DIR, str(request.getfixturevalue("table2_run")))
    exec(compile(source, f"paper_readings.md[{label}]", "exec"), {"__name__": "__main__"})
    assert capsys.readouterr().out.strip(), f"[{label}] printed nothing"


def test_every_item_the_code_cites_is_written_and_indexed():
    """'readings item N' (or 'items N, M') in the source, the docs and the CLI's output names
    an item of docs/paper_readings.md that exists and that its index lists."""
    items, _ = _split()
    written = set(re.findall(r'<a id="item-(\d+)"></a>', items))
    indexed = set(re.findall(r"^\| \[(\d+)\]\(#item-\1\) \|", items, re.M))
    assert written == indexed, sorted(written ^ indexed, key=int)
    root = READINGS.parents[1]
    cited: dict[str, str] = {}
    sources = [*(root / "src").rglob("*.py"), *(root / "docs").glob("*.md"), root / "README.md"]
    for path in sources:
        text = path.read_text(encoding="utf-8")
        for numbers in re.findall(r"readings items? ((?:\d+(?:, | and )?)+)", text):
            for number in re.findall(r"\d+", numbers):
                cited.setdefault(number, str(path.relative_to(root)))
    assert len(cited) > 20  # the pattern finds the citations (26 distinct items when written)
    missing = {n: where for n, where in cited.items() if n not in written}
    assert not missing, missing
