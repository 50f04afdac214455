"""A websocket client that talks to the view as viser's page would, or as an attacker would:
any Origin, any path, the page's first message (its camera), and how the server closed it."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any


def connect_as(port: int, origin: str | None, path: str = "/") -> Any:
    import viser
    from websockets.sync.client import connect

    return connect(f"ws://127.0.0.1:{port}{path}", origin=origin,  # type: ignore[arg-type]
                   subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
                   open_timeout=30, close_timeout=5)


def send_camera(ws: Any) -> None:
    """What viser's page sends first (a client is "connected" from its first camera message)."""
    import msgspec
    from viser import _messages

    msg = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.5, 0.5, 0.5), fov=1.0, near=0.01, far=100.0,
        image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0))
    ws.send(msgspec.msgpack.encode(msg.as_serializable_dict()))


def closed_code(ws: Any, timeout: float = 30.0) -> int | None:
    from websockets.exceptions import ConnectionClosed

    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            ws.recv(timeout=max(0.1, deadline - time.monotonic()))
    except ConnectionClosed as exc:
        return exc.rcvd.code if exc.rcvd is not None else -1
    except TimeoutError:
        return None
    return None


def wait_until(pred: Any, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return False


def answer_storage(ws: Any, message: dict[str, Any]) -> bool:
    """Answer the server's localStorage read as a fresh browser's page does (nothing kept);
    True if ``message`` was that request. The view asks every page without the token in its
    URL which token its browser kept, and waits up to ``armctl.view.door.STORAGE_WAIT_S``
    (20 s) for the answer before giving it the Token field: a client that never answers
    made each test reading that field wait the whole 20 s."""
    import msgspec
    from viser import _messages

    if message.get("type") != _messages.LocalStorageGetItemRequestMessage.__name__:
        return False
    ws.send(msgspec.msgpack.encode(_messages.LocalStorageGetItemResponseMessage(
        value=None, error=None, request_uuid=str(message["request_uuid"])
    ).as_serializable_dict()))
    return True


def messages(ws: Any, timeout: float = 30.0) -> Iterator[dict[str, Any]]:
    """The messages the server sends this connection, one by one, for up to ``timeout`` s
    (viser's frames: two little-endian lengths, zstd'd msgpack); the server's localStorage read
    is answered on the way (``answer_storage``)."""
    import msgspec
    import zstandard

    unzip = zstandard.ZstdDecompressor()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            raw = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
        except TimeoutError:
            return
        size, packed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
        inner = msgspec.msgpack.decode(unzip.decompress(raw[16:16 + packed],
                                                        max_output_size=size))
        for m in inner["messages"]:
            if not answer_storage(ws, m):
                yield m


def gui_labels(ws: Any, wanted: str, timeout: float = 30.0) -> dict[str, str]:
    """{label: uuid} of the GUI elements the server sent this connection, read until one
    labelled ``wanted`` came."""
    out: dict[str, str] = {}
    for m in messages(ws, timeout):
        props = m.get("props")
        if isinstance(props, dict) and isinstance(props.get("label"), str):
            out[props["label"]] = str(m.get("uuid"))
        if wanted in out:
            break
    return out


def send_gui_update(ws: Any, uuid: str, updates: dict[str, Any]) -> None:
    import msgspec
    from viser import _messages

    ws.send(msgspec.msgpack.encode(
        _messages.GuiUpdateMessage(uuid=uuid, updates=updates).as_serializable_dict()))
