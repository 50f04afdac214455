"""Behaviour of the emulated servos, driven with raw packets through SimWire on a VirtualClock."""

from __future__ import annotations

import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.bus.protocol import Packet, decode
from armctl.bus.protocol import instructions as inst
from armctl.bus.sim import SimWire
from armctl.clock import VirtualClock
from armctl.errors import ConfigError, UnknownModelError, UnsupportedError


def make(
    family: str = "dynamixel", protocol: float | None = 2.0, model: str = "xl430-w250", n: int = 2
) -> tuple[SimWire, VirtualClock]:
    clock = VirtualClock()
    return SimWire(family, protocol, {i: model for i in range(1, n + 1)}, clock=clock), clock


def txrx(wire: SimWire, frame: bytes) -> list[Packet]:
    """Send one packet, return every status packet that came back."""
    wire.reset_input_buffer()
    wire.write(frame)
    data = wire.read(10_000)
    out = []
    from armctl.bus.protocol import Framer

    for f in Framer(wire.wire).feed(data):
        out.append(decode(wire.wire, f, status=True))
    return out


def le(value: int, size: int) -> bytes:
    return value.to_bytes(size, "little", signed=value < 0)


# --- motion and torque ---------------------------------------------------------------------------


def test_xl430_moves_at_profile_speed() -> None:
    wire, clock = make()
    servo = wire.servos[1]
    txrx(wire, inst.write("dxl2", 1, 112, le(100, 4)))  # profile velocity 100 -> 1563.3 ticks/s
    txrx(wire, inst.write("dxl2", 1, 64, b"\x01"))
    txrx(wire, inst.write("dxl2", 1, 116, le(2048 + 1563, 4)))
    clock.advance(0.5)
    assert servo.get("present_position") == pytest.approx(2048 + 0.5 * 1563.3, abs=1)
    assert servo.get("moving") == 1
    assert servo.get("present_velocity") == 100
    clock.advance(0.6)
    assert servo.get("present_position") == 2048 + 1563
    assert servo.get("moving") == 0
    assert servo.get("present_velocity") == 0


def test_profile_zero_means_max_speed() -> None:
    wire, clock = make()
    servo = wire.servos[1]
    servo.set("torque_enable", 1)
    txrx(wire, inst.write("dxl2", 1, 116, le(0, 4)))
    clock.advance(0.1)
    assert servo.get("present_position") == round(2048 - 0.1 * servo.model.max_speed)


def test_no_motion_with_torque_off_until_enabled() -> None:
    wire, clock = make()
    servo = wire.servos[1]
    txrx(wire, inst.write("dxl2", 1, 116, le(3000, 4)))
    clock.advance(5)
    assert servo.get("present_position") == 2048
    txrx(wire, inst.write("dxl2", 1, 64, b"\x01"))
    clock.advance(5)
    assert servo.get("present_position") == 3000
    txrx(wire, inst.write("dxl2", 1, 64, b"\x00"))
    servo.turn_by_hand(-100)
    clock.advance(1)
    assert servo.get("present_position") == 2900  # limp: stays where the hand left it


def test_sts_goal_position_turns_torque_on() -> None:
    wire, clock = make("feetech", None, "sts3215")
    servo = wire.servos[1]
    assert servo.get("torque_enable") == 0
    txrx(wire, inst.write("feetech", 1, 42, le(1000, 2)))
    assert servo.get("torque_enable") == 1
    clock.advance(2)
    assert servo.get("present_position") == 1000


def test_sts_goal_beyond_limit_stops_at_limit() -> None:
    wire, clock = make("feetech", None, "sts3215")
    servo = wire.servos[1]
    servo.set("max_position_limit", 3000)
    txrx(wire, inst.write("feetech", 1, 42, le(4000, 2)))
    clock.advance(5)
    assert servo.get("present_position") == 3000


def test_dynamixel_goal_outside_limits_is_refused() -> None:
    wire, _ = make()
    servo = wire.servos[1]
    servo.set("max_position_limit", 3000)
    servo.set("torque_enable", 1)
    (reply,) = txrx(wire, inst.write("dxl2", 1, 116, le(3500, 4)))
    assert reply.error == 6  # data limit error
    assert servo.get("goal_position") == 2048


def test_ax_goal_outside_angle_limits_sets_angle_limit_bit() -> None:
    wire, _ = make("dynamixel", 1.0, "ax-12a")
    wire.servos[1].set("max_position_limit", 800)
    (reply,) = txrx(wire, inst.write("dxl1", 1, 30, le(900, 2)))
    assert reply.error & 2
    assert wire.servos[1].get("goal_position") == 512


# --- EEPROM rules --------------------------------------------------------------------------------


def test_dynamixel_eeprom_write_needs_torque_off_and_persists() -> None:
    wire, _ = make()
    servo = wire.servos[1]
    servo.set("torque_enable", 1)
    (reply,) = txrx(wire, inst.write("dxl2", 1, 9, b"\x00"))  # return delay (EEPROM)
    assert reply.error == 7  # access error
    assert servo.get("return_delay") == 250
    servo.set("torque_enable", 0)
    (reply,) = txrx(wire, inst.write("dxl2", 1, 9, b"\x00"))
    assert reply.error == 0
    servo.power_cycle()
    assert servo.get("return_delay") == 0


def test_dynamixel_read_only_and_out_of_range_writes() -> None:
    wire, _ = make()
    (reply,) = txrx(wire, inst.write("dxl2", 1, 132, le(5, 4)))  # present position
    assert reply.error == 7
    (reply,) = txrx(wire, inst.write("dxl2", 1, 64, b"\x05"))  # torque enable max 1
    assert reply.error == 4
    (reply,) = txrx(wire, inst.write("dxl2", 1, 116, b"\x00\x08"))  # half a register
    assert reply.error == 5


def test_feetech_lock_decides_persistence() -> None:
    wire, _ = make("feetech", None, "sts3215")
    servo = wire.servos[1]
    assert servo.get("lock") == 1
    txrx(wire, inst.write("feetech", 1, 7, b"\x05"))  # return delay, locked
    assert servo.get("return_delay") == 5  # takes effect ...
    servo.power_cycle()
    assert servo.get("return_delay") == 0  # ... but is not saved
    txrx(wire, inst.write("feetech", 1, 55, b"\x00"))  # unlock
    txrx(wire, inst.write("feetech", 1, 7, b"\x05"))
    servo.power_cycle()
    assert servo.get("return_delay") == 5
    assert servo.get("lock") == 1  # RAM: locked again after power-up


def test_power_cycle_resets_ram() -> None:
    wire, _ = make()
    servo = wire.servos[1]
    servo.set("torque_enable", 1)
    servo.set("led", 1)
    servo.set("homing_offset", 100)  # an EEPROM poke persists
    servo.power_cycle()
    assert (servo.get("torque_enable"), servo.get("led"), servo.get("homing_offset")) == (0, 0, 100)
    assert servo.get("goal_position") == servo.get("present_position")


# --- positions and homing offsets ----------------------------------------------------------------


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 4095), st.integers(-2047, 2047))
def test_sts_homing_offset(raw: int, offset: int) -> None:
    wire, _ = make("feetech", None, "sts3215", n=1)
    servo = wire.servos[1]
    servo.set_raw_position(raw)
    txrx(wire, inst.write("feetech", 1, 55, b"\x00"))
    magnitude = abs(offset) | (0x800 if offset < 0 else 0)  # sign-magnitude, bit 11
    txrx(wire, inst.write("feetech", 1, 31, le(magnitude, 2)))
    assert servo.memory[31:33] == le(magnitude, 2)
    assert servo.get("homing_offset") == offset
    (reply,) = txrx(wire, inst.read("feetech", 1, 56, 2))
    assert int.from_bytes(reply.params, "little") == (raw - offset) % 4096


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 4095), st.integers(-100_000, 100_000))
def test_dynamixel_homing_offset(raw: int, offset: int) -> None:
    wire, _ = make(n=1)
    servo = wire.servos[1]
    servo.set_raw_position(raw)
    txrx(wire, inst.write("dxl2", 1, 20, le(offset, 4)))
    (reply,) = txrx(wire, inst.read("dxl2", 1, 132, 4))
    assert int.from_bytes(reply.params, "little", signed=True) == raw + offset


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 4095), st.integers(-10_000, 10_000))
def test_turn_by_hand_wraps_like_an_encoder(start: int, delta: int) -> None:
    wire, _ = make(n=1)
    servo = wire.servos[1]
    servo.set_raw_position(start)
    servo.turn_by_hand(delta)
    assert servo.get("present_position") == (start + delta) % 4096
    assert 0 <= servo.raw_position < 4096


def test_ax_encoder_wraps_at_1024() -> None:
    wire, _ = make("dynamixel", 1.0, "ax-12a")
    servo = wire.servos[1]
    servo.set_raw_position(1000)
    servo.turn_by_hand(50)
    assert servo.get("present_position") == 26


# --- the wire ------------------------------------------------------------------------------------


def test_return_delay_and_byte_time_in_reply_stamps() -> None:
    wire, _ = make(n=2)
    wire.servos[1].set("return_delay", 250)  # 500 us
    wire.servos[2].set("return_delay", 0)
    request = inst.sync_read("dxl2", 132, 4, [1, 2])
    txrx(wire, request)
    (id1, t1), (id2, t2) = wire.reply_times
    byte = 10 / 1_000_000
    assert (id1, id2) == (1, 2)
    assert t1 == pytest.approx(len(request) * byte + 500e-6)
    assert t2 == pytest.approx(t1 + 15 * byte)  # right after servo 1's 15-byte reply


def test_baud_mismatch_is_silence() -> None:
    wire, _ = make()
    wire.baudrate = 57600
    assert txrx(wire, inst.ping("dxl2", 1)) == []
    wire.servos[1].set("baud_rate", 1)  # 57600
    assert [p.id for p in txrx(wire, inst.ping("dxl2", 0xFE))] == [1]


def test_sync_read_answers_in_packet_order_and_sync_write_is_silent() -> None:
    wire, _ = make(n=3)
    assert txrx(wire, inst.sync_write("dxl2", 116, 4, {1: le(100, 4), 3: le(300, 4)})) == []
    assert wire.servos[3].get("goal_position") == 300
    replies = txrx(wire, inst.sync_read("dxl2", 116, 4, [3, 1]))
    assert [(p.id, int.from_bytes(p.params, "little")) for p in replies] == [(3, 300), (1, 100)]


def test_scs_has_no_sync_read_and_is_big_endian() -> None:
    wire, _ = make("feetech", None, "scs0009")
    assert txrx(wire, inst.sync_read("feetech", 56, 2, [1, 2])) == []
    (reply,) = txrx(wire, inst.read("feetech", 1, 3, 2))
    assert reply.params == bytes((0x05, 0x04))  # 1284, big-endian


def test_status_return_level() -> None:
    wire, _ = make()
    wire.servos[1].set("status_return_level", 1)
    assert txrx(wire, inst.write("dxl2", 1, 65, b"\x01")) == []
    assert len(txrx(wire, inst.read("dxl2", 1, 65, 1))) == 1
    wire.servos[1].set("status_return_level", 0)
    assert txrx(wire, inst.read("dxl2", 1, 65, 1)) == []
    assert len(txrx(wire, inst.ping("dxl2", 1))) == 1


def test_reg_write_waits_for_action() -> None:
    wire, _ = make()
    txrx(wire, inst.write("dxl2", 1, 65, b"\x01", reg=True))
    assert wire.servos[1].get("led") == 0
    txrx(wire, inst.action("dxl2"))
    assert wire.servos[1].get("led") == 1


def test_id_change_rekeys_servos() -> None:
    wire, _ = make()
    txrx(wire, inst.write("dxl2", 2, 7, b"\x09"))
    assert sorted(wire.servos) == [1, 9]
    assert [p.id for p in txrx(wire, inst.ping("dxl2", 9))] == [9]


def test_trace_and_goal_writes() -> None:
    wire, clock = make("feetech", None, "sts3215")
    clock.advance(1.0)
    txrx(wire, inst.sync_write("feetech", 42, 2, {1: le(0x8000 | 5, 2), 2: le(3000, 2)}))
    clock.advance(1.0)
    txrx(wire, inst.write("feetech", 1, 41, bytes((10,)) + le(1500, 2)))  # accel + goal
    assert wire.goal_writes() == [(1.0, {1: -5, 2: 3000}), (2.0, {1: 1500})]
    decoded = wire.instructions()
    assert [d.instruction for d in decoded] == ["sync_write", "write"]
    assert decoded[0].values == {1: -5, 2: 3000}
    assert decoded[1].registers[1] == {"profile_acceleration": 10, "goal_position": 1500}
    assert {e.direction for e in wire.trace} == {"tx", "rx"}
    wire.clear_trace()
    assert wire.instructions() == []


# --- faults --------------------------------------------------------------------------------------


def test_mute_and_unmute() -> None:
    wire, _ = make()
    wire.faults.mute(2)
    assert [p.id for p in txrx(wire, inst.ping("dxl2", 0xFE))] == [1]
    wire.faults.unmute(2)
    assert [p.id for p in txrx(wire, inst.ping("dxl2", 0xFE))] == [1, 2]


@pytest.mark.parametrize("protocol", [1.0, 2.0])
def test_corrupt_replies(protocol: float) -> None:
    model = "xl430-w250" if protocol == 2.0 else "ax-12a"
    wire, _ = make("dynamixel", protocol, model)
    wire.faults.corrupt_replies(count=1, id=1)
    frame = inst.ping(wire.wire, 1)
    wire.write(frame)
    bad = wire.read(100)
    with pytest.raises(Exception) as info:
        decode(wire.wire, bad, status=True)
    assert type(info.value).__name__ == "CorruptReplyError"
    assert len(txrx(wire, frame)) == 1  # only one was corrupted


def test_drop_every_nth_reply() -> None:
    wire, _ = make()
    got = [len(txrx(wire, inst.ping("dxl2", 1))) for _ in range(6)]
    assert got == [1] * 6
    wire.faults.drop_every(3)
    got = [len(txrx(wire, inst.ping("dxl2", 1))) for _ in range(6)]
    assert got == [1, 1, 0, 1, 1, 0]


def test_hardware_error_dynamixel_x() -> None:
    wire, _ = make()
    servo = wire.servos[1]
    servo.set("torque_enable", 1)
    wire.faults.set_hardware_error(1, "overload")
    (reply,) = txrx(wire, inst.read("dxl2", 1, 70, 1))
    assert reply.error == 0x80  # alert bit, no protocol error
    assert reply.params == b"\x20"
    assert servo.get("torque_enable") == 0  # overload is in the default Shutdown mask
    txrx(wire, inst.write("dxl2", 1, 64, b"\x01"))
    assert servo.get("torque_enable") == 0  # stays off until reboot
    txrx(wire, inst.encode_instruction("dxl2", 1, 0x08))  # reboot
    assert servo.get("hardware_error_status") == 0
    assert txrx(wire, inst.ping("dxl2", 1))[0].error == 0
    with pytest.raises(UnknownModelError):
        wire.faults.set_hardware_error(1, "flux_capacitor")


def test_hardware_error_protocol1_and_feetech_error_byte() -> None:
    wire, _ = make("dynamixel", 1.0, "ax-12a")
    wire.faults.set_hardware_error(1, "overheating")
    (reply,) = txrx(wire, inst.read("dxl1", 1, 36, 2))
    assert reply.error == 4
    wire, _ = make("feetech", None, "sts3215")
    wire.faults.set_hardware_error(2, "input_voltage")
    (reply,) = txrx(wire, inst.read("feetech", 2, 65, 1))
    assert (reply.error, reply.params) == (1, b"\x01")
    wire.faults.clear()
    assert txrx(wire, inst.read("feetech", 2, 65, 1))[0].error == 0


def test_disconnect_after() -> None:
    wire, _ = make()
    wire.faults.disconnect_after(1)
    assert len(txrx(wire, inst.ping("dxl2", 1))) == 1
    with pytest.raises(serial.SerialException):
        wire.write(inst.ping("dxl2", 1))
    with pytest.raises(serial.SerialException):
        wire.read(1)
    wire.faults.clear()
    assert len(txrx(wire, inst.ping("dxl2", 1))) == 1


def test_bad_setups_are_typed_errors() -> None:
    with pytest.raises(ConfigError):
        SimWire("feetech", None, {1: "xl430-w250"})
    with pytest.raises(ConfigError):
        SimWire("dynamixel", 1.0, {1: "xl430-w250"})
    with pytest.raises(UnknownModelError):
        SimWire("dynamixel", 2.0, {1: "xl999"})
    wire, _ = make()
    with pytest.raises(UnsupportedError):
        wire.servos[1].get("lock")


def test_muted_servo_does_not_obey_either() -> None:
    wire, _ = make()
    wire.faults.mute(1)
    txrx(wire, inst.sync_write("dxl2", 65, 1, {1: b"\x01", 2: b"\x01"}))
    assert (wire.servos[1].get("led"), wire.servos[2].get("led")) == (0, 1)


def test_pokes_start_motion_like_writes() -> None:
    wire, clock = make()
    servo = wire.servos[1]
    servo.set("goal_position", 2100)
    servo.set("torque_enable", 1)
    clock.advance(1)
    assert servo.get("present_position") == 2100
    with pytest.raises(ConfigError):
        wire.faults.set_hardware_error(7, "overload")
