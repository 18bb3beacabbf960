"""The notebooks in notebooks/ run top to bottom (nbclient), with short durations, in a
temporary working directory, writing only there; and they are stored without outputs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
SHORT = {"SFSMC_NB_DURATION": "1.0", "SFSMC_NB_SAMPLES": "512"}


def test_the_three_notebooks_are_there():
    assert [p.stem[:2] for p in NOTEBOOKS] == ["01", "02", "03"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_stored_without_outputs(path):
    import nbformat

    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, path.name


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    work, out = tmp_path / "work", tmp_path / "out"
    work.mkdir()
    for key, value in {**SHORT, "SFSMC_NB_OUT": str(out), "MPLBACKEND": "Agg"}.items():
        monkeypatch.setenv(key, value)
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(
        notebook,
        timeout=120,
        kernel_name="python3",
        resources={"metadata": {"path": str(work)}},
    )
    client.execute()
    assert list(work.iterdir()) == [], "the notebook wrote into its working directory"
    assert any(out.iterdir()), "the notebook wrote nothing under SFSMC_NB_OUT"
    assert os.environ["SFSMC_NB_OUT"] == str(out)
