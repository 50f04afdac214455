"""The view's arm session and drawing geometry, without a browser (and, but for the server
tests at the end, without viser): planning writes nothing, Move runs the CLI's checks, Stop
holds; the drawn arm is the arm's own kinematics."""

from __future__ import annotations

import math
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from armctl.arm.core import Arm
from armctl.view import geometry
from armctl.view.session import ViewSession
from tests.support.view import SO101, needs_viser, place

CONFIGS = [None, SO101, str(Path(SO101).with_name("planar-3link.toml")),
           str(Path(SO101).with_name("koch.toml"))]


def open_arm(config: str | None = None, **kw: Any) -> Arm:
    return Arm.from_config(config, dry_run=True, **kw).open()


def torque_writes(arm: Arm) -> list[Any]:
    return [inst for inst in arm.bus.sim.instructions()
            if any("torque_enable" in regs for regs in inst.registers.values())]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: Path(c).stem if c else "demo")
def test_drawn_arm_is_the_arms_own_kinematics(config: str | None) -> None:
    arm = open_arm(config)
    try:
        rng = np.random.default_rng(1)
        lo = np.array([j.min_rad for j in arm.config.joints])
        hi = np.array([j.max_rad for j in arm.config.joints])
        for _ in range(5):
            q = rng.uniform(lo, hi)
            pts = geometry.joint_points(arm, q)
            assert pts.shape[1] == 3
            np.testing.assert_allclose(pts[-1], geometry.to_3d(arm.tip(q)[None])[0], atol=1e-9)
            seg = geometry.polyline_segments(pts)
            assert seg.shape == (len(pts) - 1, 2, 3)
            np.testing.assert_allclose(seg[1:, 0], seg[:-1, 1])
    finally:
        arm.close()


def test_range_arcs_span_each_joints_range_around_it() -> None:
    arm = open_arm(None)  # planar 2-link: arcs in the z = 0 plane
    try:
        q = np.array([math.radians(20), math.radians(-30)])
        arcs = {a.joint: a for a in geometry.range_arcs(arm, q)}
        assert set(arcs) == set(arm.names)
        pts = geometry.joint_points(arm, q)
        for k, jc in enumerate(arm.config.joints):
            arc = arcs[jc.name]
            centre = pts[k]
            base = float(np.sum(q[:k]))  # the absolute angle of the link before the joint
            d0, d1 = arc.points[0] - centre, arc.points[-1] - centre
            assert math.atan2(d0[1], d0[0]) == pytest.approx(
                math.remainder(base + jc.min_rad, 2 * math.pi), abs=1e-9)
            assert math.atan2(d1[1], d1[0]) == pytest.approx(
                math.remainder(base + jc.max_rad, 2 * math.pi), abs=1e-9)
            pointer = arc.pointer[1] - arc.pointer[0]
            assert math.atan2(pointer[1], pointer[0]) == pytest.approx(base + q[k], abs=1e-9)
            assert not arc.near_limit
        at_end = q.copy()
        at_end[1] = arm.config.joints[1].max_rad - math.radians(1)
        assert {a.joint: a.near_limit for a in geometry.range_arcs(arm, at_end)} == {
            arm.names[0]: False, arm.names[1]: True}
    finally:
        arm.close()


def test_workspace_limits_drawn_when_configured_and_skipped_when_not() -> None:
    arm = open_arm(None)
    try:
        if getattr(arm.config, "workspace", None) is None:
            assert geometry.workspace_shapes(arm) == []  # no [workspace]: nothing drawn
    finally:
        arm.close()
    # the shapes armctl.plan.workspace describes (metres): a floor, a box, an upright cylinder
    ws = SimpleNamespace(dims=3, floor=-0.01, keep_out=(
        SimpleNamespace(name="monitor", kind="box", lo=(0.2, -0.1, 0.0), hi=(0.3, 0.1, 0.4)),
        SimpleNamespace(name="base column", kind="cylinder", lo=(0.0,), hi=(0.075,),
                        center=(0.0, 0.0), radius=0.03),
        SimpleNamespace(name="odd", kind="cone"),
    ))
    fake = SimpleNamespace(config=SimpleNamespace(workspace=ws, segments=(0.1, 0.1), kind="yaw"))
    shapes = {b.name: b for b in geometry.workspace_shapes(fake)}  # type: ignore[arg-type]
    assert set(shapes) == {"floor", "monitor", "base column"}  # an unknown kind: not drawn
    box, cyl, floor = shapes["monitor"], shapes["base column"], shapes["floor"]
    assert isinstance(box, geometry.Box) and isinstance(cyl, geometry.Cylinder)
    assert box.centre == pytest.approx((0.25, 0.0, 0.2))
    assert box.size == pytest.approx((0.1, 0.2, 0.4))
    assert cyl.centre == pytest.approx((0.0, 0.0, 0.0375)) and cyl.height == pytest.approx(0.075)
    assert cyl.radius == pytest.approx(0.03)
    assert isinstance(floor, geometry.Box) and floor.centre[2] + floor.size[2] / 2 == (
        pytest.approx(-0.01))
    planar = SimpleNamespace(config=SimpleNamespace(
        workspace=SimpleNamespace(dims=2, floor=-0.05, keep_out=()), segments=(0.1, 0.1),
        kind="planar"))
    (pf,) = geometry.workspace_shapes(planar)  # type: ignore[arg-type]
    assert isinstance(pf, geometry.Box) and pf.centre[1] + pf.size[1] / 2 == pytest.approx(-0.05)


def test_planning_writes_nothing_and_move_runs_the_plan() -> None:
    arm = open_arm(SO101)
    s = ViewSession(arm)
    try:
        s.poll_once(status=True)
        arm.bus.sim.clear_trace()
        plan = s.plan_joints({"shoulder_pan": math.radians(25)})
        assert plan is not None and "press Move" in s.snapshot().message
        tip = s.plan_tip([0.2, 0.05, 0.10])  # a line the real arm makes from its rest
        assert tip is not None and tip.kind == "line"
        assert arm.bus.sim.goal_writes() == [] and torque_writes(arm) == []
        assert s.move()
        s._move_thread.join(10)  # type: ignore[union-attr]
        assert s.snapshot().message.startswith("arrived"), s.snapshot().message
        assert arm.bus.sim.goal_writes()[-1][1] == tip.goal_ticks
        np.testing.assert_allclose(arm.tip(), [0.2, 0.05, 0.10], atol=2e-3)
        assert s.snapshot().plan is None  # a plan runs once
        assert not s.move() and "nothing is planned" in s.snapshot().message
    finally:
        s.close()
        arm.close()


def test_refusals_are_shown_with_their_reason_and_send_nothing() -> None:
    arm = open_arm(SO101)
    s = ViewSession(arm)
    try:
        arm.bus.sim.clear_trace()
        assert s.plan_joints({"shoulder_pan": math.radians(170)}) is None
        msg = s.snapshot().message
        assert msg.startswith("refused:") and "shoulder_pan" in msg
        assert s.plan_tip([2.0, 0.0, 0.1]) is None
        assert "reach" in s.snapshot().message
        # planned, then the arm is turned by hand: Move refuses (the CLI's drift check)
        assert s.plan_joints({"elbow_flex": math.radians(20)}) is not None
        arm.bus.sim.servos[1].turn_by_hand(200)
        assert s.move()
        s._move_thread.join(10)  # type: ignore[union-attr]
        msg = s.snapshot().message
        assert msg.startswith("refused:") and "moved" in msg and "since the move" in msg
        assert arm.bus.sim.goal_writes() == []
    finally:
        s.close()
        arm.close()


def test_stop_when_idle_holds_at_the_present_position() -> None:
    arm = open_arm(SO101)
    s = ViewSession(arm)
    try:
        place(arm, {"shoulder_pan": 12.0, "elbow_flex": -30.0})
        arm.bus.sim.clear_trace()
        s.stop()
        present = arm.bus.read_positions(list(arm.joints.ids))
        assert arm.bus.sim.goal_writes()[-1][1] == present
        assert all(arm.bus.sim.servos[i].torque_on for i in arm.joints.ids)
        assert s.snapshot().message.startswith("stopped")
    finally:
        s.close()
        arm.close()


def test_stop_during_a_move_ends_it_and_holds() -> None:
    from armctl.clock import RealClock

    arm = open_arm(SO101, clock=RealClock())
    s = ViewSession(arm)
    try:
        plan = s.plan_joints({"shoulder_pan": math.radians(90)})  # 1.5 s at 60 deg/s
        assert plan is not None
        assert s.move()
        deadline = time.monotonic() + 5
        while len(arm.bus.sim.goal_writes()) < 10 and time.monotonic() < deadline:
            time.sleep(0.01)
        s.stop()
        s._move_thread.join(10)  # type: ignore[union-attr]
        msg = s.snapshot().message
        assert msg.startswith("stopped"), msg
        pan = arm.joints.ids[0]
        last = arm.bus.sim.goal_writes()[-1][1]
        assert last[pan] != plan.goal_ticks[pan]
        q1 = arm.read_vector()
        time.sleep(0.3)
        np.testing.assert_allclose(arm.read_vector(), q1, atol=math.radians(0.2))
        assert math.degrees(q1[0]) < 80
    finally:
        s.close()
        arm.close()


def test_servo_health_where_the_bus_reports_it() -> None:
    arm = open_arm(SO101)
    s = ViewSession(arm)
    try:
        s.poll_once(status=True)
        reports = s.snapshot().servos
        assert [r.joint for r in reports] == list(arm.names)
        assert all(r.error is None and r.temperature is not None for r in reports)
        arm.bus.sim.servos[3].set_hardware_error("overheating")
        s.poll_once(status=True)
        r3 = next(r for r in s.snapshot().servos if r.servo_id == 3)
        assert r3.flags, r3
    finally:
        s.close()
        arm.close()


@needs_viser
def test_a_token_on_loopback_as_on_the_network() -> None:
    from armctl.view import start

    arm = open_arm(None)
    try:
        for host in ("127.0.0.1", "0.0.0.0", ""):
            session, server = start(arm, host=host, port=0)
            try:
                assert server.token and len(server.token) >= 16
                assert f"?token={server.token}" in server.url  # the printed URL carries it
                assert server.token not in server.page_url
                assert server.loopback == (host == "127.0.0.1")
                assert not server.authorised(None)
                assert not server.authorised(12345)  # no such connection: no token, no control
                # viser's public API everywhere but the one documented lookup of a
                # connection's request and its hook (which fail closed)
                import re

                import armctl.view.door as door
                import armctl.view.server as srv

                for mod in (srv, door):
                    src = Path(mod.__file__).read_text()
                    found = set(re.findall(r"(?<!self)\._[a-z]\w*", src))
                    assert found <= {"._websock_server", "._live_connections"}, (mod, found)
            finally:
                server.close()
                session.close()
    finally:
        arm.close()


@needs_viser
def test_a_busy_http_port_moves_on_to_the_next_free_one() -> None:
    import socket

    from armctl.view import start

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = taken.getsockname()[1]
        arm = open_arm(None)
        try:
            session, server = start(arm, port=busy)
            try:
                assert server.port != busy and f":{server.port}/" in server.url
            finally:
                server.close()
                session.close()
        finally:
            arm.close()


def test_health_reads_wait_while_a_move_streams() -> None:
    import threading

    from armctl.clock import RealClock

    arm = open_arm(SO101, clock=RealClock())
    s = ViewSession(arm, poll_hz=50, status_period=0.0)  # would read health on every poll
    calls: list[bool] = []
    real = s.read_servos

    def spy() -> Any:
        if threading.current_thread().name == "armctl-view-poll":
            calls.append(s.moving)
        return real()

    s.read_servos = spy  # type: ignore[method-assign]
    try:
        s.start()
        time.sleep(0.2)
        assert calls and not any(calls)  # idle: read
        calls.clear()
        assert s.plan_joints({"shoulder_pan": math.radians(40)}) is not None
        assert s.move()
        s._move_thread.join(10)  # type: ignore[union-attr]
        assert s.snapshot().message.startswith("arrived")
        assert not any(calls)  # never while the move was streaming
    finally:
        s.close()
        arm.close()


@needs_viser
def test_the_page_draws_the_configs_workspace() -> None:
    from armctl.view import start

    arm = open_arm(SO101)
    ws = SimpleNamespace(dims=3, floor=0.0, keep_out=(
        SimpleNamespace(name="base column", kind="cylinder", lo=(0.0,), hi=(0.075,),
                        center=(0.0, 0.0), radius=0.03),
        SimpleNamespace(name="monitor", kind="box", lo=(0.2, -0.1, 0.0), hi=(0.3, 0.1, 0.4)),
    ))
    object.__setattr__(arm.config, "workspace", ws)  # as a config with [workspace] loads it
    try:
        session, server = start(arm, port=0)
        try:
            nodes = server.workspace_nodes
            assert set(nodes) == {"floor", "base column", "monitor"}
            assert np.allclose(nodes["monitor"].position, (0.25, 0.0, 0.2))
            assert nodes["base column"].radius == pytest.approx(0.03)
        finally:
            server.close()
            session.close()
    finally:
        arm.close()


def test_sliders_span_only_the_usable_range_on_their_grid() -> None:
    from armctl.view.server import _slider_range

    arm = open_arm(SO101)
    s = ViewSession(arm)
    try:
        for jc in arm.config.joints:
            lo, hi = _slider_range(jc)
            assert jc.lo_rad - 1e-9 <= math.radians(lo) and math.radians(hi) <= jc.hi_rad + 1e-9
            assert (lo * 2).is_integer() and (hi * 2).is_integer()
            # neither end of a slider is refused for its range (the workspace may still refuse
            # a posture there); the recorded stop itself, inside the margin, is
            for end in (lo, hi):
                s.plan_joints({jc.name: math.radians(end)})
                assert "outside its range" not in s.snapshot().message, s.snapshot().message
            if jc.margin_rad > 0:
                assert s.plan_joints({jc.name: jc.max_rad}) is None
                assert "outside its range" in s.snapshot().message
    finally:
        s.close()
        arm.close()
