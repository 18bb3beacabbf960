"""Where meshcat's commands go: a recording for the offline page, or our own server.

Each window stands in for meshcat's ``ViewerWindow``; :func:`_visualizer` puts a
``meshcat.Visualizer`` on one (it then starts no server of its own).
"""

from __future__ import annotations

from typing import Any


class _RecordingWindow:
    """A stand-in for meshcat's ViewerWindow that keeps the packed commands, in order."""

    web_url = ""

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command: Any) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower()))


class _ServerWindow:
    """A stand-in for meshcat's ViewerWindow talking to our :class:`MeshcatServer`."""

    def __init__(self, server: Any) -> None:
        self.server = server
        self.web_url = server.web_url

    def send(self, command: Any) -> None:
        import umsgpack

        data = command.lower()
        self.server.send(data["type"], data["path"], umsgpack.packb(data))


def _visualizer(window: Any):
    """A ``meshcat.Visualizer`` on ``window`` (it starts no server when given a window)."""
    import warnings

    with warnings.catch_warnings():  # meshcat imports pyzmq's deprecated zmq.eventloop.ioloop
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat

    return meshcat.Visualizer(window=window)
