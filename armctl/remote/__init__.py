"""Arms on the network over Zenoh: ``armctl serve`` (``ArmServer``) and its client
(``connect``). Zenoh is the optional ``remote`` extra; nothing else of armctl imports this
package. See docs/remote.md."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from armctl.remote.client import RemoteArm

__all__ = ["connect"]


def connect(name: str, **kwargs: Any) -> RemoteArm:
    """The arm served as ``name`` (``armctl.remote.client.connect``)."""
    from armctl.remote.client import connect as _connect

    return _connect(name, **kwargs)
