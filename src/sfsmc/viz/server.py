"""A Meshcat server of our own: loopback only, and never outliving the process that started it.

Meshcat's ``meshcat.servers.zmqserver`` (what ``meshcat.Visualizer()`` starts) listens for
HTTP and websockets on every interface while printing a 127.0.0.1 URL, and it is stopped only
by an ``atexit`` hook of the parent, so a parent killed by SIGTERM or SIGKILL leaves it
running with its ports; a client connecting to a zmq URL with nothing behind it blocks forever.
This module replaces it:

- :class:`MeshcatServer` (the parent's side) runs this file as a script (``python -P``: the
  script's folder, which holds ``html.py``, must not shadow the standard library's ``html``
  that tornado imports; importing ``sfsmc`` instead would cost a second) with a pipe on its
  stdin, reads the two URLs it prints (with a deadline), and talks to it over a
  ZeroMQ REQ socket whose sends and receives time out.
- The child (:func:`main`) binds its HTTP/websocket port and its ZeroMQ port on 127.0.0.1
  only, and exits as soon as its stdin reaches end of file (the kernel closes the pipe when
  the parent dies, however it dies) or its parent pid changes (checked every 0.2 s, in case
  the pipe leaked into a forked grandchild). SIGINT is ignored: Ctrl-C in a terminal reaches
  the whole process group, and the parent decides when the server stops.

The child speaks Meshcat's protocol (multipart ``[command, path, msgpack]`` requests, the
viewer's own ``index.html`` and ``main.min.js`` served under ``/static/``), keeps the scene,
and replays it to every browser that connects, the animation last (Meshcat's server replays
the animation first, so a page opened after ``set_animation`` animates stale objects).
"""

from __future__ import annotations

import os
import selectors
import subprocess
import sys
import tempfile
import time
import weakref
from pathlib import Path
from typing import Any

try:
    from ..exceptions import ViewerError
except ImportError:  # run as a script (the child): importing sfsmc would cost a second

    class ViewerError(RuntimeError):  # type: ignore[no-redef]
        """Stands in for sfsmc's ViewerError in the child process."""


#: Seconds to wait for the server to start, and for any request to be answered.
DEFAULT_TIMEOUT = 10.0

#: Address every socket of the server binds to.
HOST = "127.0.0.1"

#: Meshcat commands the server stores and forwards to browsers.
SCENE_COMMANDS = ("set_object", "set_transform", "set_property", "delete", "set_animation")


class MeshcatServer:
    """A running ``sfsmc.viz.server`` child process and a ZeroMQ client to it.

    Use as a context manager, or call :meth:`close`; it is also closed when garbage collected
    and at interpreter exit, and it exits by itself when this process dies.

    Attributes:
        web_url: The page to open, ``http://127.0.0.1:PORT/static/``.
        zmq_url: Where commands go, ``tcp://127.0.0.1:PORT``.
        process: The child process.
    """

    def __init__(
        self, *, timeout: float = DEFAULT_TIMEOUT, port: int = 0, start_timeout: float | None = None
    ) -> None:
        """Start the server.

        Args:
            timeout: Deadline for every request, and for the start unless ``start_timeout`` [s].
            port: HTTP port to listen on (0: any free port).
            start_timeout: Deadline for the child to print its URLs [s] (default ``timeout``).

        Raises:
            ViewerError: The child exited, printed nothing in time, or did not answer.
        """
        import zmq

        self.timeout = timeout
        self.start_timeout = timeout if start_timeout is None else start_timeout
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 - the child's stderr, closed in close()
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-P", __file__, "--parent", str(os.getpid())]
            + (["--port", str(port)] if port else []),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
        )
        self._finalizer = weakref.finalize(self, _stop, self.process, None)
        try:
            urls = self._read_urls()
        except BaseException:
            self.close()
            raise
        self.web_url, self.zmq_url = urls["web_url"], urls["zmq_url"]
        self._context = zmq.Context()
        self._socket = self._connect()
        self._finalizer.detach()
        self._finalizer = weakref.finalize(self, _stop, self.process, self._context)
        if self.request(b"url").decode() != self.web_url:
            self.close()
            raise ViewerError(f"the viewer server at {self.zmq_url} answered with another URL")

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def port(self) -> int:
        """The HTTP/websocket port."""
        return int(self.web_url.split(":")[2].split("/")[0])

    def _read_urls(self) -> dict[str, str]:
        urls: dict[str, str] = {}
        deadline = time.monotonic() + self.start_timeout
        buffer = b""
        with selectors.DefaultSelector() as selector:
            selector.register(self.process.stdout, selectors.EVENT_READ)
            while len(urls) < 2:
                left = deadline - time.monotonic()
                if left <= 0 or not selector.select(left):
                    raise ViewerError(
                        f"the viewer server printed no URL in {self.start_timeout:g} s"
                    )
                chunk = os.read(self.process.stdout.fileno(), 4096)
                if not chunk:
                    raise ViewerError(f"the viewer server exited: {self._last_log_line()}")
                buffer += chunk
                *lines, buffer = buffer.split(b"\n")
                for line in lines:
                    key, _, value = line.decode().strip().partition("=")
                    if key in ("web_url", "zmq_url"):
                        urls[key] = value
        return urls

    def _last_log_line(self) -> str:
        self.process.wait(timeout=self.timeout)
        self._log.seek(0)
        lines = self._log.read().decode("utf-8", "replace").strip().splitlines()
        return lines[-1] if lines else f"exit status {self.process.returncode}"

    def _connect(self):
        import zmq

        socket = self._context.socket(zmq.REQ)
        milliseconds = int(self.timeout * 1000)
        socket.setsockopt(zmq.LINGER, 0)
        socket.setsockopt(zmq.RCVTIMEO, milliseconds)
        socket.setsockopt(zmq.SNDTIMEO, milliseconds)
        socket.connect(self.zmq_url)
        return socket

    def request(self, *frames: bytes) -> bytes:
        """Send one multipart request and return the answer.

        Raises:
            ViewerError: No answer within :attr:`timeout` (the server is closed then).
        """
        import zmq

        if self.process.poll() is not None:
            raise ViewerError(f"the viewer server is not running (pid {self.pid})")
        try:
            self._socket.send_multipart(list(frames))
            return self._socket.recv()
        except zmq.error.Again:
            self.process.kill()  # unresponsive: no point in asking it to stop
            self.close()
            raise ViewerError(
                f"the viewer server at {self.zmq_url} did not answer in {self.timeout:g} s"
            ) from None

    def send(self, command: str, path: str, payload: bytes) -> None:
        """Forward one Meshcat command (msgpack ``payload``) to the scene and the browsers."""
        answer = self.request(command.encode(), path.encode(), payload)
        if answer != b"ok":
            raise ViewerError(f"the viewer server refused {command} {path}: {answer.decode()}")

    def browsers(self) -> int:
        """How many browser pages are connected."""
        return int(self.request(b"clients"))

    def close(self) -> None:
        """Stop the server (idempotent) and wait for it to exit."""
        self._finalizer()
        self._log.close()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "running" if self.process.poll() is None else "stopped"
        return f"MeshcatServer(pid={self.pid}, {getattr(self, 'web_url', '?')}, {state})"


def _stop(process: subprocess.Popen, context: Any) -> None:
    """Close the pipe (the child exits on EOF), then make sure it has gone."""
    if context is not None:
        context.destroy(linger=0)
    for stream in (process.stdin, process.stdout):
        if stream is not None:
            stream.close()
    try:
        process.wait(timeout=2.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


# -- the child process -----------------------------------------------------------------------
class _Scene:
    """The scene as the browsers should see it: latest object, transform, properties per path."""

    def __init__(self) -> None:
        self.nodes: dict[tuple[str, ...], dict[str, Any]] = {}
        self.animation: bytes | None = None

    def apply(self, command: str, path: tuple[str, ...], payload: bytes) -> None:
        if command == "set_animation":
            self.animation = payload
            return
        if command == "delete":
            if not path:
                self.nodes.clear()
                self.animation = None
            for key in [k for k in self.nodes if k[: len(path)] == path]:
                del self.nodes[key]
            return
        node = self.nodes.setdefault(path, {"object": None, "transform": None, "properties": []})
        if command == "set_object":
            node["object"], node["properties"] = payload, []
        elif command == "set_transform":
            node["transform"] = payload
        else:
            node["properties"].append(payload)

    def replay(self) -> list[bytes]:
        """Every stored message, parents before children, the animation last."""
        messages = []
        for key in sorted(self.nodes, key=len):
            node = self.nodes[key]
            if node["object"] is not None:
                messages.append(node["object"])
            messages.extend(node["properties"])
            if node["transform"] is not None:
                messages.append(node["transform"])
        if self.animation is not None:
            messages.append(self.animation)
        return messages


def _watch_parent(parent: int) -> None:
    """Exit this process when stdin closes or the parent pid changes."""
    import threading

    def on_eof() -> None:
        try:
            while os.read(sys.stdin.fileno(), 4096):
                pass
        finally:
            os._exit(0)

    def on_orphan() -> None:
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(0)

    threading.Thread(target=on_eof, daemon=True).start()
    threading.Thread(target=on_orphan, daemon=True).start()


def serve(parent: int, port: int = 0) -> None:
    """Run the server until the parent goes away (the child's main loop)."""
    import signal

    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    import tornado.web
    import tornado.websocket
    import zmq
    from zmq.eventloop.zmqstream import ZMQStream

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _watch_parent(parent)
    if os.getppid() != parent:  # the parent died before the watchers started
        os._exit(0)

    import importlib.util

    spec = importlib.util.find_spec("meshcat")  # its path only: importing it pulls IPython
    static = Path(spec.origin).parent / "viewer" / "dist"
    scene = _Scene()
    browsers: set[tornado.websocket.WebSocketHandler] = set()

    class Socket(tornado.websocket.WebSocketHandler):
        def open(self) -> None:
            browsers.add(self)
            for message in scene.replay():
                self.write_message(message, binary=True)

        def on_close(self) -> None:
            browsers.discard(self)

        def on_message(self, message: str | bytes) -> None:  # images are not supported
            pass

    class Static(tornado.web.StaticFileHandler):
        def set_extra_headers(self, path: str) -> None:
            self.set_header("Cache-Control", "no-store")

    app = tornado.web.Application(
        [
            (r"/static/(.*)", Static, {"path": str(static), "default_filename": "index.html"}),
            (r"/", Socket),
        ]
    )
    sockets = tornado.netutil.bind_sockets(port, address=HOST)
    http = tornado.httpserver.HTTPServer(app)
    http.add_sockets(sockets)
    web_port = sockets[0].getsockname()[1]
    web_url = f"http://{HOST}:{web_port}/static/"

    context = zmq.Context()
    replier = context.socket(zmq.REP)
    replier.setsockopt(zmq.LINGER, 0)
    replier.bind(f"tcp://{HOST}:*")
    zmq_url = replier.getsockopt_string(zmq.LAST_ENDPOINT)
    stream = ZMQStream(replier)

    def handle(frames: list[bytes]) -> None:
        command = frames[0].decode()
        if command == "url":
            stream.send(web_url.encode())
        elif command == "clients":
            stream.send(str(len(browsers)).encode())
        elif command in SCENE_COMMANDS and len(frames) == 3:
            path = tuple(p for p in frames[1].decode().split("/") if p)
            scene.apply(command, path, frames[2])
            for browser in list(browsers):
                browser.write_message(frames[2], binary=True)
            stream.send(b"ok")
        else:
            stream.send(f"error: unknown command {command!r}".encode())

    stream.on_recv(handle)
    print(f"zmq_url={zmq_url}", flush=True)
    print(f"web_url={web_url}", flush=True)
    tornado.ioloop.IOLoop.current().start()


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description="sfsmc's loopback-only Meshcat server")
    parser.add_argument("--parent", type=int, required=True, help="exit when this pid dies")
    parser.add_argument("--port", type=int, default=0, help="HTTP port (default: any free)")
    args = parser.parse_args(argv)
    serve(args.parent, args.port)


if __name__ == "__main__":
    main()
