"""A first run announces what it compiles and builds the plant step beside numba's work."""

from __future__ import annotations

from pathlib import Path

from sfsmc.simulation import first_use
from sfsmc.simulation.plant_step import build


def test_numba_is_announced_once_when_it_first_compiles(monkeypatch, capsys):
    import numba
    from numba.core import event

    if first_use._notice is not None:  # this process registered one already: set it aside
        event.unregister("numba:compile", first_use._notice)
        monkeypatch.setattr(first_use, "_notice", None)
    first_use.prepare(plant_step=False)
    first_use.prepare(plant_step=False)  # registered once
    assert capsys.readouterr().err == ""  # nothing compiled yet: nothing said

    @numba.njit  # no cache: compiled here
    def twice(x):
        return 2 * x

    @numba.njit
    def thrice(x):
        return 3 * x

    assert twice(2) == 4 and thrice(2) == 6
    assert capsys.readouterr().err.splitlines() == [first_use.NOTICE]  # once, for two compiles
    twice(3.0)
    assert capsys.readouterr().err == ""
    event.unregister("numba:compile", first_use._notice)


def test_a_bad_input_on_a_fresh_install_is_one_line(tmp_path):
    """CI's case: no numba cache anywhere, a bad URDF; the error is the only line on stderr."""
    import os
    import subprocess
    import sys

    urdf = tmp_path / "robot.urdf"
    urdf.write_text("")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), SFSMC_NATIVE="0")
    done = subprocess.run(
        [str(Path(sys.executable).with_name("sfsmc")), "bound", str(urdf), "--samples", "64"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 2
    assert done.stderr.splitlines() == [f"sfsmc: error: {urdf}: the URDF file is empty"]


def test_the_plant_step_is_built_in_a_thread_when_not_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("SFSMC_CACHE_DIR", str(tmp_path))  # no library there
    monkeypatch.setattr(build, "prebuilt", lambda: None)  # nor one installed with the wheel
    monkeypatch.setenv("SFSMC_NATIVE", "1")
    calls = []
    monkeypatch.setattr(build, "build", lambda prefix, cxx, library: calls.append(library))
    thread = first_use.prepare()
    assert thread is not None
    thread.join(timeout=10)
    assert len(calls) == 1 and calls[0].parent == tmp_path  # the path of this process's cache
    monkeypatch.setenv("SFSMC_NATIVE", "0")  # turned off: nothing to build
    assert first_use.prepare() is None
