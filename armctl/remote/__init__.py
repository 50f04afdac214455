"""Arms on the network over Zenoh: ``armctl serve`` (``ArmServer``) and its client
(``connect``). Zenoh is the optional ``remote`` extra; nothing else of armctl imports this
package. See docs/remote.md."""

# lazy imports: the client needs msgspec, the optional [remote] extra (+58 ms CPU): this
# package imports without it and require_remote says how to install it
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from armctl.errors import ArmError

if TYPE_CHECKING:
    from armctl.remote.client import RemoteArm

__all__ = ["connect", "require_remote"]

INSTALL_HINT = "pip install 'armctl[remote]'"


def require_remote() -> None:
    """eclipse-zenoh and msgspec, or a one-line error saying how to install them (before
    anything is opened: a missing extra changes nothing on the bus)."""
    for module, package in (("zenoh", "eclipse-zenoh"), ("msgspec", "msgspec")):
        try:
            __import__(module)
        except ImportError:
            raise ArmError(f"arms on the network need {package}", hint=INSTALL_HINT) from None


def connect(name: str, **kwargs: Any) -> RemoteArm:
    """The arm served as ``name`` (``armctl.remote.client.connect``)."""
    require_remote()
    from armctl.remote.client import connect as _connect

    return _connect(name, **kwargs)
