"""One contract, every protocol: the same tests run on each servo family over the simulated wire.

Each bus here is the real ``DynamixelBus``/``FeetechBus`` on the vendor SDK, talking to emulated
servos through ``SimWire``. Assertions read the emulated servos and the wire's packet trace (what
actually crossed the wire), not armctl's own bookkeeping. Expected raw bytes are worked out by
hand from the vendors' rules (two's complement vs sign-magnitude, byte order), not by the code
under test.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armctl.bus.base import Bus
from armctl.bus.models import all_models
from armctl.bus.simbus import create_sim_bus
from armctl.clock import VirtualClock
from armctl.errors import (
    BusError,
    BusTimeoutError,
    CorruptReplyError,
    HardwareError,
    PortUnavailableError,
    ServoError,
    UnsupportedError,
)


@dataclass(frozen=True)
class Family:
    name: str  # test id
    family: str
    protocol: float | None
    model: str
    sync_read: str  # instruction the wire should see for a multi-servo read


FAMILIES = [
    Family("dxl2-xl430", "dynamixel", 2.0, "xl430-w250", "sync_read"),
    Family("dxl1-ax12a", "dynamixel", 1.0, "ax-12a", "read"),
    Family("dxl1-mx28", "dynamixel", 1.0, "mx-28", "bulk_read"),
    Family("sts3215", "feetech", None, "sts3215", "sync_read"),
    Family("scs0009", "feetech", None, "scs0009", "read"),
]
IDS = (1, 2, 3, 4, 5, 6)


@pytest.fixture(params=FAMILIES, ids=lambda f: f.name)
def fam(request: pytest.FixtureRequest) -> Family:
    f: Family = request.param
    if f.model not in all_models():
        pytest.skip(f"no control table for {f.model} yet")
    return f


@pytest.fixture
def clock() -> VirtualClock:
    return VirtualClock()


@pytest.fixture
def bus(fam: Family, clock: VirtualClock) -> Iterator[Bus]:
    b = create_sim_bus(fam.family, protocol=fam.protocol, servos={i: fam.model for i in IDS},
                       clock=clock, retries=2)
    with b:
        yield b


def _mid(bus: Bus) -> int:
    """Where the emulated servos sit at power-up (mid-range)."""
    return bus.model_of(1).registers["present_position"].default


def _count(bus: Bus, instruction: str, servo_id: int | None = None) -> int:
    return sum(
        1 for i in bus.sim.instructions()
        if i.instruction == instruction and (servo_id is None or servo_id in i.ids)
    )


# --------------------------------------------------------------------------- basics


def test_ping_and_scan(bus: Bus, fam: Family) -> None:
    number = all_models()[fam.model].model_number
    assert bus.ping(3) == number
    assert bus.scan(range(0, 10)) == {i: number for i in IDS}


def test_read_write_register(bus: Bus) -> None:
    bus.write(2, "profile_velocity", 77)
    assert bus.read(2, "profile_velocity") == 77
    assert bus.sim.servos[2].get("profile_velocity") == 77
    assert bus.sim.servos[1].get("profile_velocity") != 77


def test_unknown_register_is_typed(bus: Bus) -> None:
    with pytest.raises(UnsupportedError, match="no register"):
        bus.read(1, "warp_drive")


def test_sync_write_then_sync_read_round_trip(bus: Bus, fam: Family, clock: VirtualClock) -> None:
    bus.set_torque(IDS, True)
    mid = _mid(bus)
    goals = {i: mid + 10 * i for i in IDS}
    bus.sim.clear_trace()
    bus.write_goals(goals)
    writes = bus.sim.goal_writes()
    assert len(writes) == 1 and writes[0][1] == goals  # one packet carried all six goals
    assert _count(bus, "sync_write") == 1
    clock.advance(5.0)
    bus.sim.clear_trace()
    assert bus.read_positions(list(IDS)) == goals
    kinds = [i.instruction for i in bus.sim.instructions()]
    if fam.sync_read == "read":
        assert kinds == ["read"] * len(IDS)  # no sync read on this protocol: one read per servo
    else:
        assert kinds == [fam.sync_read]  # one request for all six


def test_sync_plans_are_cached_and_follow_new_ids(bus: Bus, clock: VirtualClock) -> None:
    bus.set_torque(IDS, True)
    mid = _mid(bus)
    for k in range(3):
        bus.write_goals({i: mid + k for i in IDS})
    bus.write_goals({2: mid - 5, 4: mid - 6})
    clock.advance(5.0)
    got = bus.read_positions([4, 2, 1])
    assert got == {4: mid - 6, 2: mid - 5, 1: mid + 2}
    assert list(got) == [4, 2, 1]


def test_negative_values_are_encoded_the_vendor_way(bus: Bus, fam: Family) -> None:
    model = bus.model_of(1)
    if "homing_offset" not in model.registers:
        pytest.skip(f"{model.name} has no homing offset")
    bus.set_torque([1], False)
    bus.write_eeprom(1, "homing_offset", -100)
    assert bus.read(1, "homing_offset") == -100
    reg = model.registers["homing_offset"]
    raw = bytes(bus.sim.servos[1].memory[reg.address : reg.address + reg.size])
    if fam.family == "dynamixel":
        assert raw == bytes([0x9C, 0xFF, 0xFF, 0xFF])  # two's complement, little-endian
    else:
        assert raw == bytes([0x64, 0x08])  # sign-magnitude: 100 | bit 11, little-endian


def test_negative_load_is_decoded(bus: Bus, fam: Family) -> None:
    bus.sim.servos[3].set("present_load", -300)
    assert bus.read(3, "present_load") == -300
    status = bus.read_status(3)
    reg = bus.model_of(3).registers["present_load"]
    assert reg.unit == "fraction"
    assert status.load == pytest.approx(-300 * reg.scale * 100)  # percent


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_signed_register_round_trip(bus: Bus, data: st.DataObject) -> None:
    """Any value a register can hold comes back as written, through the wire's bytes (signed
    ones too: homing offset, Feetech's sign-magnitude goal speed)."""
    model = bus.model_of(1)
    name = data.draw(st.sampled_from(
        [n for n in ("homing_offset", "profile_velocity", "profile_acceleration")
         if n in model.registers]))
    reg = model.registers[name]
    bus.set_torque([1], False)  # EEPROM registers need it off
    lo, hi = reg.bounds()
    value = data.draw(st.integers(lo, hi))
    bus.write(1, name, value)
    assert bus.read(1, name) == value
    assert bus.sim.servos[1].get(name) == value


# --------------------------------------------------------------------------- torque


def test_torque_on_moves_off_holds_still(bus: Bus, fam: Family, clock: VirtualClock) -> None:
    mid = _mid(bus)
    bus.set_torque([1], True)
    assert bus.read(1, "torque_enable") == 1
    bus.write_goals({1: mid + 50})
    clock.advance(5.0)
    assert bus.read_positions([1]) == {1: mid + 50}

    bus.set_torque([1], False)
    assert bus.sim.servos[1].get("torque_enable") == 0
    bus.sim.clear_trace()
    try:
        bus.write_goals({1: mid - 50})
    except UnsupportedError as exc:
        # Feetech would switch torque on by itself: refused before anything reached the wire
        assert fam.family == "feetech" and "torque is off" in str(exc)
        assert bus.sim.goal_writes() == []
    else:
        assert fam.family == "dynamixel"
    clock.advance(5.0)
    # whatever the vendor, a goal write never changes torque, and a limp servo does not move
    assert bus.sim.servos[1].get("torque_enable") == 0
    assert bus.read_positions([1]) == {1: mid + 50}


def test_torque_off_reaches_every_servo_even_if_one_is_mute(bus: Bus) -> None:
    bus.set_torque(IDS, True)
    bus.sim.faults.mute(2)  # hears, but never answers
    bus.sim.clear_trace()
    with pytest.raises(BusTimeoutError) as info:
        bus.set_torque(IDS, False)
    assert info.value.servo_id == 2
    writes = [i.ids for i in bus.sim.instructions() if i.instruction == "write"]
    assert writes == [(1,), (2,), (2,), (2,), (3,), (4,), (5,), (6,)]  # bounded retries on 2 only
    assert [bus.sim.servos[i].get("torque_enable") for i in (1, 3, 4, 5, 6)] == [0] * 5


# --------------------------------------------------------------------------- EEPROM


def test_eeprom_write_is_verified_and_persists(bus: Bus, fam: Family) -> None:
    bus.set_torque([2], False)
    value = bus.register(2, "max_position_limit").bounds()[1] - 23
    bus.write_eeprom(2, "max_position_limit", value)
    assert bus.read(2, "max_position_limit") == value
    servo = bus.sim.servos[2]
    servo.power_cycle()
    assert servo.get("max_position_limit") == value  # persisted, not just the RAM copy
    if fam.family == "feetech":
        assert servo.get("lock") == 1  # locked again afterwards


def test_eeprom_write_refused_with_torque_on(bus: Bus) -> None:
    bus.set_torque([2], True)
    before = bus.sim.servos[2].get("max_position_limit")
    bus.sim.clear_trace()
    with pytest.raises(BusError, match="torque on"):
        bus.write_eeprom(2, "max_position_limit", before - 1)
    assert [i.instruction for i in bus.sim.instructions()] == ["read"]  # only the torque check
    assert bus.sim.servos[2].get("max_position_limit") == before


def test_eeprom_write_of_id_moves_the_servo(bus: Bus, fam: Family) -> None:
    number = all_models()[fam.model].model_number
    bus.set_torque([6], False)
    bus.write_eeprom(6, "id", 9)
    assert bus.ping(9) == number
    assert 6 not in bus.scan(range(5, 10))


def test_ram_register_is_not_eeprom(bus: Bus) -> None:
    with pytest.raises(UnsupportedError, match="not an EEPROM"):
        bus.write_eeprom(1, "goal_position", 100)


# --------------------------------------------------------------------------- faults


def test_muted_servo_times_out_naming_it(bus: Bus) -> None:
    bus.sim.faults.mute(4)
    bus.sim.clear_trace()
    with pytest.raises(BusTimeoutError) as info:
        bus.read(4, "present_position")
    assert info.value.servo_id == 4 and "servo 4" in str(info.value)
    assert _count(bus, "read", 4) == 3  # bounded: 1 try + 2 retries
    with pytest.raises(BusTimeoutError) as info:
        bus.read_positions(list(IDS))
    assert info.value.servo_id == 4
    assert bus.read_positions([1, 2, 3]) == {i: _mid(bus) for i in (1, 2, 3)}  # others still fine


def test_corrupt_replies_fail_after_bounded_retries(bus: Bus) -> None:
    bus.sim.faults.corrupt_replies(id=2)
    bus.sim.clear_trace()
    with pytest.raises(CorruptReplyError) as info:
        bus.read(2, "present_position")
    assert info.value.servo_id == 2 and "3 tries" in str(info.value)
    assert _count(bus, "read", 2) == 3
    with pytest.raises(CorruptReplyError):
        bus.read_positions(list(IDS))


def test_a_few_corrupt_replies_are_recovered(bus: Bus) -> None:
    bus.sim.faults.corrupt_replies(count=2)
    assert bus.read(5, "present_position") == _mid(bus)


def test_dropped_replies_are_recovered_by_retries(bus: Bus, clock: VirtualClock) -> None:
    bus.set_torque(IDS, True)
    mid = _mid(bus)
    bus.sim.faults.drop_every(5)
    for k in range(12):
        goals = {1: mid + k, 2: mid - k}
        bus.write_goals(goals)
        clock.advance(1.0)
        assert bus.read_positions([1, 2]) == goals
        assert bus.read(3, "present_position") == mid


def test_hardware_error_is_named(bus: Bus, fam: Family) -> None:
    bus.sim.faults.set_hardware_error(3, "overheating")
    with pytest.raises(HardwareError) as info:
        bus.read(3, "present_position")
    assert info.value.servo_id == 3 and "overheating" in info.value.flags
    with pytest.raises(HardwareError) as info:
        bus.read_positions(list(IDS))
    assert info.value.servo_id == 3 and "overheating" in str(info.value)
    status = bus.read_status(3)  # status reports rather than raises
    assert "overheating" in status.error_flags
    assert bus.read_status(1).error_flags == ()


def test_port_vanishing_gives_a_clean_error(bus: Bus) -> None:
    bus.sim.faults.disconnect_after(2)
    with pytest.raises(PortUnavailableError, match="vanished"):
        for _ in range(5):
            bus.read_positions(list(IDS))
    bus.close()  # never raises, even with the device gone
    assert not bus.is_open
    with pytest.raises(PortUnavailableError, match="not open"):
        bus.read(1, "present_position")


# --------------------------------------------------------------------------- bad input


def test_out_of_range_refused_before_the_wire(bus: Bus) -> None:
    bus.set_torque(IDS, True)
    lo, hi = bus.register(1, "goal_position").bounds()
    mid = _mid(bus)
    bus.sim.clear_trace()
    with pytest.raises(ServoError, match="out of range"):
        bus.write_goals({1: mid, 2: mid, 3: hi + 1, 4: mid})
    with pytest.raises(ServoError, match="out of range"):
        bus.write(1, "goal_position", lo - 1)
    with pytest.raises(ServoError, match="not an integer"):
        bus.write_goals({1: mid + 0.5})  # type: ignore[dict-item]
    with pytest.raises(ServoError, match="read-only"):
        bus.sync_write("present_position", {1: mid})
    assert bus.sim.trace == []  # nothing at all reached the wire
