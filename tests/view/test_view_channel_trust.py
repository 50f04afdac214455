"""What the telemetry channel says is checked before it is shown: a stop's ``by`` and the owner's
command line are plain text (no terminal escapes, no markup on the page); a sample from any
process but the owner never reaches the follower (the link is Zenoh on the owner's Unix socket:
the follower connects to it alone, and a peer does not pass on a third session's samples);
positions off the arm's ranges, or stamped in the future, are never drawn as live; and the page
says the pose is the channel's."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from armctl.telemetry import Publisher, TelemetryError, plain_text
from armctl.view.channel import Follower
from tests.support.view import SO101, needs_viser
from tests.support.view_follow import short_dir

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="Unix sockets and modes")
pytest.importorskip("zenoh", reason="following needs eclipse-zenoh: pip install 'armctl[view]'")
PORT = "/dev/ttyARMCTLTRUST0"
NASTY = "\x1b]0;owned\x07\x1b[2J\x1b[31mevil\r\nfake line\u202e\x00"


@pytest.fixture
def stops(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Publisher, list[str]]]:
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(short_dir(tmp_path)))
    asked: list[str] = []
    pub = Publisher(PORT, on_stop=asked.append)
    yield pub, asked
    pub.close()


def _wait(pred: Any, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return False


def _plain(text: str) -> bool:
    return all(c.isprintable() for c in text)


def test_plain_text_keeps_no_control_character() -> None:
    out = plain_text(NASTY * 50, 60)
    assert _plain(out) and len(out) <= 60 and "\x1b" not in out
    assert plain_text("armctl view", 60) == "armctl view"


def _followed(pub: Publisher) -> Follower:
    f = Follower(PORT)
    assert _wait(lambda: (f.read(), pub.following)[1])  # rang, then connected
    return f


def test_the_stop_requests_by_is_printed_plain(stops: tuple[Publisher, list[str]]) -> None:
    pub, asked = stops
    f = _followed(pub)
    f.request_stop(f.read(), by=NASTY + "x" * 500)
    assert _wait(lambda: asked)
    (who,) = asked
    assert _plain(who) and "\x1b" not in who and "\n" not in who and "\r" not in who
    assert who.endswith(f"(pid {os.getpid()})") and len(who) < 90
    f.close()


FORGER = """
import json, sys, time, zenoh
from armctl.telemetry import link_config
endpoint, key, doc = sys.argv[1:4]
z = zenoh.open(link_config(zenoh, connect=[endpoint]))
print("connected", flush=True)
end = time.monotonic() + float(sys.argv[4])
while time.monotonic() < end:
    d = json.loads(doc)
    d["t"] = d["reads"]["present_position"]["t"] = time.monotonic()
    z.put(key, json.dumps(d))
    time.sleep(0.01)
z.close()
"""


def test_a_sample_from_another_process_is_not_the_owners(stops: tuple[Publisher, list[str]]
                                                         ) -> None:
    """Same user, right session, forged positions, published on the owner's key from another
    Zenoh session connected to the owner's socket: the follower never gets them (it is
    connected to the owner alone, which does not pass them on); the owner's own values come."""
    pub, _ = stops
    f = _followed(pub)
    r = f.read()
    forged = json.dumps({"v": 1, "pid": r.pid, "session": r.session, "t": 0.0,
                         "reads": {"present_position": {"t": 0.0, "values": {"1": 1234}}}})
    forger = subprocess.Popen(
        [sys.executable, "-c", FORGER, f"unixsock-stream/{pub.endpoint_path}", pub.key, forged,
         "1.5"], stdout=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    try:
        assert forger.stdout is not None and forger.stdout.readline().strip() == "connected"
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:  # the forger publishes 100 times a second meanwhile
            got = f.read().stamped("reads", "present_position")
            assert got is None or got[1] != {1: 1234}, "a forged sample was taken"
            time.sleep(0.02)
    finally:
        forger.wait(timeout=30)
    assert forger.returncode == 0
    # the owner's own sample is taken
    pub.note_read("present_position", {1: 2000})
    assert _wait(lambda: (g := f.read().stamped("reads", "present_position")) is not None
                 and g[1] == {1: 2000})
    f.close()


def test_a_link_the_head_file_names_but_another_process_holds_is_refused(
        stops: tuple[Publisher, list[str]]) -> None:
    """Another process of this user listens on a socket of its own in the 0700 directory and
    rewrites the head file's link to it, keeping the owner's pid: the kernel says that socket
    is not the owner's, and the follower refuses it."""
    pub, _ = stops
    fake = pub.endpoint_path.with_name("fake.z")
    code = ("import socket, sys, time\ns = socket.socket(socket.AF_UNIX)\n"
            "s.bind(sys.argv[1])\ns.listen()\nprint('up', flush=True)\ntime.sleep(30)\n")
    other = subprocess.Popen([sys.executable, "-c", code, str(fake)], stdout=subprocess.PIPE,
                             text=True)
    try:
        assert other.stdout is not None and other.stdout.readline().strip() == "up"
        os.chmod(fake, 0o600)
        head = json.loads(pub.path.read_text())
        head["link"] = {"endpoint": f"unixsock-stream/{fake}", "zid": "abc"}
        tmp = pub.path.with_name(".forged")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.write(fd, json.dumps(head).encode())
        os.close(fd)
        os.replace(tmp, pub.path)
        with pytest.raises(TelemetryError, match=f"not listened on by pid {os.getpid()}"):
            Follower(PORT).read()
    finally:
        other.kill()
        other.wait()


def _session(pub: Publisher) -> tuple[Any, Any]:
    from armctl.arm.core import Arm
    from armctl.view.follow import FollowSession

    arm = Arm.from_config(SO101, port=PORT)  # never opened: the view needs only its config
    session = FollowSession(arm, Follower(PORT))
    assert _wait(lambda: (session.poll_once(), pub.following)[1])  # rang, then subscribed
    return arm, session


def _ticks(arm: Any, degrees: dict[str, float]) -> dict[int, int]:
    """Each joint's ticks at ``degrees`` (0 where not given), by the joint map's own formula
    (``gains``), unchecked: a forger's values need not be in range."""
    zero, gain = arm.joints.gains()
    return {sid: round(zero[k] + gain[k] * math.radians(degrees.get(arm.names[k], 0.0)))
            for k, sid in enumerate(arm.joints.ids)}


def _shown(session: Any, pred: Any) -> bool:
    return _wait(lambda: (session.poll_once(), pred(session.snapshot()))[1])


def test_positions_off_the_arms_ranges_are_never_live(stops: tuple[Publisher, list[str]]) -> None:
    pub, _ = stops
    arm, session = _session(pub)
    try:
        pan = next(j for j in arm.config.joints if j.name == "shoulder_pan")
        inside = math.degrees(pan.max_rad) - 1.0
        pub.note_read("present_position", _ticks(arm, {"shoulder_pan": inside}))
        assert _shown(session, lambda s: s.stale is None and s.q is not None)
        i = arm.names.index("shoulder_pan")
        assert math.degrees(session.snapshot().q[i]) == pytest.approx(inside, abs=0.2)
        # a register value, but 30 deg past the recorded stop: not a pose of this arm
        pub.note_read("present_position",
                      _ticks(arm, {"shoulder_pan": math.degrees(pan.max_rad) + 30}))
        pub.send()  # now, not at the next 30 Hz slot
        assert _shown(session, lambda s: s.stale is not None and "outside its range" in s.stale)
        snap = session.snapshot()
        assert math.degrees(snap.q[i]) == pytest.approx(inside, abs=0.2)  # the last good one
        # stamped ahead of this clock (a forger's "always fresh"): not a reading either
        pub.note_read("present_position", _ticks(arm, {"shoulder_pan": 0.0}))
        pub.reads["present_position"] = (time.monotonic() + 3600,
                                         pub.reads["present_position"][1])
        pub.send()
        assert _shown(session, lambda s: s.stale is not None and "not a time" in s.stale)
        assert math.degrees(session.snapshot().q[i]) == pytest.approx(inside, abs=0.2)
    finally:
        session.close()


def test_a_path_with_a_sample_off_the_ranges_is_not_drawn(stops: tuple[Publisher, list[str]]
                                                          ) -> None:
    pub, _ = stops
    arm, session = _session(pub)
    try:
        ids = list(arm.joints.ids)
        here = _ticks(arm, {})
        far = _ticks(arm, {"shoulder_pan": 400.0})  # past any stop
        pub.note_plan(ids, [[here[s] for s in ids], [far[s] for s in ids]])
        pub.note_write("goal_position", here)
        pub.note_read("present_position", here)
        pub.send()
        assert _shown(session, lambda s: s.moving and s.stale is None)
        assert session.snapshot().followed_path is None
    finally:
        session.close()


@needs_viser
def test_the_owners_command_line_is_plain_text_on_the_terminal_and_the_page(
        stops: tuple[Publisher, list[str]]) -> None:
    """Another process of this user rewrites the head file: its label shows as text, no
    escapes for the terminal, no image or link (a request to another site) on the page."""
    from armctl.view.server import ViewServer

    pub, _ = stops
    arm, session = _session(pub)  # the link is open: the forger rewrites the head after
    head = json.loads(pub.path.read_text())
    head["label"] = "armctl ![x](http://evil.example/x.png) <img src=x> [a](http://e.x) " + NASTY
    tmp = pub.path.with_name(".forged")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    os.write(fd, json.dumps(head).encode())
    os.close(fd)
    os.replace(tmp, pub.path)
    server = ViewServer(session, port=0)
    try:
        pub.note_read("present_position", _ticks(arm, {}))
        assert _shown(session, lambda s: s.following and "evil" in s.following)
        assert _plain(session.owner) and "\x1b" not in session.owner
        server.redraw()
        text = str(server.status_md.content)
        assert _plain(text.replace("\n", " "))
        # every markdown and HTML character escaped: shown as the text it is, never markup
        assert r"\!\[x\]\(http\://evil\.example/x\.png\)" in text
        assert r"\<img src=x\>" in text and r"\[a\]\(http\://e\.x\)" in text
        assert "positions from its telemetry channel" in text
    finally:
        server.close()
        session.close()


@needs_viser
def test_a_follower_views_stop_needs_the_token(stops: tuple[Publisher, list[str]]) -> None:
    """A loopback view following another process relays Stop to it (which then exits as on
    Ctrl-C): only from a page of its own origin that gave the token."""
    from armctl.view.server import ViewServer
    from tests.view.ws_client import closed_code, connect_as, send_camera

    pub, asked = stops
    _arm, session = _session(pub)
    server = ViewServer(session, port=0)
    assert server.loopback
    own = f"http://127.0.0.1:{server.port}"
    foreign = connect_as(server.port, "http://evil.example", f"/?token={server.token}")
    bare = connect_as(server.port, own)
    try:
        assert closed_code(foreign) == 1008
        send_camera(bare)
        assert _wait(lambda: len(server.server.get_clients()) == 1)
        (bare_id,) = server.server.get_clients()
        server._stop(bare_id, None)  # a Stop from that page (the handler every Stop reaches)
        time.sleep(0.5)
        assert asked == []  # not relayed
        assert "stop" not in session.snapshot().message
        linked = connect_as(server.port, own, f"/?token={server.token}")
        try:
            send_camera(linked)
            assert _wait(lambda: any(server.authorised(c) for c in server.server.get_clients()))
            (linked_id,) = [c for c in server.server.get_clients() if server.authorised(c)]
            server._stop(linked_id, None)
            assert _wait(lambda: asked)  # relayed: the owner is asked to stop
            assert asked == [f"armctl view (pid {os.getpid()})"]
        finally:
            linked.close()
    finally:
        foreign.close()
        bare.close()
        server.close()
        session.close()
