"""A first run announces what it compiles and builds the plant step beside numba's work."""

from __future__ import annotations

from pathlib import Path

from sfsmc.simulation import first_use
from sfsmc.simulation.plant_step import build


def _empty_package(tmp_path: Path) -> Path:
    package = tmp_path / "sfsmc"
    for module in first_use.NUMBA_MODULES:
        (package / module).parent.mkdir(parents=True, exist_ok=True)
        (package / module).write_text("")
    return package


def test_numba_is_announced_until_every_module_has_a_cache_index(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(first_use, "PACKAGE", _empty_package(tmp_path))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    cache = tmp_path / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    assert not first_use.numba_cached()
    assert first_use.prepare(plant_step=False) is None
    assert "compiling the law's, the sensor's and the loop's arithmetic" in capsys.readouterr().err
    for module in first_use.NUMBA_MODULES[:-1]:
        (cache / "deep" / f"{Path(module).stem}.kernel-12.py311.nbi").parent.mkdir(
            parents=True, exist_ok=True
        )
        (cache / "deep" / f"{Path(module).stem}.kernel-12.py311.nbi").write_text("")
    assert not first_use.numba_cached()  # one module still has none
    last = Path(first_use.NUMBA_MODULES[-1])
    pycache = first_use.PACKAGE / last.parent / "__pycache__"
    pycache.mkdir()
    (pycache / f"{last.stem}.step-3.py311.nbi").write_text("")
    assert not first_use.numba_cached()  # with NUMBA_CACHE_DIR set, numba reads only there
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))  # numba's user cache: tmp_path/numba
    assert first_use.numba_cached()
    first_use.prepare(plant_step=False)
    assert capsys.readouterr().err == ""


def test_the_plant_step_is_built_in_a_thread_when_not_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("SFSMC_CACHE_DIR", str(tmp_path))  # no library there
    monkeypatch.setenv("SFSMC_NATIVE", "1")
    calls = []
    monkeypatch.setattr(build, "build", lambda prefix, cxx, library: calls.append(library))
    thread = first_use.prepare()
    assert thread is not None
    thread.join(timeout=10)
    assert len(calls) == 1 and calls[0].parent == tmp_path  # the path of this process's cache
    monkeypatch.setenv("SFSMC_NATIVE", "0")  # turned off: nothing to build
    assert first_use.prepare() is None
