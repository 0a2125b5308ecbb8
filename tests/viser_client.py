"""Shared by the server tests: a websocket client speaking viser's protocol by hand, as a browser (or a tampered
page) does: its GUI updates reach the server through viser's own handler and the callbacks' thread pool."""
from __future__ import annotations

import threading
import time

import msgspec
import viser
import websockets.sync.client

CONNECT_S = 10.0     # s, to connect and be counted as a client


class RawClient:
    """A connected viser client: send(type, **fields) any message; set(handle, **updates) a GUI update."""

    def __init__(self, app):
        self.ws = websockets.sync.client.connect(f"ws://127.0.0.1:{app.server.get_port()}",
                                                 subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
        self._stop = False
        self._reader = threading.Thread(target=self._drain, daemon=True)   # the server's scene and GUI messages
        self._reader.start()
        n = len(app.server.get_clients())
        # viser counts a client as connected at its first camera message, as a browser sends it on load
        self.send("ViewerCameraMessage", wxyz=[1.0, 0.0, 0.0, 0.0], position=[0.0, 0.0, 1e7], fov=0.8, near=1e4,
                  far=1e8, image_height=800, image_width=1280, look_at=[0.0, 0.0, 0.0], up_direction=[0.0, 0.0, 1.0])
        wait_for(lambda: len(app.server.get_clients()) > n, CONNECT_S)

    def _drain(self) -> None:
        try:
            while not self._stop:
                self.ws.recv()
        except Exception:   # noqa: BLE001 -- closed
            pass

    def send(self, type_name: str, **fields) -> None:
        self.ws.send(msgspec.msgpack.encode({"type": type_name, **fields}))

    def set(self, handle, **updates) -> None:
        self.send("GuiUpdateMessage", uuid=handle._impl.uuid, updates=updates)

    def close(self) -> None:
        self._stop = True
        self.ws.close()


def wait_for(cond, timeout: float = 10.0) -> bool:
    """Poll cond() until it holds; False after timeout seconds."""
    t_end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > t_end:
            return False
        time.sleep(0.01)
    return True
