"""``armctl view``: a live page of the arm in the browser, on viser (the optional ``view`` extra).

``session`` holds the arm's state and runs its moves (no browser code); ``follow`` is the same
state read from another armctl process's telemetry, read-only, when that process holds the port;
``geometry`` turns a pose into points to draw; ``server`` is the viser page. Nothing here is
imported by the rest of armctl: only the ``view`` command loads it, so viser stays optional.
"""

# lazy imports: viser is the optional [view] extra (+340 ms CPU) and the view's server,
# session, follower and shared bus load numpy or the simulated bus (+71..188 ms CPU): every
# armctl.view submodule's import runs this package; require_viser says how to install viser
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

from typing import TYPE_CHECKING

from armctl.errors import ArmError

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.view.channel import Follower
    from armctl.view.follow import FollowSession
    from armctl.view.server import ViewServer
    from armctl.view.session import ViewSession


def require_viser() -> None:
    """viser, or a one-line error saying how to install it."""
    try:
        import viser  # noqa: F401
    except ImportError:
        raise ArmError("armctl view needs viser",
                       hint="pip install 'armctl[view]'") from None


def start(arm: Arm, *, host: str = "127.0.0.1", port: int = 8080,
          token: str | None = None, poll_hz: float = 10.0,
          share: bool = False) -> tuple[ViewSession, ViewServer]:
    """Start polling ``arm`` (already open) and serving the page. Every session has a token,
    on loopback too (a fresh one unless given: ``server.token``; see ``armctl.view.access``).
    ``share``: also serve the (simulated) bus on a pty for other commands
    (``server.shared.path``; see ``armctl.view.share``)."""
    from armctl.view.server import ViewServer
    from armctl.view.session import ViewSession
    from armctl.view.share import SharedBus

    require_viser()
    shared = None
    if share:
        shared = SharedBus(arm.bus)
    session = ViewSession(arm, poll_hz=poll_hz)
    if shared is not None:
        session.busy = shared.busy
    session.start()
    try:
        server = ViewServer(session, host=host, port=port, token=token)
    except BaseException:
        session.close()
        if shared is not None:
            shared.close()
        raise
    server.shared = shared
    return session, server


def start_following(arm: Arm, follower: Follower, *, host: str = "127.0.0.1", port: int = 8080,
                    token: str | None = None, poll_hz: float = 10.0
                    ) -> tuple[FollowSession, ViewServer]:
    """Serve the page of ``arm`` (not opened: its port is another process's) from the
    telemetry ``follower`` reads, read-only (``armctl.view.follow``); its Stop, which asks the
    owner to stop, needs the token as a Move does."""
    from armctl.view.follow import FollowSession
    from armctl.view.server import ViewServer

    require_viser()
    session = FollowSession(arm, follower, poll_hz=poll_hz)
    session.start()
    try:
        server = ViewServer(session, host=host, port=port, token=token)
    except BaseException:
        session.close()
        raise
    return session, server
