"""Every command of a served arm, and its refusals, through the same checks as the CLI: a server
in this process (its simulated wire watched here) and clients each with their own Zenoh
session, connected over loopback TCP."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.errors import (
    CalibrationError,
    JointLimitError,
    KinematicsError,
    MotionError,
    MoveInterrupted,
    UnreachableError,
    WorkspaceError,
)
from armctl.remote import connect
from armctl.remote import protocol as p
from tests.remote.conftest import sim_config


def client(served: Any, **kw: Any) -> Any:
    return connect(served.name, endpoints=[served.endpoint], **kw)


def test_move_to_puts_the_tip_there_on_the_wire(serve_arm: Any) -> None:
    served = serve_arm()
    with client(served) as arm:
        assert arm.names == served.arm.names
        target = [0.2, 0.05, 0.1]
        r = arm.move_to(target)
        assert r["arrived"] is True
        # IK checked by FK, on the goals the servos actually received
        tip = served.arm.tip(served.goal_angles())
        assert np.allclose(tip, target, atol=2e-3), tip
        # the state the client reads is the arm's read position
        q = arm.read_vector()
        assert np.allclose(arm.read_pose(), target, atol=3e-3)
        assert np.allclose(q, served.arm.read_vector(), atol=math.radians(1))


def test_plan_only_writes_nothing(serve_arm: Any) -> None:
    served = serve_arm()
    before = served.goal_ticks()
    with client(served) as arm:
        r = arm.plan_move_to([0.2, 0.05, 0.1])
        assert r["plan"]["steps"] > 10
        assert r["plan"]["target_mm"] == [200.0, 50.0, 100.0]
    assert served.goal_ticks() == before


def test_jog_home_gripper_move_joints(serve_arm: Any) -> None:
    served = serve_arm()
    names = served.arm.names
    with client(served) as arm:
        arm.move_joints({"shoulder_pan": math.radians(20)}, duration=1.0)
        assert served.goal_angles()[0] == pytest.approx(math.radians(20), abs=math.radians(0.2))
        arm.jog("shoulder_pan", math.radians(-10))
        assert served.goal_angles()[0] == pytest.approx(math.radians(10), abs=math.radians(0.2))
        arm.gripper(0.5)
        lo, hi = served.arm.joints.lower[-1], served.arm.joints.upper[-1]
        g = served.goal_angles()[names.index("gripper")]
        assert lo < g < hi and g != pytest.approx(0.0, abs=math.radians(1))
        arm.home()
        home = served.arm.plan_home().goal
        assert np.allclose(served.goal_angles(), home, atol=math.radians(0.3))


@pytest.mark.parametrize(("call", "error"), [
    (lambda a: a.move_to([0.9, 0.05, 0.1]), UnreachableError),
    (lambda a: a.move_to([0.2, 0.05, -0.05]), KinematicsError),  # below the table
    (lambda a: a.move_joints({"shoulder_pan": math.radians(170)}), JointLimitError),
    (lambda a: a.jog("shoulder_pan", math.radians(400)), JointLimitError),
])
def test_refusals_keep_their_type_and_write_nothing(serve_arm: Any, call: Any,
                                                    error: type) -> None:
    served = serve_arm()
    before = served.goal_ticks()
    n = len(served.goals)
    with client(served) as arm, pytest.raises(error) as exc:
        call(arm)
    assert exc.value.message  # the server's words, not a generic one
    assert served.goal_ticks() == before and len(served.goals) == n


def test_workspace_refusal_is_a_workspace_error(serve_arm: Any) -> None:
    served = serve_arm()
    with client(served) as arm, pytest.raises(WorkspaceError) as exc:
        arm.move_to([0.2, 0.05, -0.02], path="joint")  # 20 mm below the table
    assert exc.value.exit_code == 4 and "below the floor" in exc.value.message


def test_calibration_gate(serve_arm: Any, tmp_path: Path) -> None:
    """A config marked needs_calibration, not a dry run: every move is refused, nothing is
    written; a read still works."""
    served = serve_arm(sim_config(tmp_path), dry_run=False)
    before = served.goal_ticks()
    with client(served) as arm:
        with pytest.raises(CalibrationError) as exc:
            arm.move_to([0.2, 0.05, 0.1])
        assert exc.value.exit_code == 7 and "not calibrated" in exc.value.message
        with pytest.raises(CalibrationError):
            arm.follow().start()
        assert len(arm.read_joints()) == 6
    assert served.goal_ticks() == before


def test_one_client_in_control_others_read_only(serve_arm: Any) -> None:
    served = serve_arm()
    with client(served) as a, client(served) as b:
        a.acquire()
        with pytest.raises(p.ControlHeldError) as exc:
            b.move_joints({"shoulder_pan": 0.3})
        assert a.client in exc.value.message and exc.value.exit_code == 6
        assert b.read_joints()  # reading needs no control
        deadline = time.monotonic() + 5  # the states published since the grant say so too
        while (b.state().get("holder") or {}).get("client") != a.client:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        a.release()
        b.move_joints({"shoulder_pan": 0.2}, duration=0.5)  # free again: b takes it
        assert served.goal_angles()[0] == pytest.approx(0.2, abs=0.005)


def test_stop_from_a_second_client_holds_a_move(serve_arm: Any) -> None:
    served = serve_arm()
    with client(served) as a, client(served) as b:
        errors: list[BaseException] = []

        def move() -> None:
            try:
                a.move_joints({"shoulder_pan": math.radians(60)}, duration=4.0)
            except BaseException as exc:
                errors.append(exc)

        t = threading.Thread(target=move)
        t.start()
        while served.goal_angles()[0] < math.radians(5):
            time.sleep(0.01)
        b.stop()  # b holds no lease: stop is always accepted
        t_stop = time.monotonic()
        t.join(timeout=10)
        assert len(errors) == 1 and isinstance(errors[0], MoveInterrupted)
        assert "stop" in errors[0].message
        held = served.goal_ticks()
        time.sleep(0.3)
        assert served.goal_ticks() == held
        last_change = served.goals[-1][0]
        assert last_change - t_stop < 1.0  # the next control step, generously
        assert served.goal_angles()[0] < math.radians(55)


def test_a_lease_of_an_old_epoch_is_refused(serve_arm: Any) -> None:
    served = serve_arm()
    with client(served) as a:
        old = a.acquire()
        a.release()
        new = a.acquire()
        assert new > old
        a.epoch = old  # a command sent under the old lease (a delayed packet, a replay)
        with pytest.raises(p.LeaseLostError):
            a.command("move_joints", targets={"shoulder_pan": 0.1})
        a.epoch = new
        seq = 10**6
        a._seq = iter(range(seq, seq + 10))
        a.command("move_joints", targets={"shoulder_pan": 0.05}, duration=0.5)
        a._seq = iter(range(5, 10))  # a lower sequence number under the same lease: replayed
        with pytest.raises(p.LeaseLostError, match="never replayed"):
            a.command("move_joints", targets={"shoulder_pan": 0.1})
    assert served.goal_angles()[0] == pytest.approx(0.05, abs=0.005)


def test_follow_streams_within_limits_and_refuses_out_of_range(serve_arm: Any) -> None:
    served = serve_arm()
    with client(served) as arm:
        # the rest pose rests a hair outside wrist_flex's range: a target must be inside
        lo = np.radians([arm.info["ranges_deg"][n][0] for n in arm.names]) + 0.01
        hi = np.radians([arm.info["ranges_deg"][n][1] for n in arm.names]) - 0.01
        q0 = np.clip(arm.read_vector(), lo, hi)
        with arm.follow() as f:
            goal = q0.copy()
            goal[0] = math.radians(30)
            f.set_vector(goal)
            t0 = time.monotonic()
            f.wait(timeout=10)
            took = time.monotonic() - t0
            # 30 deg at <= 60 deg/s (so101's limit): at least 0.5 s, never a jump
            assert took >= 0.45
            steps = np.diff([g[1][0] for g in served.goals])
            assert np.max(np.abs(steps)) <= served.arm.config.motion.max_step * \
                served.arm.joints.scale[0] + 1
            bad = goal.copy()
            bad[0] = math.radians(175)
            deadline = time.monotonic() + 5  # refused on the server; said by a later set_*
            with pytest.raises(JointLimitError, match="shoulder_pan"):
                while time.monotonic() < deadline:
                    f.set_vector(bad)
                    time.sleep(0.05)
        assert served.goal_angles()[0] == pytest.approx(math.radians(30), abs=math.radians(0.5))


@pytest.mark.parametrize("offset", [1000.0, -1000.0])
def test_clock_offset_is_estimated(serve_arm: Any, offset: float) -> None:
    """A server whose clock is 1000 s ahead or behind (another host): the client's estimate
    finds it, within half the round trip, and its states are then fresh, neither 1000 s in the
    future nor 1000 s old."""
    served = serve_arm(clock=lambda: time.monotonic() + offset)
    with client(served) as arm:
        assert abs(arm.offset - offset) <= arm.rtt / 2 + 1e-3
        assert arm.read_joints()
        age = arm.server_now() - arm.state()["read_t"]
        assert -0.05 < age < 0.5


def test_stale_state_is_not_acted_on(serve_arm: Any) -> None:
    served = serve_arm()
    with client(served, max_state_age=0.5) as arm:
        assert arm.read_joints()
        arm.offset += 5.0  # as if the newest state were 5 s old at the server's clock
        with pytest.raises(p.StaleStateError, match="old"):
            arm.read_joints()


MALFORMED = [
    b"not json", b"[1, 2]", b'{"op": "move_to"}', b'{"op": "explode", "client": "x"}',
    b'{"op": "move_to", "client": "x", "target": "far"}',
    b'{"op": "jog", "client": "x", "joint": "shoulder_pan", "delta": 1, "extra": 1}',
    b'{"op": "jog", "client": "' + b"x" * 500 + b'", "joint": "a", "delta": 1}',
    b'{"op": "move_to", "client": "x", "target": [' + b"1," * 40000 + b'1]}',  # > 16 KiB
]


def test_malformed_and_oversized_payloads_are_refused(serve_arm: Any) -> None:
    served = serve_arm()
    before = served.goal_ticks()
    with client(served) as arm:
        for leaf in ("cmd", "ctl"):
            for payload in MALFORMED:
                replies = list(arm.session.get(p.key(served.name, leaf), payload=payload,
                                               timeout=5))
                assert len(replies) == 1
                data = p.decode_json(bytes(replies[0].ok.payload.to_bytes()), "reply")
                assert data["ok"] is False and data["error"]["type"] == "ProtocolError"
                assert data["error"]["exit_code"] == 2
                if len(payload) > p.MAX_PAYLOAD:
                    assert "refused: at most" in data["error"]["message"]
        # garbage on the stream's key is dropped, counted, and moves nothing
        refused = served.server.refused
        for payload in MALFORMED:
            arm.session.put(p.key(served.name, "target"), payload)
        deadline = time.monotonic() + 5
        while served.server.refused < refused + len(MALFORMED):
            assert time.monotonic() < deadline
            time.sleep(0.02)
        assert served.goal_ticks() == before
        # and the server keeps serving
        arm.move_joints({"shoulder_pan": 0.1}, duration=1.0)
    assert served.goal_ticks() != before


def test_stop_and_time_keys_take_only_their_own_messages(serve_arm: Any) -> None:
    """``NAME/stop`` and ``NAME/time`` are open to read-only clients (docs/remote.md): junk, and
    any other message (a lease taken through them), is refused there, and the server serves on."""
    served = serve_arm()
    before = served.goal_ticks()
    with client(served) as arm:
        other = [b'{"op": "acquire", "client": "x"}', b'{"op": "release", "client": "x", '
                 b'"epoch": 1}']
        for leaf, own in (("stop", b'{"op": "time", "client": "x"}'),
                          ("time", b'{"op": "stop", "client": "x"}')):
            for payload in [*MALFORMED, *other, own]:
                replies = list(arm.session.get(p.key(served.name, leaf), payload=payload,
                                               timeout=5))
                assert len(replies) == 1
                data = p.decode_json(bytes(replies[0].ok.payload.to_bytes()), "reply")
                assert data["ok"] is False and data["error"]["type"] == "ProtocolError", \
                    (leaf, payload[:40], data)
        assert served.server.lease.holder() is None  # no lease was taken through them
        assert served.goal_ticks() == before
        assert arm.stop()["stopped"] is True
        arm.move_joints({"shoulder_pan": 0.1}, duration=0.5)
    assert served.goal_angles()[0] == pytest.approx(0.1, abs=0.005)


def test_stop_ends_a_stream_and_it_stays_ended(serve_arm: Any) -> None:
    served = serve_arm()
    with client(served) as a, client(served) as b:
        lo = np.radians([a.info["ranges_deg"][n][0] for n in a.names]) + 0.01
        hi = np.radians([a.info["ranges_deg"][n][1] for n in a.names]) - 0.01
        q = np.clip(a.read_vector(), lo, hi)
        with a.follow() as f:
            q[0] = math.radians(40)
            f.set_vector(q)
            while served.goal_angles()[0] < math.radians(5):
                time.sleep(0.01)
            b.stop()
            time.sleep(0.3)
            held = served.goal_ticks()
            assert served.goal_angles()[0] < math.radians(38)
            with pytest.raises(MotionError, match="stream ended"):
                for _ in range(50):
                    f.set_vector(q)
                    time.sleep(0.02)
            time.sleep(0.3)
            assert served.goal_ticks() == held


def test_two_servers_under_one_name_are_refused(serve_arm: Any) -> None:
    """Two arms served as lab/arm1 by mistake (each on its own endpoint, so neither saw the
    other): a client that reaches both refuses to drive either: a command would move both."""
    a = serve_arm()
    b = serve_arm()
    before = (a.goal_ticks(), b.goal_ticks())
    with pytest.raises(p.RemoteError, match="2 servers answer as lab/arm1"):
        connect("lab/arm1", endpoints=[a.endpoint, b.endpoint])
    assert (a.goal_ticks(), b.goal_ticks()) == before


def test_a_second_server_it_can_see_is_refused(serve_arm: Any) -> None:
    from armctl.errors import UsageError
    from armctl.remote.net import open_session
    from armctl.remote.server import ArmServer

    served = serve_arm()
    session = open_session(connect=[served.endpoint])
    try:
        time.sleep(0.2)
        with pytest.raises(UsageError, match="already served"):
            ArmServer(served.arm, session, served.name)
    finally:
        session.close()


def test_torque_off_and_on_holding_where_it_is(serve_arm: Any) -> None:
    served = serve_arm()
    wire = served.arm.bus.sim
    ids = served.arm.joints.ids
    with client(served) as arm:
        arm.set_torque(False)
        assert not any(wire.servos[sid].torque_on for sid in ids)
        wire.servos[ids[0]].turn_by_hand(200)  # moved by hand while limp
        arm.set_torque(True)
        assert all(wire.servos[sid].torque_on for sid in ids)
        # it holds where it was put, not where its old goal was
        present = served.present_angles()
        assert np.allclose(served.goal_angles(), present, atol=math.radians(0.5))
