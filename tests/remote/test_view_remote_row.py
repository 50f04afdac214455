"""A row of served arms on one page (``armctl --remote 'lab/*' view``, ``armctl.view.row``):
found by the pattern's wildcards, each drawn live at its place in the row and labelled, one that
goes away shown gone, one that appears added; at most ``MAX_ARMS`` (more is refused); the
page's Stop acts on the chosen arm, and only for a page that gave the token."""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from armctl.arm.connect import assumed_start
from armctl.arm.core import Arm
from armctl.clock import RealClock
from armctl.config.resolve import resolve_config
from armctl.errors import UsageError
from armctl.remote import connect
from tests.remote.conftest import ROOT, SO101, env, free_port

pytest.importorskip("viser", reason="needs the view extra: pip install 'armctl[view]'")


def _make_arm() -> Arm:
    return Arm.from_config(SO101, dry_run=True, start=assumed_start(resolve_config(SO101)),
                           clock=RealClock())


def _wait(cond: Any, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


@pytest.fixture
def three(serve_arm: Any) -> list[Any]:
    return [serve_arm(name=f"lab/a{k}") for k in (1, 2, 3)]


@pytest.fixture
def row_of(three: list[Any]) -> Iterator[Any]:
    """``row_of(pattern, **kw)``: a ServedRow on one client session connected to the three
    served arms (and listening, so that an arm served later can connect to it)."""
    from armctl.remote.net import open_session
    from armctl.view.row import ServedRow

    made: list[tuple[Any, Any]] = []

    def make(pattern: str = "lab/*", **kw: Any) -> Any:
        listen = f"tcp/127.0.0.1:{free_port()}"
        z = open_session(listen=[listen], connect=[s.endpoint for s in three])
        row = ServedRow(z, pattern, _make_arm, poll_hz=20.0, **kw)
        row.listen = listen
        made.append((row, z))
        row.start()
        return row

    yield make
    for row, z in made:
        row.close()
        z.close()


def test_the_arms_matching_a_pattern_are_drawn_side_by_side_live(three: list[Any],
                                                                 row_of: Any) -> None:
    row = row_of()
    assert list(row.members) == ["lab/a1", "lab/a2", "lab/a3"]
    reach = float(sum(resolve_config(SO101).segments))
    assert row.spacing == pytest.approx(2.2 * reach)
    _wait(lambda: all(m.state() == "live" for m in row.members.values()))
    for k, (served, m) in enumerate(zip(three, row.members.values(), strict=True)):
        pts = row.points(m)
        assert pts is not None
        np.testing.assert_allclose(pts[0], [k * row.spacing, 0.0, pts[0][2]])  # its base
        # the chain is the served arm's pose (FK of its emulated horns), moved to its place
        want = _make_arm()
        from armctl.view import geometry

        ref = geometry.joint_points(want, served.present_angles()) + m.offset
        np.testing.assert_allclose(pts, ref, atol=0.005)
    # one arm moves: its drawing follows, the others stay
    before = [row.points(m) for m in row.members.values()]
    with connect("lab/a2", endpoints=[three[1].endpoint]) as driver:
        driver.move_joints({"shoulder_pan": math.radians(25)}, duration=0.8)
    m2 = row.members["lab/a2"]

    def moved() -> bool:
        q = m2.session.snapshot().q
        return q is not None and abs(q[0] - math.radians(25)) < math.radians(1)

    _wait(moved)
    np.testing.assert_allclose(row.points(row.members["lab/a1"]), before[0], atol=1e-6)
    np.testing.assert_allclose(row.points(row.members["lab/a3"]), before[2], atol=1e-6)


def test_an_arm_that_goes_away_is_gone_and_one_that_appears_is_added(three: list[Any],
                                                                     row_of: Any) -> None:
    from armctl.remote.net import open_session
    from armctl.remote.server import ArmServer
    from armctl.view.row_page import RowServer

    row = row_of()
    full = row_of(max_arms=3)  # a page already at its maximum
    _wait(lambda: all(m.state() == "live" for m in row.members.values()))
    three[0].server.close()  # lab/a1's server stops: its liveliness token goes
    _wait(lambda: row.members["lab/a1"].state().startswith("gone"))
    assert row.members["lab/a2"].state() == "live"
    assert "lab/a1" in row.members  # it keeps its place in the row
    # a fourth arm is served (connecting to the page's session) while the page is open
    arm = Arm.from_config(SO101, dry_run=True, clock=RealClock())
    z = open_session(listen=[f"tcp/127.0.0.1:{free_port()}"], connect=[row.listen],
                     serving=True)
    arm.open()
    server = ArmServer(arm, z, "lab/a4", say=lambda m: None, hold_after=2.0, lease_ttl=5.0)
    stop = threading.Event()
    loop = threading.Thread(target=server.serve, kwargs={"until": stop.is_set}, daemon=True)
    loop.start()
    try:
        _wait(lambda: "lab/a4" in row.members and row.members["lab/a4"].state() == "live")
        m4 = row.members["lab/a4"]
        assert m4.index == 3 and m4.offset[0] == pytest.approx(3 * row.spacing)
        # past the maximum: named, not drawn
        _wait(lambda: "lab/a4" in full.left_out)
        assert "lab/a4" not in full.members
        page = RowServer(full, port=0)
        try:
            text = str(page.status_md.content)
            assert "1 more arm(s) not drawn (at most 3 on one page)" in text
            assert r"lab/a4" in text
        finally:
            page.close()
    finally:
        stop.set()
        loop.join(timeout=5)
        server.close()
        arm.close()
        z.close()


def test_more_arms_than_the_maximum_is_refused_in_one_line(three: list[Any], row_of: Any
                                                           ) -> None:
    with pytest.raises(UsageError, match=r"3 served arms match 'lab/\*': one page draws at "
                       r"most 2") as info:
        row_of(max_arms=2)
    assert "narrow the pattern" in str(info.value.hint)
    with pytest.raises(UsageError, match=r"no served arm answers as 'lab/nobody\$\*'"):
        row_of("lab/nobody$*")
    with pytest.raises(UsageError, match="'lab/a1\\*' is not a pattern of served arms' names"):
        row_of("lab/a1*")  # a Zenoh key expression has * only after / or $


def test_stop_acts_on_the_chosen_arm_and_needs_the_token(three: list[Any], row_of: Any) -> None:
    from armctl.view.row_page import RowServer
    from tests.view.ws_client import connect_as, send_camera

    row = row_of()
    server = RowServer(row, port=0)
    own = f"http://127.0.0.1:{server.port}"
    bare = connect_as(server.port, own)
    errors: list[BaseException] = []
    try:
        send_camera(bare)
        _wait(lambda: len(server.server.get_clients()) == 1)
        (bare_id,) = server.server.get_clients()
        with connect("lab/a3", endpoints=[three[2].endpoint]) as driver:
            def move() -> None:
                try:
                    driver.move_joints({"shoulder_pan": math.radians(60)}, duration=4.0)
                except BaseException as exc:
                    errors.append(exc)

            t = threading.Thread(target=move)
            t.start()
            _wait(lambda: three[2].goal_angles()[0] > math.radians(5))
            assert server._stop(bare_id, None) is None  # no token: refused
            time.sleep(0.3)
            assert not errors and t.is_alive()
            linked = connect_as(server.port, own, f"/?token={server.token}")
            try:
                send_camera(linked)
                _wait(lambda: any(server.authorised(c) and c in server._choice
                                  for c in server.server.get_clients()))  # its controls made
                (linked_id,) = [c for c in server.server.get_clients() if server.authorised(c)]
                server._choice[linked_id].value = "lab/a3"
                text = server._stop(linked_id, None)
            finally:
                linked.close()
            t.join(timeout=10)
        assert text is not None and text.startswith("lab/a3: stopped")
        assert errors and "stop" in str(errors[0])
        assert three[2].goal_angles()[0] < math.radians(55)  # held short of the goal
        assert row.members["lab/a1"].state() == "live"  # the others untouched
    finally:
        bare.close()
        server.close()


def test_the_command_serves_the_row_and_prints_its_token(three: list[Any]) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "--config", str(SO101), "--remote", "lab/*", "view",
         "--no-browser", "--http-port", "0"],
        env=env(",".join(s.endpoint for s in three)), cwd=ROOT, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        second = proc.stdout.readline()
        assert "view of 3 served arms matching lab/*" in first, first + proc.stderr.read()
        assert "token" in second
    finally:
        proc.terminate()
        proc.wait(timeout=30)
