"""The compiled plant step (sfsmc.simulation.plant_step) against Pinocchio's own ABA and the Python
integrator.

The step rebuilds the model in C++ and runs the sample's RK4 there, so it must give Pinocchio's
numbers: its ABA is compared with ``pin.aba`` and whole closed-loop runs with the Python
integrator (``SFSMC_NATIVE=0``), bit for bit where the arithmetic is the same.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from sfsmc.cases.case import design_case
from sfsmc.cases.plan import build_plan
from sfsmc.exceptions import SfsmcWarning, SimulationError
from sfsmc.simulation.loop import (
    Integrator,
    NativeIntegrator,
    integrator_for,
    prepare_loop,
    simulate,
)
from sfsmc.simulation.plant_step import build, native_plant
from sfsmc.simulation.plant_step import plant as native_module

from ..conftest import cached_robot

#: Robots covering every joint kind the step rebuilds that example-robot-data has: unaligned
#: revolute (paper_2dof), RX/RY/RZ (so100, talos_left_arm, ur5, panda), unbounded (kinova).
ROBOTS = ("paper_2dof", "so100", "talos_left_arm", "ur5", "panda", "kinova")


def test_the_compiled_step_builds_and_loads_here():
    """The test machine has a compiler and Pinocchio's headers: the fast path is the one run."""
    library = build.load()
    assert library.sfsmc_plant_step is not None
    robot = cached_robot("ur5")
    assert native_plant(robot.model, robot.configuration) is not None


@pytest.mark.parametrize("name", ROBOTS)
def test_aba_equals_pinocchio(name):
    robot = cached_robot(name)
    plant = native_plant(robot.model, robot.configuration)
    assert plant is not None
    data = robot.model.createData()
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = rng.uniform(robot.lower, robot.upper) if np.all(np.isfinite(robot.upper)) else None
        q = rng.uniform(-3, 3, robot.nv) if q is None else q
        v, tau = rng.normal(size=robot.nv), 20 * rng.normal(size=robot.nv)
        expected = pin.aba(robot.model, data, robot.configuration(q), v, tau)
        got = plant.aba(q, v, tau)
        if robot.has_continuous_joints:  # cos/sin of numpy against the C library's
            np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
        else:
            assert np.array_equal(got, expected), np.abs(got - expected).max()


def test_a_changed_model_is_what_the_step_integrates():
    """The step copies the model when the run starts: a heavier link changes its numbers."""
    robot = cached_robot("ur5")
    model = robot.model.copy()
    model.inertias[3].mass *= 1.5
    model.armature[:] = 0.05
    plant = native_plant(model, robot.configuration)
    q, v, tau = np.full(6, 0.4), np.full(6, -0.3), np.arange(6.0)
    assert np.array_equal(plant.aba(q, v, tau), pin.aba(model, model.createData(), q, v, tau))
    assert not np.array_equal(plant.aba(q, v, tau), pin.aba(robot.model, robot.data, q, v, tau))


def _default_run(name: str, duration: float, monkeypatch, native: str):
    monkeypatch.setenv("SFSMC_NATIVE", native)
    plan = build_plan(name, duration=duration, samples=256)
    case = plan.cases[0]
    design = design_case(plan, case)
    sim = plan.simulation
    return simulate(
        plan.robot,
        design.controller(),
        plan.reference,
        plan.disturbance,
        case.q0,
        case.v0,
        dt=sim.dt,
        substeps=sim.substeps,
        duration=sim.duration,
        effort_limits=sim.effort_limits,  # on for UR5 and Kinova, off for the paper's arm
    )


@pytest.mark.parametrize("name", ["paper_2dof", "ur5", "kinova"])
def test_closed_loop_runs_equal_the_python_integrator(name, monkeypatch):
    compiled = _default_run(name, 0.4, monkeypatch, "1")
    python = _default_run(name, 0.4, monkeypatch, "0")
    for field in ("q", "v", "tau", "tau_commanded", "S"):
        a, b = getattr(compiled, field), getattr(python, field)
        if name == "kinova":
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12, err_msg=field)
        else:
            assert np.array_equal(a, b, equal_nan=True), field


def test_the_loop_picks_the_compiled_step_unless_turned_off(monkeypatch):
    robot = cached_robot("panda")
    plan = build_plan("panda", duration=0.01, samples=64)
    grid = prepare_loop(robot, plan.reference, plan.disturbance, dt=1e-3, substeps=2, duration=0.01)
    assert isinstance(integrator_for(robot, grid), NativeIntegrator)
    monkeypatch.setenv("SFSMC_NATIVE", "0")
    assert isinstance(integrator_for(robot, grid), Integrator)


def test_advance_refuses_buffers_of_the_wrong_shape():
    robot = cached_robot("paper_2dof")
    plant = native_plant(robot.model, robot.configuration)
    state, tau, d = np.zeros((2, 2)), np.zeros(2), np.zeros((5, 2))
    plant.advance(state, tau, d, 2, 5e-4)  # the right shapes pass
    with pytest.raises(ValueError, match="d must be a C-contiguous float64 array of shape"):
        plant.advance(state, tau, np.zeros((4, 2)), 2, 5e-4)
    with pytest.raises(ValueError, match="state must be"):
        plant.advance(np.zeros((2, 3)), tau, d, 2, 5e-4)


def test_step_refuses_a_sample_outside_the_bound_run():
    """The hot path is one C call on bound buffers; a sample past them is refused, not read."""
    robot = cached_robot("paper_2dof")
    plant = native_plant(robot.model, robot.configuration)
    state, tau, d = np.zeros((2, 2)), np.ones(2), np.zeros((2 * 2 * 3 + 1, 2))  # 3 samples
    plant.bind(state, tau, d, 2, 5e-4)
    plant.step(2)  # the last one
    assert np.all(np.isfinite(state)) and np.any(state != 0)
    with pytest.raises(SimulationError, match="sample 3 is outside the bound run"):
        plant.step(3)
    with pytest.raises(ValueError, match="not 2 x 2 substeps"):
        plant.bind(state, tau, np.zeros((12, 2)), 2, 5e-4)


def test_a_joint_kind_it_does_not_rebuild_falls_back_quietly(recwarn):
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(1, pin.Inertia.Random(), pin.SE3.Identity())
    assert native_plant(model, lambda q: q) is None
    assert not [w for w in recwarn if issubclass(w.category, SfsmcWarning)]


def test_a_failed_build_warns_once_and_the_run_still_works(tmp_path, monkeypatch):
    """No usable compiler: one warning that says why, then the Python integrator's numbers."""
    monkeypatch.setattr(build, "prebuilt", lambda: None)  # a wheel's library is not asked
    failing = tmp_path / "broken-c++"
    failing.write_text("#!/bin/sh\necho 'error: this compiler is broken' >&2\nexit 1\n")
    failing.chmod(0o755)
    monkeypatch.setenv("CXX", str(failing))
    monkeypatch.setenv("SFSMC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(native_module, "_reported", set())
    build.load.cache_clear()
    try:
        robot = cached_robot("paper_2dof")
        with pytest.warns(SfsmcWarning, match="compiled plant step is unavailable .*broken"):
            assert native_plant(robot.model, robot.configuration) is None
        plan = build_plan("paper_2dof", duration=0.01, samples=64)
        grid = prepare_loop(
            robot, plan.reference, plan.disturbance, dt=1e-3, substeps=2, duration=0.01
        )
        assert isinstance(integrator_for(robot, grid), Integrator)  # warned once already
        assert not list((tmp_path / "cache").glob("*.so"))  # nothing half-built was kept
    finally:
        build.load.cache_clear()  # the next test loads the real library again


def test_a_damaged_cached_library_is_built_again(tmp_path, monkeypatch):
    """A library in the cache that does not load (a crash mid-copy, a disk error) is replaced
    by a new build (here a copy of the real one, to spare the suite 30 s of compiling)."""
    monkeypatch.setattr(build, "prebuilt", lambda: None)  # the cache's path, not a wheel's
    build.load.cache_clear()
    real = build.library_path(build.pinocchio_prefix(), build.compiler())
    build.load()  # the real library exists
    monkeypatch.setenv("SFSMC_CACHE_DIR", str(tmp_path))
    path = build.library_path(build.pinocchio_prefix(), build.compiler())
    path.write_bytes(b"not a shared library")
    builds = []
    monkeypatch.setattr(
        build, "build", lambda prefix, cxx, output: builds.append(shutil.copy(real, output))
    )
    build.load.cache_clear()
    try:
        assert build.load().sfsmc_plant_step is not None
        assert [str(built) for built in builds] == [str(path)]
        assert path.read_bytes() == real.read_bytes()
    finally:
        build.load.cache_clear()


def _wheel_library(tmp_path, monkeypatch, **changes):
    """A prebuilt library as the wheel ships it (a copy of the one loaded here) and its record,
    with ``changes`` to the record."""
    import json

    import sfsmc.simulation.plant_step.build as module

    library = tmp_path / build.PREBUILT.name
    shutil.copy(build.load()._name, library)
    record = {**build.build_identity(), "library_sha256": build._digest(library), **changes}
    library.with_suffix(".json").write_text(json.dumps(record))
    monkeypatch.setattr(module, "PREBUILT", library)
    return library


def test_the_wheels_library_is_used_only_when_its_record_matches(tmp_path, monkeypatch):
    library = _wheel_library(tmp_path, monkeypatch)
    assert build.prebuilt() == library
    for change in ({"pinocchio": "3.9.0"}, {"source_sha256": "0" * 64}, {"flags": ["-O3"]}):
        _wheel_library(tmp_path, monkeypatch, **change)
        assert build.prebuilt() is None, change  # another Pinocchio, source or flags: rebuilt
    library = _wheel_library(tmp_path, monkeypatch)
    library.write_bytes(library.read_bytes()[:1000])  # damaged after install
    assert build.prebuilt() is None
    library.with_suffix(".json").unlink()
    assert build.prebuilt() is None


def test_a_wheels_library_is_what_load_returns_and_first_use_builds_nothing(tmp_path, monkeypatch):
    from sfsmc.simulation import first_use

    library = _wheel_library(tmp_path, monkeypatch)
    monkeypatch.setenv("SFSMC_CACHE_DIR", str(tmp_path / "empty"))  # no cached library
    monkeypatch.setattr(build, "build", lambda *args: pytest.fail("built despite the wheel's"))
    build.load.cache_clear()
    try:
        assert build.load()._name == str(library)
        assert first_use.prepare() is None  # no thread: nothing to compile
    finally:
        build.load.cache_clear()


def test_an_installed_wheel_carries_its_compiled_step():
    """The README's install (``pip install .``, a wheel) compiles the step into the package;
    only a source checkout (editable install) builds it on first use."""
    import sfsmc

    checkout = (Path(sfsmc.__file__).resolve().parents[2] / "pyproject.toml").is_file()
    if checkout:
        assert build.prebuilt() is None or build.PREBUILT.is_file()
    else:
        assert build.prebuilt() == build.PREBUILT, "the wheel has no usable prebuilt plant step"
        assert build.load()._name == str(build.PREBUILT)


def test_a_non_finite_state_with_a_joint_at_rest_does_not_abort_the_process():
    """Friction holds a joint at rest (the Minv path) at q = inf: the step returns the NaN or
    inf for the loop to report, where an assert compiled into the step killed the process
    with SIGABRT (exit 134) before NDEBUG was defined."""
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from sfsmc.model.robot import load_robot\n"
        "from sfsmc.simulation.plant_step import native_plant\n"
        "robot = load_robot('ur5')\n"
        "plant = native_plant(robot.model, robot.configuration)\n"
        "n = robot.nv\n"
        "plant.set_effects(np.full(n, 5.0), np.full(n, 0.5), np.zeros(n))\n"
        "state = np.vstack([np.full(n, np.inf), np.zeros(n)])\n"
        "plant.advance(state, np.zeros(n), np.zeros((5, n)), 2, 5e-4)\n"
        "print('FINITE', bool(np.isfinite(state).all()))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, (done.returncode, done.stderr[-300:])
    assert "FINITE False" in done.stdout


def test_a_compiler_still_running_at_exit_is_killed_and_its_folder_removed(tmp_path, monkeypatch):
    """A checkout's first run builds the step in a daemon thread; if the process ends first,
    the compiler must not outlive it, nor its staging folder stay."""
    import subprocess

    work = tmp_path / "staging"
    work.mkdir()
    compiler = subprocess.Popen(["sleep", "60"])
    monkeypatch.setattr(build, "_running", {compiler: work})
    build._stop_compilers()
    assert compiler.poll() is not None  # killed, not left running
    assert not work.exists()
