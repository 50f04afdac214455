"""The protocol's schema and the lease, without a network: any bytes decode to a message or a
``ProtocolError`` (never anything else), errors cross the wire as their own types, and the
lease's epochs and expiry hold whatever order things happen in."""

from __future__ import annotations

import json
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from armctl import errors
from armctl.remote import protocol as p
from armctl.remote.lease import Lease

JSONS = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=10), inner,
                                                                max_size=5),
    max_leaves=20)


@given(st.binary(max_size=300))
def test_any_bytes_are_a_message_or_a_protocol_error(data: bytes) -> None:
    for decode in (p.decode_cmd, p.decode_ctl, p.decode_target):
        try:
            decode(data)
        except p.ProtocolError as exc:
            assert exc.exit_code == 2 and exc.message


@given(st.sampled_from(["move_to", "jog", "move_joints", "acquire", "stop", "gripper"]),
       st.dictionaries(st.sampled_from(["client", "epoch", "seq", "target", "joint", "delta",
                                        "targets", "fraction", "x"]), JSONS, max_size=6))
def test_json_objects_are_typed_or_refused(op: str, fields: dict[str, Any]) -> None:
    data = json.dumps({"op": op, **fields}).encode()
    for decode in (p.decode_cmd, p.decode_ctl):
        try:
            msg = decode(data)
        except p.ProtocolError:
            continue
        # what decoded is typed as the schema says: nothing else reaches the arm
        assert isinstance(msg.client, str) and 1 <= len(msg.client) <= 96
        if isinstance(msg, p.MoveTo):
            assert all(isinstance(v, float) for v in msg.target) and len(msg.target) <= 8
        if isinstance(msg, p.Jog):
            assert isinstance(msg.delta, float) and isinstance(msg.joint, str)


def test_oversized_is_refused_before_parsing() -> None:
    with pytest.raises(p.ProtocolError, match="at most"):
        p.decode_cmd(b" " * (p.MAX_PAYLOAD + 1))


@pytest.mark.parametrize("exc", [
    errors.JointLimitError("joint 'elbow' out of range", joint="elbow"),
    errors.UnreachableError("too far"),
    errors.CalibrationError("not calibrated", hint="calibrate it"),
    errors.BusTimeoutError("servo 3 did not answer", servo_id=3),
    errors.WorkspaceError("below the floor", point="the tip"),
    p.ControlHeldError("held by x"),
    errors.MotionError("too short", hint="leave duration out", param="duration"),
])
def test_errors_cross_the_wire_as_their_own_type(exc: errors.ArmError) -> None:
    info = json.loads(p.encode(p.error_info(exc)))
    back = p.error_from(info, "lab/arm1")
    assert type(back) is type(exc)
    assert back.message == exc.message and back.hint == exc.hint
    assert back.exit_code == exc.exit_code and str(back) == str(exc)
    assert getattr(back, "joint", None) == getattr(exc, "joint", None)
    assert getattr(back, "servo_id", None) == getattr(exc, "servo_id", None)
    assert back.params == exc.params  # the client's CLI spells them as its options


@pytest.mark.parametrize("params", ["duration", ["--duration"], ["a b"], ["x" * 41], [3],
                                    ["p"] * 9])
def test_a_reply_s_parameters_are_checked(params: Any) -> None:
    """Only a short list of plain identifiers is spelled; anything else from the wire is
    dropped, the message kept."""
    back = p.error_from({"type": "MotionError", "message": "x", "params": params}, "lab/arm1")
    assert back.params == () and back.message == "x"
    ok = p.error_from({"type": "MotionError", "message": "x", "params": ["duration", "path"]},
                      "lab/arm1")
    assert ok.params == ("duration", "path")


def test_an_unknown_error_type_is_a_remote_error() -> None:
    back = p.error_from({"type": "os.system", "message": "x"}, "lab/arm1")
    assert type(back) is p.RemoteError


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_lease_one_holder_epochs_and_expiry() -> None:
    c = Clock()
    lease = Lease(1.0, clock=c, name="lab/arm1")
    a = lease.acquire("a")
    with pytest.raises(p.ControlHeldError, match="controlled by a"):
        lease.acquire("b")
    with pytest.raises(p.ControlHeldError):
        lease.heard("b", a.epoch)
    c.t = 0.9
    lease.heard("a", a.epoch)
    c.t = 1.8
    assert lease.holder() is not None and lease.silent_for("a", a.epoch) == pytest.approx(0.9)
    c.t = 2.0
    assert lease.holder() is None  # not renewed for 1.1 s
    with pytest.raises(p.LeaseLostError, match="expired"):
        lease.heard("a", a.epoch)
    b = lease.acquire("b")
    assert b.epoch > a.epoch
    assert lease.silent_for("a", a.epoch) == float("inf")


@given(st.lists(st.tuples(st.sampled_from(["acquire", "heard", "release", "end", "tick"]),
                          st.sampled_from(["a", "b"]), st.floats(0, 2)), max_size=40))
def test_lease_epochs_never_repeat_and_only_the_holder_is_heard(
        steps: list[tuple[str, str, float]]) -> None:
    c = Clock()
    lease = Lease(1.0, clock=c)
    granted: dict[int, str] = {}
    epochs: dict[str, int] = {}
    for op, who, dt in steps:
        if op == "tick":
            c.t += dt
        elif op == "acquire":
            try:
                h = lease.acquire(who)
            except p.ControlHeldError:
                assert lease.holder() is not None and lease.holder().client != who
                continue
            assert granted.setdefault(h.epoch, who) == who  # an epoch is one client's
            epochs[who] = h.epoch
        elif op == "heard":
            e = epochs.get(who, 0)
            try:
                lease.heard(who, e)
            except (p.ControlHeldError, p.LeaseLostError):
                h = lease.holder()
                assert h is None or (h.client, h.epoch) != (who, e)
            else:
                assert lease.holder() is not None and lease.holder().client == who
        elif op == "release":
            lease.release(who, epochs.get(who, 0))
        else:
            lease.end("test")
            assert lease.holder() is None
