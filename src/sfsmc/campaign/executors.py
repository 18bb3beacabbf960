"""Where chunks run: a local pool of worker processes, any concurrent.futures.Executor, Dask."""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from ..exceptions import CampaignError, ScenarioError
from .chunks import CampaignContext, Chunk

#: How long to wait for a Dask scheduler [s].
CONNECT_TIMEOUT = 10.0
#: How many times a chunk whose worker died is run again.
MAX_RETRIES = 2


def parse_executor(executor: Any) -> tuple[str, Any]:
    """("local", None), ("dask-url", "tcp://HOST:PORT"), ("dask", client) or ("futures", ex)."""
    if isinstance(executor, str):
        if executor == "local":
            return "local", None
        if executor.startswith("dask://"):
            from urllib.parse import urlsplit

            parts = urlsplit(executor)
            try:
                port = parts.port
            except ValueError:
                port = None
            if not parts.hostname or port is None or parts.path not in ("", "/"):
                raise ScenarioError(
                    f"--executor {executor!r} is not a Dask scheduler address (dask://HOST:PORT)"
                )
            return "dask-url", f"tcp://{parts.hostname}:{port}"
        raise ScenarioError(f"--executor {executor!r} must be 'local' or dask://HOST:PORT")
    if type(executor).__module__.split(".")[0] == "distributed":
        return "dask", executor
    if isinstance(executor, concurrent.futures.Executor):
        return "futures", executor
    raise ScenarioError(
        f"executor {executor!r} is neither 'local', a dask:// address, a Dask Client nor a "
        "concurrent.futures.Executor"
    )


def connect_dask(address: str, timeout: float = CONNECT_TIMEOUT):
    """A ``dask.distributed.Client`` on the scheduler at ``address`` (tcp://HOST:PORT)."""
    try:
        from distributed import Client
    except ImportError:
        raise CampaignError(
            "the Dask executor needs dask[distributed]: pip install 'sfsmc[dask]'"
        ) from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as error:
        reason = " ".join(str(error).split()[:12])
        raise CampaignError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s ({reason})"
        ) from None


def _worker_main(connection) -> None:
    """A local worker: run (function, args) messages until told to stop (None) or orphaned."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    while True:
        try:
            message = connection.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        function, args = message
        try:
            reply = (True, function(*args))
        except Exception as error:
            reply = (False, f"{type(error).__name__}: {' '.join(str(error).split())}")
        connection.send(reply)


class LocalPool:
    """Worker processes (spawned, one chunk at a time each, over a pipe).

    Unlike :class:`concurrent.futures.ProcessPoolExecutor`, which breaks as a whole when one
    worker dies, a dead worker here is replaced and only the chunk it held is run again.
    """

    def __init__(self, workers: int) -> None:
        self._context = multiprocessing.get_context("spawn")
        self._workers = [self._spawn() for _ in range(workers)]

    def _spawn(self):
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_worker_main, args=(child,), daemon=True)
        process.start()
        child.close()
        return process, parent

    def run(
        self,
        function: Callable,
        context: CampaignContext,
        chunks: Sequence[Chunk],
        done: Callable[[Chunk, dict], None],
        retries: int = MAX_RETRIES,
    ) -> None:
        """Run every chunk; ``done(chunk, result)`` as each finishes (in the calling process)."""
        from multiprocessing.connection import wait

        queue, busy, deaths = deque(chunks), {}, {}
        while queue or busy:
            for slot in range(len(self._workers)):
                if slot not in busy and queue:
                    chunk = queue.popleft()
                    self._workers[slot][1].send((function, (context, chunk)))
                    busy[slot] = chunk
            handles = {}
            for slot in busy:
                process, connection = self._workers[slot]
                handles[connection] = handles[process.sentinel] = slot
            failure = None
            for slot in sorted({handles[h] for h in wait(list(handles))}):
                process, connection = self._workers[slot]
                try:
                    if not connection.poll():
                        raise EOFError
                    ok, payload = connection.recv()
                except (EOFError, OSError):
                    chunk = busy.pop(slot)
                    process.join(5)
                    connection.close()
                    deaths[chunk.index] = deaths.get(chunk.index, 0) + 1
                    self._workers[slot] = self._spawn()
                    if deaths[chunk.index] > retries:
                        failure = (
                            f"chunk {chunk.index}: its worker died {deaths[chunk.index]} times "
                            f"(last exit code {process.exitcode}); finished chunks are kept"
                        )
                    else:
                        queue.appendleft(chunk)
                    continue
                chunk = busy.pop(slot)
                if ok:
                    done(chunk, payload)
                else:
                    failure = f"chunk {chunk.index} failed in its worker: {payload}"
            if failure is not None:  # raised once every finished chunk is written
                raise CampaignError(failure)

    def close(self) -> None:
        for _, connection in self._workers:
            with contextlib.suppress(OSError, ValueError):
                connection.send(None)
        for process, connection in self._workers:
            process.join(5)
            if process.is_alive():
                process.terminate()
                process.join(5)
            connection.close()


def _run_futures(executor, function, context, chunks, done, retries) -> None:
    """Any concurrent.futures.Executor; a chunk that raises is submitted again."""
    pending = {executor.submit(function, context, c): c for c in chunks}
    failures: dict[int, int] = {}
    while pending:
        finished, _ = concurrent.futures.wait(
            pending, return_when=concurrent.futures.FIRST_COMPLETED
        )
        # successes first, so a failure never loses a result that had already finished
        for future in sorted(finished, key=lambda f: f.exception() is not None):
            chunk = pending.pop(future)
            try:
                result = future.result()
            except concurrent.futures.BrokenExecutor:
                raise CampaignError(
                    f"the executor broke while running chunk {chunk.index} (a worker died); "
                    "finished chunks are kept: run again with resume"
                ) from None
            except Exception as error:
                failures[chunk.index] = failures.get(chunk.index, 0) + 1
                if failures[chunk.index] > retries:
                    raise CampaignError(f"chunk {chunk.index} failed: {error}") from None
                pending[executor.submit(function, context, chunk)] = chunk
                continue
            done(chunk, result)


def _run_dask(client, function, context, chunks, done, retries) -> None:
    """A Dask cluster: the scheduler reruns the tasks of a worker that died; a task that still
    fails is submitted again up to ``retries`` times."""
    from distributed import as_completed

    pending = {client.submit(function, context, c, pure=False): c for c in chunks}
    failures: dict[int, int] = {}
    stream = as_completed(list(pending))
    for future in stream:
        chunk = pending.pop(future)
        try:
            result = future.result()
        except Exception as error:
            failures[chunk.index] = failures.get(chunk.index, 0) + 1
            if failures[chunk.index] > retries:
                raise CampaignError(
                    f"chunk {chunk.index} failed on the Dask cluster: "
                    f"{type(error).__name__}: {' '.join(str(error).split())}"
                ) from None
            again = client.submit(function, context, chunk, pure=False)
            pending[again] = chunk
            stream.add(again)
            continue
        done(chunk, result)
