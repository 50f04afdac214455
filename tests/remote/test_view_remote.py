"""The view's data source for a served arm (``armctl view --remote``): the following view's
session, fed by Zenoh states, draws the served arm's pose, says when it is stale or gone, and
its Stop stops the served arm."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from armctl.arm.connect import assumed_start
from armctl.arm.core import Arm
from armctl.config.resolve import resolve_config
from armctl.remote import connect
from tests.remote.conftest import SO101


def _session(served: Any) -> tuple[Any, Any]:
    from armctl.view.follow import FollowSession
    from armctl.view.remote_source import RemoteFollower

    local = Arm.from_config(SO101, dry_run=True, start=assumed_start(resolve_config(SO101)))
    remote = connect(served.name, endpoints=[served.endpoint])
    follower = RemoteFollower(remote, local)
    return FollowSession(local, follower, poll_hz=20.0), remote  # type: ignore[arg-type]


def _wait(cond: Any, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline
        time.sleep(0.05)


def test_the_view_draws_a_served_arm_and_says_when_it_is_gone(serve_arm: Any) -> None:
    served = serve_arm()
    session, _remote = _session(served)
    try:
        session.poll_once()
        snap = session.snapshot()
        assert snap.stale is None and snap.q is not None
        assert np.allclose(snap.q, served.present_angles(), atol=math.radians(1))
        with connect(served.name, endpoints=[served.endpoint]) as driver:
            driver.move_joints({"shoulder_pan": math.radians(25)}, duration=1.0)

        def drawn_there() -> bool:
            session.poll_once()
            q = session.snapshot().q
            return q is not None and abs(q[0] - math.radians(25)) < math.radians(1)

        _wait(drawn_there)
        assert session.move() is False  # read-only
        served.server.close()  # the served arm goes away (its liveliness token with it)

        def stale() -> bool:
            session.poll_once()
            return session.snapshot().stale is not None

        _wait(stale)
        assert "stale" in session.snapshot().stale
    finally:
        session.close()


def test_the_views_stop_stops_the_served_arm(serve_arm: Any) -> None:
    served = serve_arm()
    session, _remote = _session(served)
    errors: list[BaseException] = []
    try:
        with connect(served.name, endpoints=[served.endpoint]) as driver:
            def move() -> None:
                try:
                    driver.move_joints({"shoulder_pan": math.radians(60)}, duration=4.0)
                except BaseException as exc:
                    errors.append(exc)

            t = threading.Thread(target=move)
            t.start()
            _wait(lambda: served.goal_angles()[0] > math.radians(5))
            session.poll_once()
            text = session.stop()
            t.join(timeout=10)
        assert "stopped" in text
        assert errors and "stop" in str(errors[0])
        assert served.goal_angles()[0] < math.radians(55)
    finally:
        session.close()
