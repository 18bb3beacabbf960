"""A process that draws a run's figures, made ready while the run computes.

matplotlib costs a command 0.5 to 1 s before its first figure (its modules, the font), and the
figures themselves are Python-bound and run on one core. A command that will write figures
(``sfsmc track``, ``compare``) starts a helper at its beginning with :func:`figure_helper`: a
process forked before the heavy imports, which imports matplotlib and loads the font on the
second core while the first designs and simulates. :func:`draw_figures` then hands it the
figure jobs (pickled: the plot functions and the run's arrays) and waits; the helper draws them,
half in a process of its own (:func:`sfsmc.cases.figures.draw`), into the run's staging folder.

Nothing is lost or half-written: the helper writes only the files of the jobs it is given, in
the folder it is given, and the caller waits for its answer; a helper that failed or died is
replaced by drawing here (the same files, written again); an interrupt while it draws kills it
and every process it started (its own process group) before the caller's cleanup removes the
staging folder. Without ``fork`` (not Linux) or with one core, nothing is started and figures
are drawn as :func:`sfsmc.cases.figures.draw` draws them.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Callable, Iterator, Sequence

#: The helper of this process, while a :func:`figure_helper` block runs.
_HELPER: _Helper | None = None


class _Helper:
    """The forked helper: its pid (also its process group) and our end of its pipe."""

    def __init__(self) -> None:
        from multiprocessing import Pipe

        ours, theirs = Pipe()
        pid = os.fork()
        if pid == 0:
            ours.close()
            _serve(theirs)  # never returns
        theirs.close()
        self.pid, self.connection, self.usable = pid, ours, True

    def draw(
        self, jobs: list[Callable[[], object]], meanwhile: Sequence[Callable[[], object]]
    ) -> bool:
        """Have the helper run ``jobs`` while this process runs ``meanwhile``; whether it did
        (False: draw them here instead). An error of a ``meanwhile`` job, or an interrupt,
        kills the helper and its children, then propagates."""
        try:
            self.connection.send(jobs)
        except Exception:  # a job that does not pickle, a helper gone: draw here
            self.kill()
            return False
        try:
            for job in meanwhile:
                job()
            answer = self.connection.recv()
        except EOFError:  # the helper died: draw here
            self.kill()
            return False
        except BaseException:
            self.kill()
            raise
        self.usable = answer is None
        return self.usable

    def stop(self) -> None:
        """End the helper (idle, or still getting ready): killed with its children."""
        self.kill()

    def kill(self) -> None:
        self.usable = False
        with contextlib.suppress(OSError):
            self.connection.close()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(self.pid, 0)
        deadline = time.monotonic() + 2.0  # its own child, if it had one, is gone too
        while time.monotonic() < deadline:
            try:
                os.killpg(self.pid, 0)
            except (ProcessLookupError, PermissionError):
                return
            time.sleep(0.005)


def _serve(connection) -> None:
    """The helper's life: get ready to draw, then draw what it is sent until told to stop."""
    status = 1
    try:
        os.setpgid(0, 0)  # its own group: killed as one, children included
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller handles Ctrl-C and kills it
        from ..simulation.results import SimulationResult  # noqa: F401 - what it unpickles
        from . import figures

        figures._prepare_matplotlib()
        while True:
            try:
                jobs = connection.recv()
            except EOFError:
                break
            if jobs is None:
                break
            try:
                figures.draw(jobs)
            except Exception as error:
                connection.send(f"{type(error).__name__}: {error}")
            else:
                connection.send(None)
        status = 0
    except BaseException:
        pass
    finally:
        os._exit(status)


@contextlib.contextmanager
def figure_helper() -> Iterator[None]:
    """Start a helper for the figures of this block's run (module docstring); end it after."""
    global _HELPER
    from .figures import _can_fork

    if _HELPER is not None or not _can_fork():
        yield
        return
    helper = _Helper()
    _HELPER = helper
    try:
        yield
    finally:
        _HELPER = None
        helper.stop()


def draw_figures(
    jobs: Sequence[Callable[[], object]], meanwhile: Sequence[Callable[[], object]] = ()
) -> None:
    """Draw figure jobs by this process's helper when one runs (while this process runs the
    ``meanwhile`` jobs: the run's other files), else here, shared out over two cores."""
    from .figures import draw

    jobs = list(jobs)
    helper = _HELPER
    if jobs and helper is not None and helper.usable:
        done = []
        if helper.draw(jobs, [lambda job=job: done.append(job()) for job in meanwhile]):
            return
        meanwhile = meanwhile[len(done) :]  # what the helper's failure left undone here too
    draw([*jobs, *meanwhile])
