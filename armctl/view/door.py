"""The view's door: each websocket's Origin checked as it opens, then the token, per connection.

``armctl.view.access`` has the rules; this module applies them to viser's connections. viser has
no authentication of its own and its public API does not show a connection's request, so this is
the one place armctl looks inside viser: its websocket server (``ViserServer._websock_server``, a
``viser.infra.WebsockServer``, whose public ``on_client_connect`` runs each connection's callbacks
in the event loop before the connection's first message is read) and that server's live
connections by id (``_live_connections``: websockets' ``ServerConnection``, whose public
``request`` has the Origin header and the URL's query, and ``remote_address`` the peer). Any change
there fails closed: a viser without that hook is refused at start, and a connection that cannot
be looked up is closed and gets no controls.

A connection from another origin is closed (1008) in that callback. A message it managed to send
before the close may still be read, but it is never let in: every control checks
``authorised``, and a page gets its controls (``on_unlocked``) only from here.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import urllib.parse
from collections.abc import Callable
from typing import Any

from armctl.errors import UnsupportedError
from armctl.view.access import Access, page_host
from armctl.view.quiet import RateLimited

log = logging.getLogger(__name__)
_limited = RateLimited(log)

TOKEN_KEY = "armctl-view-token"  # in the browser's localStorage (viser prefixes it)
STORAGE_WAIT_S = 20.0  # for the browser to say which token it kept


class Door:
    """Which of a viser server's connections came from the view's origin, and which of those
    gave the token."""

    def __init__(self, server: Any, access: Access, *, loopback: bool,
                 on_unlocked: Callable[[Any], None]) -> None:
        self.server = server
        self.access = access
        self.loopback = loopback
        self.on_unlocked = on_unlocked
        self._lock = threading.Lock()
        self._admitted: set[int] = set()  # connections from the view's own origin
        self._unlocked: set[int] = set()  # ... whose page gave the token

    def hook(self) -> None:
        """Have every new websocket screened, or refuse to serve (UnsupportedError)."""
        ws = getattr(self.server, "_websock_server", None)
        hook = getattr(ws, "on_client_connect", None)
        gone = getattr(ws, "on_client_disconnect", None)
        if not callable(hook) or not callable(gone) or not isinstance(
                getattr(ws, "_live_connections", None), dict):
            raise UnsupportedError(
                "this viser release hides its websocket server: armctl view cannot check "
                "where connections come from, so it will not serve the arm",
                hint="pip install 'viser>=1.0,<2'")
        hook(self._screen)
        gone(self._gone)

    # ------------------------------------------------------------------ state
    def admitted(self, client_id: int) -> bool:
        """Did this connection come from the view's own origin?"""
        with self._lock:
            return client_id in self._admitted

    def authorised(self, client_id: int | None) -> bool:
        """Did this connection (from the view's origin) give the token?"""
        with self._lock:
            return client_id is not None and client_id in self._unlocked

    def forget(self, client_id: int) -> None:
        with self._lock:
            self._admitted.discard(client_id)
            self._unlocked.discard(client_id)

    # ------------------------------------------------------------------ the websocket
    def _connection(self, client_id: int) -> Any:
        """websockets' ServerConnection of a client (None if it is gone, or hidden)."""
        ws = getattr(self.server, "_websock_server", None)
        conns = getattr(ws, "_live_connections", None)
        return conns.get(client_id) if isinstance(conns, dict) else None

    async def _screen(self, conn: Any) -> None:
        """Every websocket, before viser reads a message from it: the view's own origin only."""
        client_id = conn.client_id
        connection = self._connection(client_id)
        headers = getattr(getattr(connection, "request", None), "headers", None)
        origin = headers.get("Origin") if headers is not None else None
        why = (self.access.origin_refusal(origin) if headers is not None
               else "its request cannot be read")
        if why is None:
            with self._lock:
                self._admitted.add(client_id)
            return
        _limited.warning("origin", f"view: refused a websocket from {_peer(connection)}: {why}")
        if connection is not None:
            with contextlib.suppress(Exception):
                await connection.close(1008, "not this view's page")

    async def _gone(self, conn: Any) -> None:
        self.forget(conn.client_id)

    # ------------------------------------------------------------------ the token
    def let_in(self, client: Any) -> bool:
        """A page (viser's ClientHandle) that has just connected: True if it may have its
        controls now (the token in its URL, or kept by its browser); else it gets the read-only
        gate with a Token field (from the view's origin), or nothing (from another)."""
        if not self.admitted(client.client_id):
            return False  # closed already: nothing for it, not even a Token field
        if self._linked(client) or self._remembered(client):
            return True
        self._token_gate(client)
        return False

    def _unlock(self, client: Any, given: str) -> bool | None:
        """Let this client in if ``given`` is the token. None: not compared (too many wrong
        tokens just now, from its address or in all)."""
        ok = self.access.check(given, _peer(self._connection(client.client_id)))
        if ok:
            with self._lock:
                if client.client_id not in self._admitted:
                    return False
                self._unlocked.add(client.client_id)
        elif ok is False:
            _limited.warning("token", "view: a wrong token was given")
        return ok

    def _linked(self, client: Any) -> bool:
        """Did this connection come from the printed URL (the token in its websocket address)?"""
        connection = self._connection(client.client_id)
        path = str(getattr(getattr(connection, "request", None), "path", "") or "")
        given = urllib.parse.parse_qs(urllib.parse.urlsplit(path).query).get("token", [""])[0]
        return bool(given) and bool(self._unlock(client, given))

    def _remembered(self, client: Any) -> bool:
        """The token this browser kept from an earlier visit, if it is (still) the right one."""
        try:
            # patient: a page still loading in software rendering on a busy machine answers
            # in seconds (this waits in viser's callback thread, not in the event loop)
            given = client.local_storage.get_item(TOKEN_KEY, timeout=STORAGE_WAIT_S)
        except (RuntimeError, TimeoutError):  # storage blocked, or the page went away
            return False
        return given is not None and bool(self._unlock(client, str(given)))

    def _token_gate(self, client: Any) -> None:
        """A page without the token: the arm to look at, and a field to give the token in."""
        gui = client.gui
        where = "" if self.loopback else " served on the network and"
        note = gui.add_markdown(
            f"**Read only.** This view is{where} locked by its token: open the URL `armctl "
            "view` printed, or type the token it printed, then Unlock.", order=2)
        field = gui.add_text("Token", "", order=2.1, hint="printed by armctl view at start")
        button = gui.add_button("Unlock", order=2.2)

        def attempt(ev: Any) -> None:
            given = str(field.value).strip()
            ok = self._unlock(client, given)
            if ok is None:  # one try a second (per address, and a few a second in all)
                client.add_notification("Wait", "too many tries: wait a second, then Unlock",
                                        color="yellow", auto_close_seconds=3)
                return
            if not ok:
                client.add_notification("Refused", "wrong token: this page stays read only",
                                        color="red", auto_close_seconds=8)
                return
            client.local_storage.set_item(TOKEN_KEY, given)
            for handle in (note, field, button):
                handle.remove()
            self.on_unlocked(client)

        button.on_click(attempt)


def _peer(connection: Any) -> str:
    address = getattr(connection, "remote_address", None)
    if isinstance(address, tuple) and address:
        return str(address[0])
    return "?"


class ServedPage:
    """The addresses a view page is served on and who may control it, for a server that has set
    ``host``, ``port``, ``token``, ``access`` (``Access``) and ``door`` (``Door``): the single
    arm's view and the row of served arms print and check these the same way."""

    host: str
    port: int
    token: str
    access: Access
    door: Door

    @property
    def loopback(self) -> bool:
        """Bound to loopback addresses only (decided from what is bound, not from --host)."""
        return self.access.loopback

    @property
    def page_url(self) -> str:
        """The page without the token (read only until the token is typed into it)."""
        return f"http://{page_host(self.host, self.access.addresses)}:{self.port}/"

    @property
    def url(self) -> str:
        """What to open: the page, its websocket address carrying the token."""
        host = page_host(self.host, self.access.addresses)
        return f"{self.page_url}?websocket=ws://{host}:{self.port}/?token={self.token}"

    def authorised(self, client_id: int | None) -> bool:
        """May this connection move the arm? (only once its page gave the token, and only a
        connection from the view's own origin gets that far: ``Door``)"""
        return self.door.authorised(client_id)
