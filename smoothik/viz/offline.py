"""A meshcat window without a server: records the scene and writes meshcat's static HTML.

``meshcat.Visualizer(window=OfflineWindow())`` takes the same drawing commands as a live
viewer.  Instead of sending them over ZeroMQ to ``meshcat-server``, :class:`OfflineWindow`
hands each one to an in-process copy of the server's scene tree (meshcat's own
``ZMQWebSocketBridge.handle_zmq``, without sockets), and :meth:`OfflineWindow.get_scene` asks
it for the static page, as ``Visualizer.static_html()`` asks the server: one self-contained
HTML file embedding meshcat's ``main.min.js`` (three.js) and every command as a base64
``data:`` URL, which any browser opens without a server or a network.
"""

from __future__ import annotations

from typing import Any

import umsgpack
from meshcat.servers.tree import SceneTree
from meshcat.servers.zmqserver import ZMQWebSocketBridge


class _Reply:
    """Stands for the server's ZeroMQ socket: keeps the last reply."""

    def __init__(self) -> None:
        self.last = b""

    def send(self, data: bytes) -> None:
        self.last = data


class _OfflineBridge(ZMQWebSocketBridge):
    """meshcat's server logic (scene tree, static HTML) with no socket and no web server."""

    def __init__(self) -> None:  # no super().__init__: it binds ports
        self.websocket_pool: set[Any] = set()
        self.tree = SceneTree()
        self.zmq_socket = _Reply()


class OfflineWindow:
    """A ``meshcat.visualizer.ViewerWindow`` stand-in that records instead of sending."""

    web_url = ""

    def __init__(self) -> None:
        self._bridge = _OfflineBridge()

    def send(self, command: Any) -> None:
        """Record one meshcat command (``SetObject``, ``SetTransform``, ...)."""
        data = command.lower()
        frames = [data["type"].encode("utf-8"), data["path"].encode("utf-8"),
                  umsgpack.packb(data)]
        self._bridge.handle_zmq(frames)
        reply = self._bridge.zmq_socket.last
        if reply != b"ok":
            raise RuntimeError(f"meshcat rejected {data['type']} at {data['path']}: {reply!r}")

    def get_scene(self) -> str:
        """meshcat's static HTML of everything recorded so far."""
        self._bridge.handle_zmq([b"get_scene"])
        return self._bridge.zmq_socket.last.decode("utf-8")

    def open(self) -> OfflineWindow:
        return self

    def wait(self) -> str:
        return "ok"
