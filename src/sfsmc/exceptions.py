"""Exceptions raised by sfsmc.

Every error the toolkit raises on bad input derives from :class:`SfsmcError`, and each leaf also
subclasses the matching built-in, so ``except ValueError`` keeps working for callers who do not
know about sfsmc. The CLI prints ``str(error)`` on one line and exits non-zero.
"""

from __future__ import annotations


class SfsmcError(Exception):
    """Root of every error sfsmc raises on purpose."""


class SfsmcWarning(UserWarning):
    """Something the user should know, printed by the CLI as one ``warning:`` line."""


class RobotNotFoundError(SfsmcError, LookupError):
    """A robot name that is neither a file, a folder under ``robots/`` nor a known robot."""

    def __str__(self) -> str:  # LookupError would quote the message
        return str(self.args[0]) if self.args else ""


class ArgumentError(SfsmcError, TypeError):
    """A Python argument of the wrong kind: a string where a number goes, an array where a
    flag goes. (A number of the wrong value or an array of the wrong shape is a
    :class:`ScenarioError`, a ValueError, as when it comes from a scenario file.)"""


class ModelFileError(SfsmcError, ValueError):
    """A URDF or SRDF that cannot be read, or that describes a robot sfsmc cannot control."""


class MissingFileError(SfsmcError, FileNotFoundError):
    """A file the user named does not exist."""


class GainError(SfsmcError, ValueError):
    """A controller gain that breaks one of the paper's rules."""


class ScenarioError(SfsmcError, ValueError):
    """A scenario or gains file with an unknown key, a wrong length or a bad value."""


class BoundsError(SfsmcError, ValueError):
    """Inertia bounds that cannot be estimated (singular inertia matrix, sigma >= 1, ...)."""


class SensingError(SfsmcError, ValueError):
    """A measurement setup (delay, velocity estimator, noise) the design cannot stabilise, or
    sensing values that cannot make sense for the run (a delay as long as the run, say)."""


class SimulationError(SfsmcError, RuntimeError):
    """A closed-loop run that diverged or produced non-finite values.

    ``result`` holds the run's samples before it diverged (a
    :class:`sfsmc.simulation.results.SimulationResult`), or None.
    """

    def __init__(self, *args: object, result: object = None) -> None:
        super().__init__(*args)
        self.result = result


class CampaignError(SfsmcError, RuntimeError):
    """A campaign that cannot run: an unreachable scheduler, a chunk that keeps failing, a
    mismatched ``--resume``."""


class ViewerError(SfsmcError, RuntimeError):
    """The viewer's server could not be started or did not answer in time."""


class RunFileError(SfsmcError, ValueError):
    """A run directory's ``summary.json`` or trajectory that cannot be read: empty, truncated,
    corrupted, or holding a field of the wrong kind."""


# -- Ctrl-C that Python swallowed ---------------------------------------------------------------
# Python raises KeyboardInterrupt wherever the main thread is when SIGINT arrives; inside a
# finaliser (a weakref.finalize callback, a __del__) it is printed as "Exception ignored in ..."
# and dropped, and the run would go on to the end. The CLI's handler records every SIGINT here,
# and the loops and the writing of a run call check_interrupt() at safe points to raise it again.
_interrupted = False


def note_interrupt() -> None:
    """Record a SIGINT (called by the CLI's handler before it raises KeyboardInterrupt)."""
    global _interrupted
    _interrupted = True


def clear_interrupt() -> None:
    global _interrupted
    _interrupted = False


def check_interrupt() -> None:
    """Raise KeyboardInterrupt if a SIGINT was recorded (and perhaps swallowed) since the last
    :func:`clear_interrupt`."""
    if _interrupted:
        raise KeyboardInterrupt
