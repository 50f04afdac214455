"""The telemetry channel on its own: what the owner publishes (over Zenoh, on a Unix socket in
the 0700 directory, opened at a follower's ring), who may read it, who may stop it, and when a
reading is stale (``armctl.telemetry``, ``armctl.view.channel``, ``armctl.view.follow``)."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from armctl.telemetry import STALE_S, Publisher, TelemetryError, channel_name
from armctl.view.channel import Follower
from tests.support.view import SO101, needs_viser
from tests.support.view_follow import short_dir

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="Unix sockets and modes")
zenoh = pytest.importorskip("zenoh", reason="following needs eclipse-zenoh: pip install "
                            "'armctl[view]'")
PORT = "/dev/ttyARMCTLTEST0"


@pytest.fixture
def runtime(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    d = short_dir(tmp_path)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(d))
    yield d
    shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def stops(runtime: Path) -> Iterator[tuple[Publisher, list[str]]]:
    asked: list[str] = []
    pub = Publisher(PORT, on_stop=asked.append)
    yield pub, asked
    pub.close()


def _wait(pred: object, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():  # type: ignore[operator]
            return True
        time.sleep(0.01)
    return False


def _followed(pub: Publisher) -> Follower:
    """A follower subscribed to ``pub`` (the owner sends only while a subscriber matches):
    reading rings, the owner opens its link, the next read connects."""
    f = Follower(PORT)
    assert _wait(lambda: (f.read(), pub.following)[1])
    return f


def _link_session(pub: Publisher) -> object:
    """Another Zenoh session of this user's on the owner's link (what any process of this
    user can open: the 0700 directory keeps only other users out)."""
    from armctl.telemetry import link_config

    return zenoh.open(link_config(zenoh, connect=[f"unixsock-stream/{pub.endpoint_path}"]))


def test_nothing_is_sent_while_nobody_follows(stops: tuple[Publisher, list[str]]) -> None:
    pub, _ = stops
    for k in range(100):
        pub.note_read("present_position", {1: k})
    assert pub.sent == 0
    assert not pub.endpoint_path.exists()  # no Zenoh session until a follower rings
    f = _followed(pub)
    pub.note_read("present_position", {1: 7})
    assert pub.sent == 1
    for k in range(100):  # within one period: one datagram, not a hundred
        pub.note_read("present_position", {1: k})
    assert pub.sent == 1
    f.close()


def test_what_is_read_and_written_is_published_per_user(stops: tuple[Publisher, list[str]],
                                                        runtime: Path) -> None:
    pub, _ = stops
    f = _followed(pub)
    pub.note_plan([1, 2], [[2048, 1000], [2049, 1000], [2050, 1001]])
    pub.note_write("torque_enable", {1: 1})  # not a goal: not published as one
    pub.note_block(1, {"present_temperature": 31, "present_position": 2047}, 0)
    pub.note_block(1, {"torque_enable": 1}, 0)  # another read of the same servo: merged
    pub.note_write("goal_position", {1: 2050, 2: 1001})
    pub.note_read("present_position", {1: 2048, 2: 1000})
    pub.send()
    # samples arrive on Zenoh's thread: wait for the one sent last
    assert _wait(lambda: (r := f.read()).doc.get("plan") is not None
                 and r.stamped("reads", "present_position") is not None)
    r = f.read()
    assert r.pid == os.getpid() and r.session == pub.session
    pos = r.stamped("reads", "present_position")
    goals = r.stamped("goals")
    assert pos is not None and pos[1] == {1: 2048, 2: 1000} and 0 <= pos[0] < 5
    assert goals is not None and goals[1] == {1: 2050, 2: 1001}
    assert r.doc["blocks"]["1"]["values"] == {"present_temperature": 31,
                                              "present_position": 2047, "torque_enable": 1}
    assert set(r.doc["blocks"]["1"]["t"]) == {"present_temperature", "present_position",
                                              "torque_enable"}
    assert r.doc["plan"]["ticks"][-1] == [2050, 1001]
    # 0700 directory, 0600 files, named after the port
    assert (runtime / "armctl").stat().st_mode & 0o777 == 0o700
    assert f.path.stat().st_mode & 0o777 == 0o600
    assert f.sock_path.stat().st_mode & 0o777 == 0o600
    assert pub.endpoint_path.stat().st_mode & 0o777 == 0o600  # the Zenoh link's socket
    assert pub.endpoint_path.parent == runtime / "armctl"
    assert f.path.name == channel_name(PORT) + ".json"
    f.close()
    pub.close()
    assert not f.path.exists() and not f.sock_path.exists() and not pub.endpoint_path.exists()


def test_a_long_path_is_thinned_but_keeps_its_end(stops: tuple[Publisher, list[str]]) -> None:
    pub, _ = stops
    f = _followed(pub)
    rows = [[k, 4095 - k] for k in range(1000)]
    pub.note_plan([1, 2], rows)
    pub.send()
    assert _wait(lambda: "plan" in f.read().doc)
    got = f.read().doc["plan"]["ticks"]
    assert len(got) <= 201 and got[0] == rows[0] and got[-1] == rows[-1]


def test_a_stop_needs_this_session_and_is_asked_once(stops: tuple[Publisher, list[str]]
                                                     ) -> None:
    pub, asked = stops
    f = _followed(pub)
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    other: object = _link_session(pub)
    try:
        junk = (b"stop", b"\xff", b"[" * 5000,
                json.dumps({"op": "stop", "session": "nope"}).encode(),
                json.dumps({"op": "limp", "session": pub.session}).encode())
        for j in junk:  # on the doorbell: it only rings, never stops
            s.sendto(j, str(f.sock_path))
        s.sendto(json.dumps({"op": "stop", "session": pub.session}).encode(), str(f.sock_path))
        for j in junk:  # on the link's stop
            list(other.get(f"{pub.key}/stop", payload=j, timeout=0.3))  # type: ignore[attr-defined]
        time.sleep(0.3)
        assert asked == []  # malformed, someone else's session, not a stop: ignored
        assert pub.refused >= 2 * len(junk)
    finally:
        s.close()
        other.close()  # type: ignore[attr-defined]
    r = f.read()
    f.request_stop(r, by="armctl view")
    f.request_stop(r, by="armctl view")  # pressed twice: one stop
    assert _wait(lambda: asked)
    time.sleep(0.3)
    assert asked == [f"armctl view (pid {os.getpid()})"]
    f.close()


def test_no_owner_no_stop(runtime: Path) -> None:
    pub = Publisher(PORT, on_stop=lambda who: None)
    f = _followed(pub)
    r = f.read()
    pub.close()
    with pytest.raises(TelemetryError, match="could not reach"):
        f.request_stop(r, by="armctl view")
    with pytest.raises(TelemetryError):  # and reading says the owner is gone
        f.read()
    f.close()


def test_a_channel_open_to_others_or_not_ours_is_refused(stops: tuple[Publisher, list[str]],
                                                        runtime: Path) -> None:
    _pub, _ = stops
    f = Follower(PORT)
    f.read()
    # the read rang the owner's doorbell: it opens its link and says so in the head file, an
    # atomic rewrite (0600) that would undo the chmod below if it came after it
    assert _wait(lambda: "link" in json.loads(f.path.read_text())), "the owner opened no link"
    os.chmod(f.path, 0o644)
    with pytest.raises(TelemetryError, match="readable by others"):
        f.read()
    os.chmod(f.path, 0o600)
    os.chmod(runtime / "armctl", 0o755)
    with pytest.raises(TelemetryError, match="open to other users"):
        f.read()
    with pytest.raises(TelemetryError, match="open to other users"):
        Publisher("/dev/ttyARMCTLTEST1")  # nor does an owner publish into it
    os.chmod(runtime / "armctl", 0o700)
    if os.getuid() != 0:
        pytest.skip("changing a file's owner needs root")
    os.chown(f.path, 12345, 12345)
    with pytest.raises(TelemetryError, match="belongs to uid 12345"):
        f.read()
    os.chown(f.path, 0, 0)
    os.chown(runtime / "armctl", 12345, 12345)
    with pytest.raises(TelemetryError, match="not a directory of yours"):
        f.read()
    os.chown(runtime / "armctl", 0, 0)


def test_what_is_not_telemetry_is_refused(runtime: Path) -> None:
    d = runtime / "armctl"
    d.mkdir(mode=0o700)
    f = Follower(PORT)
    for text in ("{", "[]", json.dumps({"v": 99}), json.dumps({"v": 1, "pid": "x"})):
        f.path.write_text(text)
        os.chmod(f.path, 0o600)
        with pytest.raises(TelemetryError, match="is not armctl telemetry"):
            f.read()
    # a head whose owner is not there: the follower says so
    f.path.write_text(json.dumps({"v": 1, "pid": 1, "session": "x"}))
    with pytest.raises(TelemetryError, match="does not answer"):
        f.read()
    # a link outside this user's directory is not the owner's
    f.path.write_text(json.dumps({"v": 1, "pid": 1, "session": "y", "link": {
        "endpoint": "unixsock-stream//tmp/elsewhere.z", "zid": "1"}}))
    with pytest.raises(TelemetryError, match="not in your telemetry directory"):
        f.read()
    f.close()


def test_a_link_not_held_by_the_head_files_pid_is_refused(stops: tuple[Publisher, list[str]],
                                                         runtime: Path) -> None:
    """The head names pid 1 (not the owner): the kernel says who listens on the endpoint."""
    pub, _ = stops
    f = _followed(pub)
    f.close()
    head = json.loads(pub.path.read_text())
    head["pid"] = 1
    pub.path.write_text(json.dumps(head))
    with pytest.raises(TelemetryError, match="is not listened on by pid 1"):
        Follower(PORT).read()


def test_a_command_that_nobody_follows_never_imports_zenoh(runtime: Path) -> None:
    """No start-up cost: the Zenoh session (and the import) waits for a follower's ring."""
    code = ("import sys\nfrom armctl.telemetry import Publisher\n"
            f"p = Publisher({PORT!r})\np.note_read('present_position', {{1: 2}})\n"
            "print('zenoh' in sys.modules)\np.close()\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True, env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert out.stdout.strip() == "False"


def test_without_zenoh_the_owner_says_so_and_the_follower_how_to_install(
        runtime: Path, tmp_path: Path) -> None:
    """The owner, started where zenoh cannot be imported, writes why into its head; the
    follower's read says it, with the install hint."""
    blocker = tmp_path / "nozenoh"
    blocker.mkdir()
    (blocker / "zenoh.py").write_text("raise ImportError('no zenoh here')\n")
    code = ("import time\nfrom armctl.telemetry import Publisher\n"
            f"p = Publisher({PORT!r})\nprint('up', flush=True)\ntime.sleep(30)\n")
    env = {**os.environ, "PYTHONPATH": f"{blocker}:{os.getcwd()}"}
    owner = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                             env=env)
    try:
        assert owner.stdout is not None and owner.stdout.readline().strip() == "up"
        f = Follower(PORT)
        f.read()  # rings

        def says() -> bool:
            try:
                f.read()
            except TelemetryError as exc:
                return "no eclipse-zenoh" in exc.message and "armctl[view]" in str(exc.hint)
            return False

        assert _wait(says)
    finally:
        owner.kill()
        owner.wait()


@needs_viser
def test_a_reading_older_than_half_a_second_is_stale(stops: tuple[Publisher, list[str]]
                                                     ) -> None:
    from armctl.arm.core import Arm
    from armctl.view.follow import FollowSession

    pub, _ = stops
    arm = Arm.from_config(SO101, port=PORT)  # never opened: the view needs only its config
    ticks = {sid: 2048 for sid in arm.joints.ids}
    follower = Follower(PORT)
    session = FollowSession(arm, follower)
    assert _wait(lambda: (session.poll_once(), pub.following)[1])  # rings, then subscribes
    pub.note_read("present_position", ticks)
    assert _wait(lambda: (session.poll_once(), session.snapshot().q is not None)[1])
    snap = session.snapshot()
    assert snap.stale is None and snap.q is not None  # live: just read
    time.sleep(STALE_S + 0.2)  # the owner is alive, but reads nothing more
    session.poll_once()
    snap = session.snapshot()
    assert snap.stale is not None and "last read the servos" in snap.stale
    assert snap.moving is False and snap.followed_path is None
    # a value no position register can hold is not drawn
    pub.note_read("present_position", {**ticks, 1: 70000})
    assert _wait(lambda: (session.poll_once(),
                          "is not a position" in str(session.snapshot().read_error))[1])
    assert session.snapshot().stale is not None
    session.close()


def test_a_follower_that_does_not_read_never_makes_the_owner_wait(
        stops: tuple[Publisher, list[str]]) -> None:
    pub, _ = stops
    f = _followed(pub)  # subscribed, and then never reads again
    big = {i: 4095 for i in range(1, 60)}
    pub.note_read("present_position", big)
    sent0, t0 = pub.sent, time.monotonic()
    for _ in range(2000):  # far more than its socket queue holds
        pub.send()
    assert time.monotonic() - t0 < 10
    assert pub.sent - sent0 == 2000 and pub.following  # still subscribed: it only missed samples
    f.close()  # gone: its subscription no longer matches, nothing more is sent
    assert _wait(lambda: not pub.following)
    sent1 = pub.sent
    pub.note_read("present_position", big)
    assert pub.sent == sent1


@pytest.mark.skipif(not hasattr(os, "fork") or os.getuid() != 0,
                    reason="needs root, to send as another user")
def test_another_user_cannot_ask_for_a_stop(stops: tuple[Publisher, list[str]]) -> None:
    pub, asked = stops
    f = _followed(pub)
    r = f.read()
    pid = os.fork()
    if pid == 0:  # the child, as nobody: the 0700 directory keeps it from both sockets
        code = 0
        try:
            os.setgid(65534)
            os.setuid(65534)
            for kind, where in ((socket.SOCK_DGRAM, f.sock_path),
                                (socket.SOCK_STREAM, pub.endpoint_path)):
                try:
                    with socket.socket(socket.AF_UNIX, kind) as s:
                        s.connect(str(where))
                        s.send(json.dumps({"op": "stop", "session": r.session}).encode())
                    code = 1  # it got through
                except PermissionError:
                    pass
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, "another user reached a socket"
    time.sleep(0.3)
    assert asked == []
    f.close()


def test_publishing_can_be_switched_off(runtime: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from armctl.telemetry import open_publisher

    monkeypatch.setenv("ARMCTL_TELEMETRY", "0")
    assert open_publisher(PORT) is None
    assert not Follower(PORT).exists()
    monkeypatch.delenv("ARMCTL_TELEMETRY")
    pub = open_publisher(PORT)
    assert pub is not None and Follower(PORT).exists()
    pub.close()


def test_numpy_goals_and_a_crashed_owners_leftovers(runtime: Path) -> None:
    import numpy as np

    d = runtime / "armctl"
    d.mkdir(mode=0o700)
    stem = channel_name(PORT)
    for name in (f"{stem}.z", f"{stem}.z.lock", f"{stem}.sock"):  # an owner that crashed
        (d / name).touch()
    pub = Publisher(PORT, on_stop=lambda who: None)
    try:
        f = _followed(pub)  # its link replaced them
        pub.note_write("goal_position", {1: np.int64(2047)})  # sync_write accepts numpy ints
        pub.send()
        assert _wait(lambda: (g := f.read().stamped("goals")) is not None and g[1] == {1: 2047})
        f.close()
    finally:
        pub.close()


def test_at_most_max_followers_sessions_on_the_link(stops: tuple[Publisher, list[str]]) -> None:
    """The owner's link takes at most ``MAX_FOLLOWERS`` Zenoh sessions: one more is refused
    (and says so), the others keep following."""
    from armctl.telemetry import MAX_FOLLOWERS

    pub, _ = stops
    followers = [_followed(pub) for _ in range(MAX_FOLLOWERS)]
    try:
        extra = Follower(PORT)
        with pytest.raises(TelemetryError, match="does not answer on its link"):
            for _ in range(20):
                extra.read()
                time.sleep(0.05)
        pub.note_read("present_position", {1: 1500})
        pub.send()
        assert _wait(lambda: all((g := f.read().stamped("reads", "present_position"))
                                 is not None and g[1] == {1: 1500} for f in followers))
    finally:
        for f in followers:
            f.close()
