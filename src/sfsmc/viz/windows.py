"""Where meshcat's commands go: a recording for the offline page, or our own server.

Each window stands in for meshcat's ``ViewerWindow``; :func:`_visualizer` puts a
``meshcat.Visualizer`` on one (it then starts no server of its own).
"""

from __future__ import annotations

from typing import Any


class _RecordingWindow:
    """A stand-in for meshcat's ViewerWindow that keeps the packed commands, in order.

    The commands are for the offline page: Collada meshes are packed
    (:func:`~sfsmc.viz.compact.compact_command`) and meshes may be shared
    (:class:`~sfsmc.viz.compact.ShareMesh`), which the page's script undoes.
    """

    web_url = ""
    shares_meshes = True

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command: Any) -> None:
        import umsgpack

        from .compact import compact_command

        self.commands.append(umsgpack.packb(compact_command(command.lower())))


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
