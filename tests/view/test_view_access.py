"""Who may use the view (``armctl.view.access``): the view's own origin only, a token on loopback
too, decided from the addresses bound, and token guesses rate-limited per address and in all.
The websocket tests connect as an attacker would, with the ``websockets`` client."""

from __future__ import annotations

import contextlib
import gc
import ipaddress
import socket
import time
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.view.access import (
    COOLDOWN_S,
    GLOBAL_WRONG,
    Access,
    bound_addresses,
    is_loopback,
    page_host,
)
from tests.support.view import Served, needs_viser
from tests.view.ws_client import (
    closed_code,
    connect_as,
    gui_labels,
    send_camera,
    send_gui_update,
    wait_until,
)

PORT = 8111
LOOP = [ipaddress.ip_address("127.0.0.1")]
TOKEN = "t0ken-of-this-session"


def access(host: str = "127.0.0.1", addresses: Any = None, **kw: Any) -> Access:
    return Access(TOKEN, host=host, port=PORT, addresses=LOOP if addresses is None else addresses,
                  **kw)


# ---------------------------------------------------------------------- origins
@pytest.mark.parametrize("origin", [f"http://127.0.0.1:{PORT}", f"http://localhost:{PORT}",
                                    f"http://LOCALHOST:{PORT}"])
def test_the_views_own_origin_is_let_in(origin: str) -> None:
    assert access().origin_refusal(origin) is None


@pytest.mark.parametrize("origin", [
    None, "", "null",  # no page, or an opaque one (file://, a sandboxed frame)
    "http://evil.example", f"http://evil.example:{PORT}",  # another site (or DNS rebinding)
    f"http://localhost.evil.example:{PORT}", f"http://127.0.0.1.nip.io:{PORT}",
    f"http://127.0.0.1:{PORT + 1}", "http://127.0.0.1",  # another port's page on this machine
    f"https://127.0.0.1:{PORT}", f"file://127.0.0.1:{PORT}", f"ws://127.0.0.1:{PORT}",
    f"http://[::1]:{PORT}",  # not bound
    f"http://192.0.2.7:{PORT}",  # not ours
    f"http://127.0.0.1:{PORT}/x", "http://127.0.0.1:99999", "http://[zz]:8111", "\x1b[2J",
])
def test_any_other_origin_is_refused(origin: str | None) -> None:
    why = access().origin_refusal(origin)
    assert why is not None
    assert "\x1b" not in why and len(why) < 160


@settings(max_examples=200, deadline=None)
@given(name=st.from_regex(r"\A[a-z0-9][a-z0-9-]{0,20}(\.[a-z0-9-]{1,12}){0,3}\Z"),
       port=st.integers(0, 65535), scheme=st.sampled_from(["http", "https"]))
def test_no_other_name_passes_for_the_views(name: str, port: int, scheme: str) -> None:
    """Any host name but the view's own (``localhost`` on a loopback bind) is another site."""
    ok = access().origin_refusal(f"{scheme}://{name}:{port}") is None
    assert ok == (name == "localhost" and port == PORT and scheme == "http")


def test_on_a_wildcard_bind_this_machines_names_and_addresses_are_the_view() -> None:
    a = access("0.0.0.0", [ipaddress.ip_address("0.0.0.0")])
    assert not a.loopback
    assert a.origin_refusal(f"http://127.0.0.1:{PORT}") is None
    assert a.origin_refusal(f"http://{socket.gethostname()}:{PORT}") is None
    assert a.origin_refusal(f"http://192.0.2.7:{PORT}") is not None  # TEST-NET: not this host
    assert a.origin_refusal(f"http://evil.example:{PORT}") is not None


# ---------------------------------------------------------------------- bound, not said
def test_loopback_is_what_is_bound_not_the_string() -> None:
    every = bound_addresses("", PORT)
    assert any(ip.is_unspecified for ip in every)  # "" is every interface (asyncio's reading)
    assert not is_loopback(every)
    assert page_host("", every) == socket.gethostname()  # never "http://:8111/"
    assert is_loopback(bound_addresses("127.0.0.1", PORT))
    assert is_loopback(bound_addresses("localhost", PORT))
    assert not is_loopback(bound_addresses("0.0.0.0", PORT))
    assert not is_loopback([])  # unresolvable: not loopback
    assert page_host("::1", [ipaddress.ip_address("::1")]) == "[::1]"


# ---------------------------------------------------------------------- guessing
class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_a_wrong_token_costs_that_address_a_second() -> None:
    clock = Clock()
    a = access(clock=clock)
    assert a.check("guess", "10.0.0.1") is False
    # within the cooldown even the right token is not compared (else a guess would be told apart)
    assert a.check(TOKEN, "10.0.0.1") is None
    assert a.check(TOKEN, "10.0.0.2") is True  # another address: its own count
    clock.t += COOLDOWN_S
    assert a.check(TOKEN, "10.0.0.1") is True
    assert a.check(TOKEN, "10.0.0.1") is True  # the right one starts no cooldown


def test_guesses_from_many_addresses_are_bounded_in_all() -> None:
    clock = Clock()
    a = access(clock=clock)
    results = [a.check(f"guess{k}", f"10.0.{k // 256}.{k % 256}") for k in range(1000)]
    assert results.count(False) == GLOBAL_WRONG  # compared; the rest were not even looked at
    assert set(results[GLOBAL_WRONG:]) == {None}
    assert a.check(TOKEN, "10.9.9.9") is None
    clock.t += 1.0
    assert a.check(TOKEN, "10.9.9.9") is True


def test_the_addresses_remembered_are_bounded() -> None:
    from armctl.view.access import MAX_ADDRESSES

    clock = Clock()
    a = access(clock=clock)
    for k in range(3 * MAX_ADDRESSES // GLOBAL_WRONG):
        for j in range(GLOBAL_WRONG):
            a.check("guess", f"a{k}-{j}")
        clock.t += 1.0
    assert a.remembered() <= MAX_ADDRESSES


# ---------------------------------------------------------------------- the server
@needs_viser
def test_a_foreign_origin_is_closed_before_it_can_do_anything(served: Served) -> None:
    from websockets.exceptions import ConnectionClosed

    port = served.server.port
    served.wire.clear_trace()
    before = set(served.server.server.get_clients())
    for origin in ("http://evil.example", f"http://evil.example:{port}", "null", None,
                   f"http://127.0.0.1:{port + 1}"):
        ws = connect_as(port, origin, f"/?token={served.server.token}")  # even with the token
        try:
            with contextlib.suppress(ConnectionClosed):  # closed already, as it should be
                send_camera(ws)  # and then, as a page would, its camera: never read as one
            assert closed_code(ws) == 1008, origin
        finally:
            ws.close()
    time.sleep(0.5)
    assert set(served.server.server.get_clients()) == before  # none became a client
    assert not any(served.server.authorised(c) for c in range(64))
    assert served.wire.goal_writes() == []


@needs_viser
def test_the_own_origin_needs_the_token_for_controls(served: Served) -> None:
    server = served.server
    port = server.port
    own = f"http://127.0.0.1:{port}"
    bare = connect_as(port, own)  # the page without the token: read only
    linked = connect_as(port, own, f"/?token={server.token}")  # the printed URL
    wrong = connect_as(port, f"http://localhost:{port}", "/?token=not-the-token")
    try:
        for ws in (bare, linked, wrong):
            send_camera(ws)
        clients = server.server.get_clients
        assert wait_until(lambda: len(clients()) == 3), clients()
        assert wait_until(lambda: sum(server.authorised(c) for c in clients()) == 1)
        time.sleep(0.5)
        assert sum(server.authorised(c) for c in server.server.get_clients()) == 1
        assert closed_code(bare, timeout=0.5) is None  # open: it may look, not move
    finally:
        for ws in (bare, linked, wrong):
            ws.close()


@needs_viser
def test_junk_frames_are_one_short_line_not_a_traceback(served: Served,
                                                        caplog: pytest.LogCaptureFixture) -> None:
    port = served.server.port
    caplog.set_level("WARNING")
    for junk in (b"junk", b"\xc1" * 1000, b"\x81\xa4type\xa3Bad", "text frame"):
        for _ in range(5):
            ws = connect_as(port, f"http://127.0.0.1:{port}")
            try:
                ws.send(junk)
                closed_code(ws, timeout=10)
            finally:
                ws.close()
    # well-formed, with junk inside: a property the page's Token field does not have
    ws = connect_as(port, f"http://127.0.0.1:{port}")
    try:
        send_camera(ws)
        token_field = gui_labels(ws, "Token")["Token"]
        for k in range(10):
            send_gui_update(ws, token_field, {f"no_such_property{k}": 1})
        time.sleep(1.0)
        gc.collect()  # asyncio reports a task's exception when the task is collected
    finally:
        ws.close()
    time.sleep(0.5)
    lines = [r for r in caplog.records if r.name.startswith(("websockets", "asyncio"))]
    dropped = [r for r in lines if "dropped a websocket connection" in r.getMessage()]
    ignored = [r for r in lines if "ignored a message it could not handle" in r.getMessage()]
    assert dropped and ignored, [r.getMessage() for r in lines]
    # rate-limited: one line each for 20 connections and 10 messages (two at a period's edge)
    assert len(dropped) <= 2 and len(ignored) <= 2 and len(lines) == len(dropped) + len(ignored)
    for r in lines:
        assert r.exc_info is None and r.exc_text is None
        assert len(r.getMessage()) <= 200 and "\n" not in r.getMessage()
