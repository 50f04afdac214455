"""The control loop's sync read and sync write, framed by armctl (``armctl.bus.sdk.hotpath``).

What must hold for that to be safe: every packet armctl sends is byte for byte the one the
vendor's SDK sends for the same request; the one-pass reply check takes nothing that is not
exactly every reply as it must be (any single byte changed, and it declines); what it declines
is judged by the SDK path, which still accepts a good reply it cannot place (a stuffed protocol
2.0 reply) and names a bad one; and a healthy read really takes the one-pass path (else the
speed it is there for is not there).
"""

from __future__ import annotations

from typing import Any

import dynamixel_sdk as dxl
import pytest
import scservo_sdk as scs
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from armctl.bus.protocol.frames import encode_status
from armctl.bus.sdk.hotpath import ReadFrames, Replay, WriteFrames
from armctl.bus.simbus import create_sim_bus
from armctl.clock import VirtualClock
from armctl.errors import BusError, BusTimeoutError, CorruptReplyError


class Capture:
    """A serial port that keeps what is written and answers nothing (for the SDKs' requests)."""

    def __init__(self) -> None:
        self.sent = bytearray()

    def write(self, data: Any) -> int:
        self.sent += bytes(data)
        return len(data)

    def read(self, size: int = 1) -> bytes:
        return b""

    @property
    def in_waiting(self) -> int:
        return 0

    def reset_input_buffer(self) -> None:
        pass

    def flush(self) -> None:
        pass


def sdk_port(wire: str) -> tuple[Any, Any, Any]:
    """(port, packet handler, SDK module) of the vendor SDK for ``wire``, on a Capture."""
    cap = Capture()
    if wire == "feetech":
        port = scs.PortHandler("capture")
        ph = scs.protocol_packet_handler()
        sdk: Any = scs
    else:
        port = dxl.PortHandler("capture")
        ph = dxl.PacketHandler(2.0 if wire == "dxl2" else 1.0)
        sdk = dxl
    port.ser = cap
    port.is_open = True
    port.baudrate = 1_000_000
    port.tx_time_per_byte = 0.01
    return port, ph, sdk


IDS = st.lists(st.integers(0, 253), min_size=1, max_size=20, unique=True)
SIZES = st.sampled_from([1, 2, 4])


@settings(max_examples=150, deadline=None)
@given(wire=st.sampled_from(["feetech", "dxl2"]), ids=IDS, size=SIZES,
       address=st.integers(0, 255), high=st.integers(0, 2))
def test_the_sync_read_request_is_the_sdks_byte_for_byte(
    wire: str, ids: list[int], size: int, address: int, high: int,
) -> None:
    if wire == "dxl2":
        address += 256 * high  # protocol 2.0 addresses take two bytes
    port, ph, sdk = sdk_port(wire)
    group = sdk.GroupSyncRead(port, ph, address, size)
    for sid in ids:
        assert group.addParam(sid)
    assert group.txPacket() == 0
    frames = ReadFrames(wire, address, size, ids, ["little"] * len(ids))  # type: ignore[arg-type]
    assert frames.request == bytes(port.ser.sent)


@settings(max_examples=100, deadline=None)
@given(wire=st.sampled_from(["feetech", "dxl1", "dxl2"]), sid=st.integers(0, 253), size=SIZES,
       address=st.integers(0, 255))
def test_a_single_read_request_is_the_sdks_byte_for_byte(
    wire: str, sid: int, size: int, address: int,
) -> None:
    port, ph, _ = sdk_port(wire)
    assert ph.readTx(port, sid, address, size) == 0
    frames = ReadFrames.single(wire, sid, address, size)  # type: ignore[arg-type]
    assert frames.request == bytes(port.ser.sent)


@settings(max_examples=200, deadline=None)
@given(wire=st.sampled_from(["feetech", "dxl1", "dxl2"]), size=st.sampled_from([1, 2]),
       data=st.data())
def test_a_single_reply_is_taken_whole_or_declined(
    wire: str, size: int, data: st.DataObject,
) -> None:
    sid = data.draw(st.integers(0, 253))
    value = data.draw(st.binary(min_size=size, max_size=size))
    frames = ReadFrames.single(wire, sid, 30, size)  # type: ignore[arg-type]
    good = encode_status(wire, sid, 0, value)  # type: ignore[arg-type]
    assert frames.data_of(good) == value
    at = data.draw(st.integers(0, len(good) - 1))
    byte = data.draw(st.integers(0, 255).filter(lambda b: b != good[at]))
    assert frames.data_of(good[:at] + bytes((byte,)) + good[at + 1:]) is None
    assert frames.data_of(good[:-1]) is None


@settings(max_examples=150, deadline=None)
@given(wire=st.sampled_from(["feetech", "dxl1", "dxl2"]), size=SIZES,
       address=st.integers(0, 255), data=st.data())
def test_the_sync_write_packet_is_the_sdks_byte_for_byte(
    wire: str, size: int, address: int, data: st.DataObject,
) -> None:
    ids = data.draw(st.lists(st.integers(0, 253), min_size=1, max_size=200 // (size + 1),
                             unique=True))
    values = [data.draw(st.binary(min_size=size, max_size=size)) for _ in ids]
    # a packet the protocol says to stuff is the one place the SDK is wrong (the next test)
    assume(wire != "dxl2" or b"\xff\xff\xfd" not in b"".join(values))
    port, ph, sdk = sdk_port(wire)
    group = sdk.GroupSyncWrite(port, ph, address, size)
    for sid, value in zip(ids, values, strict=True):
        assert group.addParam(sid, list(value))
    assert group.txPacket() == 0
    packet = WriteFrames(wire, address, size, ids).packet(values)  # type: ignore[arg-type]
    assert packet is not None and packet == bytes(port.ser.sent)


def test_a_protocol_2_sync_write_that_needs_stuffing_is_stuffed_where_the_sdk_forgets() -> None:
    # SDK quirk (dynamixel-sdk 4.1.0): txPacket calls addStuffing and drops its result, which
    # is a new list whenever the packet grows, so a value whose bytes hold FF FF FD (goal
    # position -131073 in extended position mode) goes out unstuffed and a servo reads a header
    # in the middle of the packet. armctl sends the stuffed packet the protocol defines, which
    # the emulated servos (armctl.bus.protocol.frames.decode_v2) and real ones unstuff.
    port, ph, _ = sdk_port("dxl2")
    group = dxl.GroupSyncWrite(port, ph, 116, 4)
    group.addParam(1, [0xFF, 0xFF, 0xFD, 0xFF])
    group.txPacket()
    packet = WriteFrames("dxl2", 116, 4, [1]).packet([b"\xff\xff\xfd\xff"])
    assert packet is not None
    assert b"\xff\xff\xfd\xfd\xff" in packet  # stuffed
    assert b"\xff\xff\xfd\xfd" not in bytes(port.ser.sent)  # the SDK's is not
    assert len(packet) == len(port.ser.sent) + 1
    from armctl.bus.protocol.frames import decode_v2

    assert decode_v2(packet).params[-4:] == b"\xff\xff\xfd\xff"  # the servo gets the value


def replies(wire: str, ids: list[int], size: int, values: list[int]) -> bytes:
    """What the servos send back, each framed as the emulated servos frame it."""
    return b"".join(encode_status(wire, sid, 0, v.to_bytes(size, "little"))  # type: ignore[arg-type]
                    for sid, v in zip(ids, values, strict=True))


@settings(max_examples=300, deadline=None)
@given(wire=st.sampled_from(["feetech", "dxl2"]), size=st.sampled_from([1, 2]),
       data=st.data())
def test_the_one_pass_check_declines_any_single_changed_byte(
    wire: str, size: int, data: st.DataObject,
) -> None:
    # sizes 1 and 2 cannot hold FF FF FD, so no reply here is stuffed (those are tested below)
    ids = data.draw(st.lists(st.integers(0, 253), min_size=1, max_size=8, unique=True))
    values = [data.draw(st.integers(0, 256**size - 1)) for _ in ids]
    frames = ReadFrames(wire, 56, size, ids, ["little"] * len(ids))  # type: ignore[arg-type]
    good = replies(wire, ids, size, values)
    assert frames.parse(good) == values
    at = data.draw(st.integers(0, len(good) - 1))
    byte = data.draw(st.integers(0, 255).filter(lambda b: b != good[at]))
    bad = good[:at] + bytes((byte,)) + good[at + 1:]
    assert frames.parse(bad) is None
    assert frames.parse(good[:-1]) is None  # one byte short
    assert frames.parse(good + b"\x00") is None  # one byte long


def test_the_one_pass_check_declines_an_error_field() -> None:
    ids, size = [1, 2], 2
    frames = ReadFrames("feetech", 56, size, ids, ["little", "little"])
    reply = encode_status("feetech", 1, 0, b"\x00\x08") + encode_status("feetech", 2, 0x20,
                                                                          b"\x00\x08")
    assert frames.parse(reply) is None  # overload bit: the SDK path raises it by name


def test_replay_gives_back_the_bytes_already_read_then_the_port() -> None:
    class Port(Capture):
        def read(self, size: int = 1) -> bytes:
            return b"xyz"[:size]

        @property
        def in_waiting(self) -> int:
            return 3

    replay = Replay(Port(), b"ab")
    assert replay.in_waiting == 5
    assert replay.read(1) == b"a"
    assert replay.read(3) == b"bxy"
    assert replay.read(2) == b"xy"


BUSES = [("feetech", None, "sts3215"), ("dynamixel", 2.0, "xl430-w250")]
SINGLE = [*BUSES, ("dynamixel", 1.0, "ax-12a"), ("feetech", None, "scs0009")]


def sim_bus(family: str, protocol: float | None, model: str) -> Any:
    bus = create_sim_bus(family, protocol=protocol, servos={i: model for i in (1, 2, 3)},
                         clock=VirtualClock())
    bus.open()
    for sid in (1, 2, 3):
        bus.sim.servo(sid).set_raw_position(1000 + 300 * sid)
    return bus


def refuse_sdk_packets(bus: Any, *names: str) -> None:
    """From here on, these packet-handler calls of the SDK fail the test."""

    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the SDK's packet code was used on the hot path")

    for name in names:
        setattr(bus._ph, name, refuse)


@pytest.mark.parametrize("family,protocol,model", BUSES, ids=[b[2] for b in BUSES])
def test_a_healthy_sync_read_and_write_never_reach_the_sdks_packet_code(
    family: str, protocol: float | None, model: str,
) -> None:
    bus = sim_bus(family, protocol, model)
    bus.set_torque([1, 2, 3], True)
    refuse_sdk_packets(bus, "rxPacket", "txPacket", "txRxPacket", "syncReadTx",
                       "syncWriteTxOnly")
    got = bus.read_positions([1, 2, 3])
    assert got == {sid: bus.sim.servo(sid).get("present_position") for sid in (1, 2, 3)}
    bus.sim.record_trace = True
    bus.write_goals({1: 1500, 2: 1600, 3: 1700})
    assert [bus.sim.servo(sid).get("goal_position") for sid in (1, 2, 3)] == [1500, 1600, 1700]
    (sent,) = [e for e in bus.sim.instructions() if e.instruction == "sync_write"]
    assert sent.ids == (1, 2, 3)
    assert dict(sent.values) == {1: 1500, 2: 1600, 3: 1700}


@pytest.mark.parametrize("family,protocol,model", SINGLE, ids=[b[2] for b in SINGLE])
def test_a_healthy_single_read_never_reaches_the_sdks_packet_code(
    family: str, protocol: float | None, model: str,
) -> None:
    # AX-12A and SCS have no sync read: their control loop is one read per servo
    bus = sim_bus(family, protocol, model)
    refuse_sdk_packets(bus, "rxPacket", "txPacket", "txRxPacket", "readTx", "readTxRx")
    assert bus.read(2, "present_position") == bus.sim.servo(2).get("present_position")
    got = bus.read_positions([1, 2, 3])
    assert got == {sid: bus.sim.servo(sid).get("present_position") for sid in (1, 2, 3)}


DECLINED = [(*b, "sync") for b in BUSES] + [(*b, "single") for b in SINGLE]


@pytest.mark.parametrize("family,protocol,model,kind", DECLINED,
                         ids=[f"{d[2]}-{d[3]}" for d in DECLINED])
def test_what_the_one_pass_check_declines_is_still_named_by_the_sdk_path(
    family: str, protocol: float | None, model: str, kind: str,
) -> None:
    bus = sim_bus(family, protocol, model)
    bus.retries = 0

    def read() -> int:
        if kind == "sync":
            return int(bus.read_positions([1, 2, 3])[2])
        return int(bus.read(2, "present_position"))

    bus.sim.faults.mute(2)
    with pytest.raises(BusTimeoutError) as err:
        read()
    assert err.value.servo_id == 2
    bus.sim.faults.unmute(2)
    bus.sim.faults.corrupt_replies(count=1, id=2)
    with pytest.raises(CorruptReplyError):
        read()
    assert read() == bus.sim.servo(2).get("present_position")


def test_a_stuffed_protocol_2_reply_is_still_a_good_reply() -> None:
    # present position -131073 is FF FF FD FF on the wire, which the servo stuffs (FF FF FD FD
    # FF): the one-pass check cannot place it, the SDK path unstuffs and takes it
    bus = sim_bus("dynamixel", 2.0, "xl430-w250")
    servo = bus.sim.servo(2)
    servo.set_raw_position(0)
    servo.set("homing_offset", -131073)
    bus.sim.record_trace = True
    got = bus.read_positions([1, 2, 3])
    assert got[2] == -131073 == servo.get("present_position")
    assert any(b"\xff\xff\xfd\xfd" in e.data for e in bus.sim.trace if e.direction == "rx")
    assert got[1] == bus.sim.servo(1).get("present_position")


def test_a_sync_write_too_long_for_the_sdk_is_refused_and_sends_nothing() -> None:
    # protocol 1.0 packets hold 250 bytes: 130 one-byte values need 7 + 2 x 130 + 1
    ids = list(range(1, 131))
    bus = create_sim_bus("dynamixel", protocol=1.0, servos={i: "mx-28" for i in ids},
                         clock=VirtualClock())
    bus.open()
    bus.sim.record_trace = True
    with pytest.raises(BusError, match="too long"):
        bus.sync_write("led", {sid: 1 for sid in ids})
    assert bus.sim.trace == []
    assert all(bus.sim.servo(sid).get("led") == 0 for sid in ids)


@pytest.mark.parametrize("wire,size,count", [("feetech", 1, 121), ("feetech", 1, 122),
                                             ("dxl1", 2, 80), ("dxl1", 2, 81),
                                             ("dxl2", 4, 202), ("dxl2", 4, 203)])
def test_the_longest_sync_write_is_the_longest_the_sdk_sends(
    wire: str, size: int, count: int,
) -> None:
    port, ph, sdk = sdk_port(wire)
    group = sdk.GroupSyncWrite(port, ph, 30, size)
    ids = list(range(count))
    for sid in ids:
        group.addParam(sid, [7] * size)
    try:
        sdk_sends = group.txPacket() == 0
    except IndexError:  # dynamixel-sdk 4.1.0's addStuffing overruns its buffer instead
        sdk_sends = False
    packet = WriteFrames(wire, 30, size, ids).packet([bytes([7] * size)] * count)  # type: ignore[arg-type]
    assert (packet is not None) == sdk_sends
    assert packet is None or packet == bytes(port.ser.sent)
