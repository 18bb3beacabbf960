"""Hatch build hook: compile the plant's RK4 step (sfsmc.simulation.plant_step) into the wheel.

The wheel then carries ``plant_step_prebuilt.so`` built against the Pinocchio of the build
environment ([build-system] requires pins the same ``pin`` as the runtime dependency), with the
same command as the runtime build (build.build_command), except its rpath: relative to the
library (``$ORIGIN``), so it finds ``site-packages/cmeel.prefix/lib`` after install. A JSON
beside it records what it was built from, for the runtime to check before it loads it.

Skipped (a pure wheel; the runtime builds on first use, as before) for editable installs, for
``SFSMC_PREBUILD=0``, or when the compile fails.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

PACKAGE_DIR = "sfsmc/simulation/plant_step"  # where build.PREBUILT lies in the wheel


def _load_build_module(src: Path):
    """sfsmc.simulation.plant_step.build, without running sfsmc's package __init__ files (they
    import numpy, numba, ...): stub parent packages, then the real exceptions and build."""
    saved = {k: v for k, v in sys.modules.items() if k == "sfsmc" or k.startswith("sfsmc.")}
    try:
        for name in ("sfsmc", "sfsmc.simulation", "sfsmc.simulation.plant_step"):
            package = types.ModuleType(name)
            package.__path__ = [str(src / name.replace(".", "/"))]
            sys.modules[name] = package
        for name in ("sfsmc.exceptions", "sfsmc.simulation.plant_step.build"):
            path = src / (name.replace(".", "/") + ".py")
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            spec.loader.exec_module(module)
        return sys.modules["sfsmc.simulation.plant_step.build"]
    finally:
        for k in [k for k in sys.modules if k == "sfsmc" or k.startswith("sfsmc.")]:
            del sys.modules[k]
        sys.modules.update(saved)


class CustomBuildHook(BuildHookInterface):
    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict) -> None:
        if self.target_name != "wheel" or version == "editable":
            return
        if os.environ.get("SFSMC_PREBUILD", "1").strip().lower() in ("0", "false", "off", "no"):
            return
        build = _load_build_module(Path(self.root) / "src")
        try:
            prefix, cxx = build.pinocchio_prefix(), build.compiler()
            import pinocchio

            self._work = Path(tempfile.mkdtemp(prefix="sfsmc-plant-step-"))
            output = self._work / build.PREBUILT.name
            command = build.build_command(prefix, build.SOURCE, output, cxx)
            lib = prefix / "lib"
            # the build environment's cmeel.prefix is deleted after install: find the installed
            # one next to site-packages/sfsmc instead (sfsmc/simulation/plant_step -> up 3)
            command = [
                "-Wl,-rpath,$ORIGIN/../../../cmeel.prefix/lib" if a == f"-Wl,-rpath,{lib}" else a
                for a in command
            ]
            start = time.perf_counter()
            self.app.display_info(
                f"sfsmc: compiling {build.SOURCE.name} against Pinocchio "
                f"{pinocchio.__version__} ({cxx})"
            )
            done = subprocess.run(
                command, capture_output=True, text=True, timeout=build.BUILD_TIMEOUT
            )
            if done.returncode != 0:
                raise build.NativeUnavailable((done.stderr.strip().splitlines() or ["failed"])[-1])
            seconds = time.perf_counter() - start
        except Exception as error:  # no compiler, no headers, a failed compile: a pure wheel
            self.app.display_warning(
                f"sfsmc: not prebuilding the plant step ({error}); it will be compiled on first use"
            )
            return
        record = {
            **build.build_identity(),  # what the runtime compares before it loads the library
            "compiler": cxx,
            "library_sha256": hashlib.sha256(output.read_bytes()).hexdigest(),
            "seconds": round(seconds, 1),
        }
        record_file = self._work / build.PREBUILT.with_suffix(".json").name
        record_file.write_text(json.dumps(record, indent=1) + "\n")
        for staged in (output, record_file):
            build_data["force_include"][str(staged)] = f"{PACKAGE_DIR}/{staged.name}"
        # a platform wheel: the library is x86_64 Linux code (not a Python extension module)
        build_data["pure_python"] = False
        build_data["tag"] = f"py3-none-{_platform_tag()}"
        self.app.display_info(f"sfsmc: plant step compiled in {seconds:.1f} s")

    def finalize(self, version: str, build_data: dict, artifact_path: str) -> None:
        work = getattr(self, "_work", None)
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)


def _platform_tag() -> str:
    import sysconfig

    return sysconfig.get_platform().replace("-", "_").replace(".", "_")
