"""Property tests: no byte string crashes the framer or the decoders (only CorruptReplyError), and
what the encoders build, the decoders read back."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armctl.bus.protocol import (
    WIRES,
    Framer,
    Wire,
    decode,
    encode_instruction,
    encode_status,
    parse_instruction,
    stuff,
    unstuff,
)
from armctl.bus.protocol import instructions as inst
from armctl.bus.sim import SimWire
from armctl.clock import VirtualClock
from armctl.errors import CorruptReplyError

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
wires = st.sampled_from(WIRES)
ids = st.integers(0, 0xFD)
payloads = st.binary(max_size=60)
# bytes rich in header bytes, so the framer meets plenty of false starts
noisy = st.lists(
    st.sampled_from([0xFF, 0xFD, 0x00, 0x01, 0x02, 0x55, 0x03]) | st.integers(0, 255), max_size=200
).map(bytes)


@FAST
@given(wires, noisy, st.lists(st.integers(1, 17), max_size=20))
def test_framer_never_crashes(wire: Wire, data: bytes, cuts: list[int]) -> None:
    framer = Framer(wire)
    at = 0
    for cut in cuts:
        for frame in framer.feed(data[at : at + cut]):
            _decode_or_typed_error(wire, frame)
        at += cut
    for frame in framer.feed(data[at:]):
        _decode_or_typed_error(wire, frame)
    assert framer.pending <= len(data)
    assert all(isinstance(e, CorruptReplyError) for e in framer.errors)


def _decode_or_typed_error(wire: Wire, frame: bytes) -> None:
    for status in (True, False):
        try:
            packet = decode(wire, frame, status=status)
        except CorruptReplyError:
            continue
        if not packet.is_status:
            with contextlib.suppress(CorruptReplyError):
                parse_instruction(packet)


@FAST
@given(wires, st.binary(max_size=80), st.booleans())
def test_decode_random_bytes_only_typed_errors(wire: Wire, data: bytes, status: bool) -> None:
    try:
        packet = decode(wire, data, status=status)
    except CorruptReplyError:
        return
    with contextlib.suppress(CorruptReplyError):
        parse_instruction(packet)


@FAST
@given(wires, ids, st.integers(0, 0xFF), payloads)
def test_instruction_round_trip(wire: Wire, servo_id: int, code: int, params: bytes) -> None:
    frame = encode_instruction(wire, servo_id, code, params)
    packet = decode(wire, frame, status=False)
    assert (packet.id, packet.code, packet.params) == (servo_id, code, params)
    assert Framer(wire).feed(frame) == [frame]


@FAST
@given(wires, ids, st.integers(0, 0x7F), payloads)
def test_status_round_trip(wire: Wire, servo_id: int, error: int, params: bytes) -> None:
    packet = decode(wire, encode_status(wire, servo_id, error, params), status=True)
    assert (packet.id, packet.error, packet.params) == (servo_id, error, params)


@FAST
@given(wires, ids, st.integers(0, 0x7F), payloads, st.integers(0, 200))
def test_truncated_or_flipped_frames_are_typed_errors(
    wire: Wire, servo_id: int, error: int, params: bytes, where: int
) -> None:
    frame = encode_status(wire, servo_id, error, params)
    cut = frame[: where % len(frame)]
    with pytest.raises(CorruptReplyError):
        decode(wire, cut, status=True)
    i = where % len(frame)
    flipped = frame[:i] + bytes((frame[i] ^ 0x5A,)) + frame[i + 1 :]
    try:
        packet = decode(wire, flipped, status=True)
    except CorruptReplyError:
        return
    # a flip the check cannot see would be a checksum collision: not with one flipped byte
    pytest.fail(f"undetected corruption at byte {i}: {packet}")


@FAST
@given(st.binary(max_size=100))
def test_stuffing_round_trip(body: bytes) -> None:
    stuffed = stuff(body)
    assert unstuff(stuffed) == body
    assert b"\xff\xff\xfd\x00" not in stuffed  # so a stuffed body never looks like a header


@FAST
@given(
    st.sampled_from(["dxl2", "feetech"]),
    st.integers(0, 250),
    st.integers(1, 4),
    st.dictionaries(st.integers(0, 252), st.binary(min_size=4, max_size=4), min_size=1, max_size=8),
)
def test_sync_write_round_trip(wire: Wire, address: int, size: int, data: dict[int, bytes]) -> None:
    chunks = {k: v[:size] for k, v in data.items()}
    parsed = parse_instruction(decode(wire, inst.sync_write(wire, address, size, chunks)))
    assert (parsed.address, parsed.size, dict(parsed.data)) == (address, size, chunks)


@settings(max_examples=60, deadline=None)
@given(
    st.sampled_from(
        [
            ("dynamixel", 2.0, "xl430-w250"),
            ("dynamixel", 1.0, "ax-12a"),
            ("feetech", None, "sts3215"),
        ]
    ),
    noisy,
)
def test_sim_wire_survives_garbage(spec: tuple[str, float | None, str], data: bytes) -> None:
    family, protocol, model = spec
    wire = SimWire(family, protocol, {1: model, 2: model}, clock=VirtualClock())
    wire.write(data)
    # the servos still answer a proper ping afterwards, once the garbage is flushed out
    wire._framer.reset()
    wire.reset_input_buffer()
    wire.write(inst.ping(wire.wire, 1))
    reply = wire.read(100)
    assert decode(wire.wire, reply, status=True).id == 1
