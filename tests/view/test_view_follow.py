"""``armctl view`` on a port another armctl command holds: it follows that command's telemetry
read-only (two real processes, the owner on a pty it opens as a real port), refuses Move, and
its Stop makes the owner stop as on Ctrl-C and hold. Stale telemetry is shown as stale."""

from __future__ import annotations

import math
import os
import signal
import sys
import time
import urllib.request
from typing import Any

import numpy as np
import pytest

from tests.support.view import (
    START_DEG,
    needs_browser,
    needs_viser,
    open_page,
)
from tests.support.view_follow import Rig, SimBusProcess, rig, sim_bus, stop_owner, wait_for

pytestmark = [needs_viser,
              pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")]
__all__ = ["rig", "sim_bus"]  # the fixtures, used by name

PAN_GOAL = 80.0


def _follow(r: Rig | SimBusProcess) -> tuple[Any, Any, Any]:
    """The view as ``armctl view`` starts it on a held port: opening fails, then it follows."""
    from armctl.arm.core import Arm
    from armctl.errors import PortBusyError
    from armctl.view import start_following
    from armctl.view.channel import Follower

    follower = Follower(r.pty)
    wait_for(follower.exists, what="the owner's telemetry")
    view_arm = Arm.from_config(r.config, port=r.pty)
    with pytest.raises(PortBusyError):
        view_arm.open()  # the port is the owner's: the view never takes it
    session, server = start_following(view_arm, follower, port=0)
    return view_arm, session, server


def test_follows_a_move_read_only_and_stop_makes_the_owner_hold(rig: Rig) -> None:
    owner = rig.owner("move-joints", f"shoulder_pan={PAN_GOAL}", "--duration", "8")
    try:
        view_arm, session, server = _follow(rig)
        try:
            i = view_arm.names.index("shoulder_pan")
            pan = view_arm.joints.ids[i]
            wait_for(lambda: session.snapshot().moving, what="the owner's move under way")
            snap = session.snapshot()
            assert snap.following == f"following armctl move-joints pid {owner.pid}, read-only"
            assert snap.stale is None
            # the path the owner streams, drawn: it ends at the owner's goal
            assert snap.followed_path is not None
            assert math.degrees(snap.followed_path[-1][i]) == pytest.approx(PAN_GOAL, abs=0.1)
            # the pose shown is the servos' pose (the owner's reads of them), while they move
            seen = []
            for _ in range(5):
                time.sleep(0.3)
                q = session.snapshot().q
                truth = rig.sim.read_vector()
                assert q is not None
                assert np.max(np.abs(np.degrees(q - truth))) < 3.0
                seen.append(math.degrees(q[i]))
            assert seen[-1] > seen[0] + 2, f"the view did not follow the move: {seen}"
            # Move is refused here, for every way of asking
            assert session.plan_joints({"shoulder_pan": 0.0}) is None
            assert not session.move()
            assert session.snapshot().message.startswith(
                f"refused: following armctl move-joints pid {owner.pid}, read-only")
            server._move(None, None)
            assert owner.poll() is None  # nothing of that reached the owner
            # Stop: the owner stops as on Ctrl-C and holds where the arm is
            text = session.stop()
            assert text.startswith(f"stopped: asked armctl move-joints (pid {owner.pid})")
            _out, err = owner.communicate(timeout=20)
            assert owner.returncode == 130, err
            assert "Stop pressed in armctl view" in err
            assert "interrupted after" in err and "the arm is holding" in err
            goals = rig.wire.goal_writes()
            last = goals[-1][1]
            assert abs(last[pan] - rig.sim.bus.read_positions([pan])[pan]) <= 3  # the hold
            target = int(view_arm.joints.ticks_dict(np.radians(
                [PAN_GOAL if n == "shoulder_pan" else START_DEG.get(n, 0.0)
                 for n in view_arm.names]))[pan])
            assert abs(last[pan] - target) > 20, "the move ran to its end"
            q1 = rig.sim.read_vector()
            time.sleep(0.5)
            assert len(rig.wire.goal_writes()) == len(goals)  # nothing written after the hold
            np.testing.assert_allclose(rig.sim.read_vector(), q1, atol=math.radians(0.3))
            # the owner is gone: what the view shows is stale, and says so
            wait_for(lambda: session.snapshot().stale is not None, timeout=5,
                     what="stale after the owner exited")
            assert "has stopped" in str(session.snapshot().stale)
            from armctl.view.server import STALE  # drawn grey: not the arm's pose now

            wait_for(lambda: tuple(np.asarray(server.links.colors)[0, 0]) == STALE, timeout=5,
                     what="the arm drawn grey")
            assert "last read" in server.joints_md.content
        finally:
            server.close()
            session.close()
    finally:
        stop_owner(owner)


def test_a_still_arm_is_shown_at_the_servos_pose_with_their_health(rig: Rig) -> None:
    owner = rig.owner("status", "--watch", "--interval", "0.1")
    try:
        view_arm, session, server = _follow(rig)
        try:
            # a live reading with its torque states (status reads torque on its own schedule:
            # on a loaded machine the first reading can come before it)
            wait_for(lambda: session.snapshot().stale is None and session.snapshot().servos
                     and all(s.torque is not None for s in session.snapshot().servos),
                     what="a live reading with torque states")
            snap = session.snapshot()
            assert snap.following == f"following armctl status pid {owner.pid}, read-only"
            assert snap.q is not None
            # one tick is 0.09 deg: the drawn pose is the servos' own
            np.testing.assert_allclose(snap.q, rig.sim.read_vector(), atol=math.radians(0.1))
            assert [s.servo_id for s in snap.servos] == list(view_arm.joints.ids)
            assert all(s.temperature is not None and s.error is None for s in snap.servos)
            assert all(s.torque is False for s in snap.servos)  # as status read it: off
            # the owner killed outright: its telemetry stays behind, and is shown stale
            owner.send_signal(signal.SIGKILL)
            owner.wait(10)
            wait_for(lambda: "is gone" in str(session.snapshot().stale), timeout=15,
                     what="the dead owner noticed")
            assert session.stop().startswith("stop: armctl status")  # nobody to stop
        finally:
            server.close()
            session.close()
    finally:
        stop_owner(owner)


def test_the_command_follows_a_held_port_and_leaves_the_owner_alone(rig: Rig) -> None:
    import subprocess

    owner = rig.owner("status", "--watch", "--interval", "0.2")
    view = None
    try:
        from armctl.view.channel import Follower

        wait_for(Follower(rig.pty).exists, what="the owner's telemetry")
        view = subprocess.Popen(
            [sys.executable, "-m", "armctl", "--config", rig.config, "--port", rig.pty, "view",
             "--no-browser", "--http-port", "0"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=rig.env)
        assert view.stdout is not None
        url = view.stdout.readline().split(" at ", 1)[1].strip()
        held = view.stdout.readline()
        assert held.startswith(f"armctl: {rig.pty} is held by armctl status (pid {owner.pid}): "
                               "following it read-only"), held
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200
        view.send_signal(signal.SIGINT)
        _out, err = view.communicate(timeout=20)
        assert view.returncode == 130, err
        assert "Traceback" not in err
        time.sleep(0.3)
        assert owner.poll() is None  # the view's Ctrl-C is not the owner's
    finally:
        if view is not None and view.poll() is None:
            view.kill()
        stop_owner(owner)


@needs_browser
def test_in_the_browser_move_is_off_and_stop_stops_the_owner(sim_bus: SimBusProcess,
                                                             browser: Any) -> None:
    owner = sim_bus.owner("move-joints", f"shoulder_pan={PAN_GOAL}", "--duration", "90")
    try:
        _arm, session, server = _follow(sim_bus)
        p = open_page(browser, server.url, size=(800, 560))  # less to paint in software
        try:
            page = p.page
            page.get_by_text(f"following armctl move-joints pid {owner.pid}, read-only"
                             ).first.wait_for(timeout=90_000)
            move = page.get_by_role("button", name="Move")
            move.wait_for(timeout=20_000)
            assert move.is_disabled()
            page.get_by_text("so Move is off here", exact=False).first.wait_for(timeout=5_000)
            assert page.get_by_role("slider").count() == 0
            assert owner.poll() is None, owner.communicate()[1]
            # a software-rendered page repainting a moving arm on a loaded machine answers
            # input in seconds, not milliseconds: a patient click
            page.get_by_role("button", name="Stop (Esc)").click(timeout=90_000)
            _out, err = owner.communicate(timeout=30)
            assert owner.returncode == 130, err
            assert "Stop pressed in armctl view" in err
            page.get_by_text("STALE").first.wait_for(timeout=10_000)
            assert p.external == []
        finally:
            p.page.close()
            server.close()
            session.close()
    finally:
        stop_owner(owner)


def test_a_view_that_owns_the_port_publishes_too(rig: Rig) -> None:
    """The view itself holds the port when it runs first: a second view follows it."""
    from armctl.arm.core import Arm
    from armctl.view.channel import Follower

    arm = Arm.from_config(rig.config, port=rig.pty).open()
    f = Follower(rig.pty)
    try:
        assert arm.bus.telemetry is not None
        assert f.read().pid == os.getpid()  # rings: the owner opens its Zenoh link
        wait_for(lambda: (f.read(), arm.bus.telemetry.following)[1], timeout=5,
                 what="the subscription")
        ticks = arm.bus.read_positions(list(arm.joints.ids))
        wait_for(lambda: f.read().stamped("reads", "present_position") is not None,
                 timeout=5, what="the published read")
        got = f.read().stamped("reads", "present_position")
        assert got is not None and got[1] == ticks
    finally:
        f.close()
        arm.close()
    assert not Follower(rig.pty).exists()  # closed: the channel is removed


def test_a_port_held_by_something_that_publishes_nothing_is_busy_as_before(rig: Rig) -> None:
    from typer.testing import CliRunner

    from armctl.bus.sdk.lock import PortLock
    from armctl.cli.main import app

    with PortLock(rig.pty):  # another program (a vendor tool, LeRobot) holds it
        res = CliRunner().invoke(app, ["--config", rig.config, "--port", rig.pty, "view",
                                       "--no-browser", "--http-port", "0"])
    assert res.exit_code != 0
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error:")]
    assert len(errors) == 1, res.stderr
    assert errors[0].startswith(f"armctl: error: port {rig.pty} is in use by pid {os.getpid()}")
    assert "publishes no telemetry to follow" in errors[0]
    assert "Traceback" not in res.output


def test_without_zenoh_a_held_port_is_busy_with_the_install_line(
        rig: Rig, monkeypatch: pytest.MonkeyPatch) -> None:
    """The link to the port's holder is Zenoh: a view without it says how to install it, in
    one line, before it touches anything."""
    from typer.testing import CliRunner

    import armctl.telemetry
    from armctl.cli.main import app
    from armctl.view.channel import Follower

    owner = rig.owner("status", "--watch", "--interval", "0.2")
    try:
        wait_for(lambda: Follower(rig.pty).exists(), timeout=60, what="the owner's channel")
        monkeypatch.setattr(armctl.telemetry, "zenoh_or_none", lambda: None)
        res = CliRunner().invoke(app, ["--config", rig.config, "--port", rig.pty, "view",
                                       "--no-browser", "--http-port", "0"])
        assert res.exit_code != 0
        errors = [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error:")]
        assert len(errors) == 1, res.stderr
        assert "following it needs eclipse-zenoh" in errors[0]
        assert "pip install 'armctl[view]'" in errors[0]
        assert "Traceback" not in res.output
        assert owner.poll() is None  # left alone
    finally:
        stop_owner(owner)
