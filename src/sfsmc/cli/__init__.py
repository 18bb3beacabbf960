"""The ``sfsmc`` command line: one module a verb, heavy imports inside each verb.

Each verb module (``bound``, ``track``, ``compare``, ``view``, ``certify``, ``robots``) has
``add_parser(subparsers)`` and ``run(args) -> int``; importing them costs argparse only, so
``sfsmc --help``, ``--version`` and ``robots`` answer without Pinocchio or matplotlib.

Every error sfsmc raises on bad input becomes one line on stderr (``sfsmc: error: ...``) and
exit status 2; warnings become ``sfsmc: warning: ...`` lines. Anything else is a bug: one line
(``sfsmc: internal error: ...``) and exit status 3, the traceback with ``--debug``. Ctrl-C is
``sfsmc: interrupted`` and status 130, always: one that Python swallowed inside a finaliser is
recorded by the handler and raised again at the next safe point (the loops, the writing of a
run); SIGTERM unwinds the same way (status 143), so a run directory being written is removed,
never left half-written.

Imports: any layer (it is the top one); each verb imports its heavy modules inside ``run``
(``tests/test_layers.py``).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import warnings
from collections.abc import Sequence

from . import bound, certify, compare, robots, track, view

EXIT_BAD_INPUT = 2
EXIT_INTERNAL_ERROR = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

VERBS = (bound, track, compare, view, certify, robots)


def build_parser() -> argparse.ArgumentParser:
    from ..version import __version__
    from .options import OneLineParser

    parser = OneLineParser(
        prog="sfsmc",
        description="Fixed-time sliding mode control (SFSMC) of robot manipulators.",
    )
    parser.add_argument("--version", action="version", version=f"sfsmc {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an internal error"
    )
    verbs = parser.add_subparsers(dest="verb", metavar="COMMAND", required=True)
    for verb in VERBS:
        verb.add_parser(verbs)
    return parser


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that cleanups (staged directories) run."""


def _on_sigterm(signum, frame) -> None:
    raise _Terminated


def _on_sigint(signum, frame) -> None:
    """Ctrl-C: recorded (so that one swallowed inside a finaliser is raised again at the next
    safe point, :func:`sfsmc.exceptions.check_interrupt`), then raised."""
    from ..exceptions import note_interrupt

    note_interrupt()
    raise KeyboardInterrupt


def _quiet_unraisable(previous):
    """An unraisablehook that drops a KeyboardInterrupt or SIGTERM raised inside a finaliser
    (it is raised again where the run can stop) and passes anything else on."""

    def hook(unraisable) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt | _Terminated):
            return
        previous(unraisable)

    return hook


def _quiet_excepthook(previous):
    """An excepthook that drops a KeyboardInterrupt or SIGTERM and passes anything else on:
    Cython prints an exception it cannot raise (one inside a ``noexcept`` function, such as
    scipy's Sobol set-up) through ``sys.excepthook`` before the unraisablehook, so a Ctrl-C
    landing there printed a traceback; it is raised again where the run can stop."""

    def hook(kind, value, traceback) -> None:
        if isinstance(value, KeyboardInterrupt | _Terminated):
            return
        previous(kind, value, traceback)

    return hook


def console_main() -> None:
    """The ``sfsmc`` console script (and ``python -m sfsmc.cli``): :func:`main`, then the exit.

    The process ends with ``os._exit`` once stdout and stderr are flushed: tearing the
    interpreter down would only free memory the system frees anyway, and numba's compiler
    alone takes 0.4 to 0.9 s to finalise, a fifth of a warm main job. Every file a verb
    writes is closed (and renamed into place) before :func:`main` returns, and worker
    processes and servers are stopped by the verbs themselves.
    """
    status = main()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(status)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``sfsmc`` command; the exit status (also the entry point for tests)."""
    try:
        args = build_parser().parse_args(argv)
    except KeyboardInterrupt:
        print("sfsmc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    from ..exceptions import clear_interrupt

    clear_interrupt()
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    previous_int = signal.signal(signal.SIGINT, _on_sigint)
    previous_hook, sys.unraisablehook = sys.unraisablehook, _quiet_unraisable(sys.unraisablehook)
    previous_except, sys.excepthook = sys.excepthook, _quiet_excepthook(sys.excepthook)
    try:
        return _run(args)
    finally:
        sys.excepthook = previous_except
        sys.unraisablehook = previous_hook
        signal.signal(signal.SIGINT, previous_int)
        signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    from ..exceptions import SfsmcError, check_interrupt

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            status = args.run(args)
            check_interrupt()  # a Ctrl-C swallowed on the way: the command did not finish
        except SfsmcError as error:
            _print_warnings(caught)
            print(f"sfsmc: error: {one_line(error)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run is over: no second traceback
            print("sfsmc: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        except _Terminated:
            print("sfsmc: terminated", file=sys.stderr)
            return EXIT_TERMINATED
        except Exception as error:
            if args.debug:
                raise
            _print_warnings(caught)
            print(
                f"sfsmc: internal error: {type(error).__name__}: {one_line(error)} "
                "(rerun with --debug for the traceback)",
                file=sys.stderr,
            )
            return EXIT_INTERNAL_ERROR
    _print_warnings(caught)
    return status


def _print_warnings(caught: list[warnings.WarningMessage]) -> None:
    from ..exceptions import SfsmcWarning

    seen = set()
    for item in caught:
        if issubclass(item.category, SfsmcWarning) and str(item.message) not in seen:
            seen.add(str(item.message))
            print(f"sfsmc: warning: {one_line(item.message)}", file=sys.stderr)


def one_line(message: object) -> str:
    return " ".join(str(message).split())


if __name__ == "__main__":
    console_main()
