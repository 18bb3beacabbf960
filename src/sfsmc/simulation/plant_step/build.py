"""Compile ``plant_step.cpp`` against the installed Pinocchio, once, and load it.

The pip wheels of Pinocchio (``pin``) ship its headers and ``libpinocchio_default`` under
``cmeel.prefix``, and ``cmeel-eigen`` ships Eigen's headers there too, so a C++ compiler is all
the step needs. ``pip install`` compiles it into the wheel (``hatch_build.py``, with the same
command; :data:`PREBUILT`, loaded when its record matches this source, flags and Pinocchio).
Without it (an editable install, ``SFSMC_PREBUILD=0``, another Pinocchio, no compiler at
install) it is built on first use: the shared library is keyed by the source, the flags, the
Pinocchio version and its prefix, and kept in ``$SFSMC_CACHE_DIR`` (default
``~/.cache/sfsmc``) with its sha256 beside it: a library is loaded only when its bytes match
(a truncated one would kill the process with SIGBUS), and one that does not is built again,
with a warning. Building takes about 30 s on two cores (28 s measured; 88 s before the step ran
computeMinverse's passes over its own 12 joint kinds); concurrent processes wait on a lock and
build it once.

``SFSMC_NATIVE=0`` turns the compiled step off (the loop then runs the Python integrator,
same results).
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import functools
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

from ...exceptions import SfsmcWarning

SOURCE = Path(__file__).with_name("plant_step.cpp")

#: The library a wheel ships (hatch_build.py compiles it at install time), and its record.
PREBUILT = SOURCE.with_name("plant_step_prebuilt.so")

#: Pinocchio's own compile definitions for its users (pinocchioTargets.cmake): the extern
#: template declarations that make the step call the library's ABA instead of instantiating
#: it again (seconds, not minutes, to build), and the Boost MPL limits it was built with;
#: then NDEBUG, as the library itself is built: the header code compiled here keeps no
#: assert(), whose failure on a non-finite state (an `isApprox` check in a joint's se3Action)
#: killed the process with SIGABRT where the loop raises a SimulationError on the NaN. Asserts
#: change no arithmetic.
DEFINITIONS = (
    "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
    "NDEBUG",
)

#: -ffp-contract=off: no fused multiply-adds, so the RK4 arithmetic rounds as numpy's does.
FLAGS = ("-O2", "-std=c++17", "-fPIC", "-shared", "-ffp-contract=off", "-w")

#: Seconds the compiler may take before the build is abandoned.
BUILD_TIMEOUT = 600


class NativeUnavailable(RuntimeError):
    """The compiled step cannot be built or loaded here; the message says why."""


def enabled() -> bool:
    """False when ``SFSMC_NATIVE=0`` (or ``false``, ``off``, ``no``) asks for the Python step."""
    return os.environ.get("SFSMC_NATIVE", "1").strip().lower() not in ("0", "false", "off", "no")


def cache_dir() -> Path:
    """Where built libraries are kept: ``$SFSMC_CACHE_DIR``, else ``$XDG_CACHE_HOME/sfsmc``."""
    if os.environ.get("SFSMC_CACHE_DIR"):
        return Path(os.environ["SFSMC_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "sfsmc"


def pinocchio_prefix() -> Path:
    """The install prefix holding ``include/pinocchio`` and ``lib/libpinocchio_default``."""
    import pinocchio

    for parent in Path(pinocchio.__file__).resolve().parents:
        if (parent / "include" / "pinocchio").is_dir() and any(
            (parent / "lib").glob("libpinocchio_default.*")
        ):
            return parent
    raise NativeUnavailable(
        f"no Pinocchio headers and library found above {pinocchio.__file__} "
        "(the pip wheel 'pin' ships them under cmeel.prefix)"
    )


def compiler() -> str:
    """The C++ compiler: ``$CXX``, else c++, g++ or clang++ on the PATH."""
    for name in (os.environ.get("CXX"), "c++", "g++", "clang++"):
        if name and shutil.which(name):
            return shutil.which(name)
    raise NativeUnavailable("no C++ compiler found (set CXX, or install g++)")


def build_command(prefix: Path, source: Path, output: Path, cxx: str) -> list[str]:
    """The compiler's command line for the step."""
    include, lib = prefix / "include", prefix / "lib"
    eigen = include / "eigen3"
    if not (eigen / "Eigen" / "Core").is_file():
        eigen = Path("/usr/include/eigen3")
    if not (eigen / "Eigen" / "Core").is_file():
        raise NativeUnavailable(
            f"no Eigen headers in {include / 'eigen3'} (pip install cmeel-eigen) "
            "or /usr/include/eigen3"
        )
    return [
        cxx,
        *FLAGS,
        *(f"-D{name}" for name in DEFINITIONS),
        f"-I{include}",
        f"-I{eigen}",
        str(source),
        "-o",
        str(output),
        f"-L{lib}",
        f"-Wl,-rpath,{lib}",
        "-lpinocchio_default",
    ]


def library_path(prefix: Path, cxx: str) -> Path:
    """The cached library's path: keyed by everything the build depends on."""
    import pinocchio

    key = hashlib.sha256()
    for part in (SOURCE.read_bytes(), " ".join(FLAGS + DEFINITIONS).encode()):
        key.update(part)
    for part in (pinocchio.__version__, str(prefix), cxx, sys.platform):
        key.update(part.encode())
    return cache_dir() / f"plant_step-{key.hexdigest()[:16]}.so"


@contextlib.contextmanager
def _exclusive(lock: Path):
    """Hold an exclusive lock on ``lock`` (other processes building the same library wait)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock; the build still replaces the file atomically
        yield
        return
    with open(lock, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def build(prefix: Path, cxx: str, output: Path) -> None:
    """Compile the step to ``output`` (atomically: a half-written library is never loaded)."""
    output.parent.mkdir(parents=True, exist_ok=True)
    with _exclusive(output.with_suffix(".lock")):
        if output.exists():  # another process built it while this one waited
            return
        print(
            f"sfsmc: compiling the plant's RK4 step against Pinocchio, once (about 30 s; "
            f"kept in {output.parent})",
            file=sys.stderr,
            flush=True,
        )
        with tempfile.TemporaryDirectory(dir=output.parent) as work:
            staged = Path(work) / output.name
            returncode, stderr = _compile(build_command(prefix, SOURCE, staged, cxx), Path(work))
            if returncode != 0:
                errors = [line for line in stderr.splitlines() if "error" in line]
                first = (errors or stderr.splitlines() or ["no output"])[0]
                raise NativeUnavailable(f"compiling {SOURCE.name} failed: {first.strip()}")
            record = Path(work) / digest_path(output).name
            record.write_text(_digest(staged) + "\n")
            os.replace(record, digest_path(output))  # the hash first: never a library without
            os.replace(staged, output)


#: Compilers running now, with their staging folders: stopped when this process exits.
_running: dict[subprocess.Popen, Path] = {}


def _compile(command: list[str], work: Path) -> tuple[int, str]:
    """Run the compiler; (its exit status, its stderr). A build in a daemon thread
    (:mod:`sfsmc.simulation.first_use`) dies with the process, but its compiler would not:
    :func:`_stop_compilers` kills it and removes its staging folder at exit."""
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    _running[process] = work
    try:
        _, stderr = process.communicate(timeout=BUILD_TIMEOUT)
    except subprocess.TimeoutExpired:
        process.kill()
        process.communicate()
        raise NativeUnavailable(
            f"compiling {SOURCE.name} took more than {BUILD_TIMEOUT} s"
        ) from None
    finally:
        _running.pop(process, None)
    return process.returncode, stderr


@atexit.register
def _stop_compilers() -> None:
    for process, work in list(_running.items()):
        process.kill()
        with contextlib.suppress(OSError, subprocess.SubprocessError):
            process.wait(timeout=5)
        shutil.rmtree(work, ignore_errors=True)


def digest_path(library: Path) -> Path:
    """The file beside a cached library that holds its sha256, written by :func:`build`."""
    return library.with_name(library.name + ".sha256")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def verify(library: Path) -> str | None:
    """None when the cached library's bytes hash to what its build recorded, else why not.

    Loading a truncated library maps pages past its end: the process dies of SIGBUS (a "Bus
    error", no message), so a library is loaded only once its hash matches.
    """
    try:
        recorded = digest_path(library).read_text().strip()
    except OSError:
        return "no hash recorded beside it (an interrupted build, or an older sfsmc's)"
    try:
        actual = _digest(library)
    except OSError as error:
        return f"it cannot be read ({error.strerror or error})"
    return None if actual == recorded else "its bytes do not match their recorded hash (damaged)"


def build_identity() -> dict[str, object]:
    """What a compiled step is built from, as the wheel's record holds it (``hatch_build.py``
    writes it, :func:`prebuilt` compares it): this Pinocchio, source, flags and platform."""
    import pinocchio

    return {
        "pinocchio": pinocchio.__version__,
        "source_sha256": _digest(SOURCE),
        "flags": list(FLAGS),
        "definitions": list(DEFINITIONS),
        "platform": sys.platform,
    }


def prebuilt() -> Path | None:
    """The wheel's library when it was built from this source, these flags and this Pinocchio
    (its record says so) and its bytes are the ones recorded; else None."""
    try:
        record = json.loads(PREBUILT.with_suffix(".json").read_text())
    except (OSError, ValueError):
        return None
    if any(record.get(key) != value for key, value in build_identity().items()):
        return None
    try:
        return PREBUILT if _digest(PREBUILT) == record.get("library_sha256") else None
    except OSError:
        return None


@functools.cache
def load() -> ctypes.CDLL:
    """The compiled step, built if need be.

    Raises:
        NativeUnavailable: Turned off, no compiler, no headers, a failed build or load.
    """
    if not enabled():
        raise NativeUnavailable("turned off by SFSMC_NATIVE=0")
    shipped = prebuilt()  # imports pinocchio: its libpinocchio_default is loaded first
    if shipped is not None:
        try:
            return _declare(ctypes.CDLL(str(shipped)))
        except (OSError, AttributeError) as error:
            warnings.warn(
                f"the compiled plant step installed with sfsmc ({shipped}) does not load "
                f"({error}); building one for this machine",
                SfsmcWarning,
                stacklevel=3,
            )
    prefix, cxx = pinocchio_prefix(), compiler()
    path = library_path(prefix, cxx)
    for attempt in (1, 2):  # a library that does not load (a damaged cache) is built again
        problem = verify(path) if path.exists() and attempt == 1 else None
        if problem is not None:
            warnings.warn(
                f"the cached compiled plant step {path}: {problem}; building it again",
                SfsmcWarning,
                stacklevel=3,
            )
            with contextlib.suppress(OSError):
                path.unlink()
        if not path.exists():
            try:
                build(prefix, cxx, path)
            except OSError as error:
                raise NativeUnavailable(f"cannot build in {path.parent}: {error}") from None
        try:
            return _declare(ctypes.CDLL(str(path)))
        except (OSError, AttributeError) as error:
            if attempt == 2:
                raise NativeUnavailable(f"cannot load {path}: {error}") from None
            with contextlib.suppress(OSError):
                path.unlink()
    raise AssertionError("unreachable")


def _declare(library: ctypes.CDLL) -> ctypes.CDLL:
    pointer, integer = ctypes.c_void_p, ctypes.c_int
    library.sfsmc_last_error.restype = ctypes.c_char_p
    library.sfsmc_last_error.argtypes = []
    library.sfsmc_plant_new.restype = pointer
    library.sfsmc_plant_new.argtypes = [integer] + [pointer] * 7
    library.sfsmc_plant_free.restype = None
    library.sfsmc_plant_free.argtypes = [pointer]
    library.sfsmc_plant_aba.restype = integer
    library.sfsmc_plant_aba.argtypes = [pointer] * 5
    library.sfsmc_plant_advance.restype = integer
    library.sfsmc_plant_advance.argtypes = [pointer] * 4 + [integer, ctypes.c_double]
    library.sfsmc_plant_bind.restype = None
    library.sfsmc_plant_bind.argtypes = [pointer] * 4 + [ctypes.c_long, integer, ctypes.c_double]
    library.sfsmc_plant_step.restype = integer
    library.sfsmc_plant_step.argtypes = [pointer, ctypes.c_long]
    library.sfsmc_plant_effects.restype = None
    library.sfsmc_plant_effects.argtypes = [pointer] * 5
    library.sfsmc_observer_bind.restype = None
    library.sfsmc_observer_bind.argtypes = [pointer] * 6 + [ctypes.c_double]
    library.sfsmc_observer_bind_run.restype = None
    library.sfsmc_observer_bind_run.argtypes = (
        [pointer] * 3 + [ctypes.c_double] * 2 + [pointer] * 3 + [ctypes.c_long] * 2
    )
    library.sfsmc_observer_step.restype = integer
    library.sfsmc_observer_step.argtypes = [pointer]
    library.sfsmc_observer_sample.restype = integer
    library.sfsmc_observer_sample.argtypes = [pointer, ctypes.c_long]
    return library
