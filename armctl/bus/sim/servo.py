"""One emulated servo: a byte-level control table plus the behaviour a controller depends on.

The table is ``memory`` (a bytearray laid out exactly as the model's control table), so any read a
real servo would answer is answered the same way. Behaviour is modelled where a controller can tell:
torque, motion from present to goal at the profile speed on the wire's clock (integrated lazily at
each access), firmware position limits, the moving flag, hardware errors, EEPROM rules and what
survives a power cycle. Constant-speed motion (acceleration is not modelled); load and current read
0 unless poked.

An external physical model (``dynamics``, armctl.physics) may take the motion over: then every
access asks it to advance to now, and it supplies the present position, speed, load, current,
temperature and voltage through ``apply_physical`` (the kinematic motion above is skipped).

Positions: ``_raw`` is the encoder angle, in ``[0, ticks)`` like a real encoder (ticks = 4096, or
1024 for 300-degree servos). ``present_position`` derives from it per vendor rule:

- Dynamixel: ``present = raw + homing_offset`` (two's complement offset; AX/MX 1.0 have none);
- Feetech STS: ``present = (raw - homing_offset) mod 4096`` (offset sign-magnitude, bit 11).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Protocol

from armctl.bus.models import ModelTable, Register
from armctl.errors import UnknownModelError, UnsupportedError

if TYPE_CHECKING:
    from armctl.clock import Clock

log = logging.getLogger(__name__)

_KEEP_WRITES = 256  # accepted writes remembered per servo (tests read them; nothing else does)

# The registers this module computes on every access (pokes to them are overwritten, except where
# ``set`` routes them to the state they derive from).
_DERIVED = ("present_position", "present_velocity", "moving", "hardware_error_status")


class Dynamics(Protocol):
    """An external model of the servo's physics (armctl.physics): brought up to ``now`` before
    every access, it reports back through ``SimServo.apply_physical``."""

    def advance(self, now: float) -> None: ...


class WriteRejected(Exception):
    """Internal: a write the firmware refuses; ``reason`` is a canonical error name."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class SimServo:
    def __init__(self, model: ModelTable, servo_id: int, clock: Clock, wire: str) -> None:
        self.model = model
        self.wire = wire  # "dxl1" | "dxl2" | "feetech"
        self.clock = clock
        self.big_endian = model.big_endian
        self.memory = bytearray(model.table_size)
        self.pending_write: tuple[int, bytes] | None = None  # reg_write, until action
        # accepted writes (time, address, data), the latest ones: a dry run may last hours
        self.writes: list[tuple[float, int, bytes]] = []
        self._encoder_ticks = 1024 if model.position_max < 1024 else 4096
        self._hw_error = 0
        self._touched: dict[tuple[int, int], list[Register]] = {}  # registers a write range covers
        self._id_address = model.register("id").address
        self._baud_address = model.register("baud_rate").address
        self._moving_from: float | None = None
        self._moving = False
        self._speed = 0.0  # ticks/s of the motion in progress (for present_velocity)
        self._t = clock.now()
        self.dynamics: Dynamics | None = None  # None: the kinematic motion below
        for reg in model.registers.values():
            self._store(reg, reg.default)
        self._store_name("id", servo_id)
        self._raw = float(self._default("present_position", self._encoder_ticks // 2))
        self._nv = bytes(self.memory[: model.eeprom_end])  # what survives a power cycle
        self._power_on()

    # --- test-side API ---------------------------------------------------------------------------

    @property
    def id(self) -> int:
        return self.memory[self._id_address]

    @property
    def baud_value(self) -> int:
        """The baud_rate register, read without side effects (the wire asks on every packet)."""
        return self.memory[self._baud_address]

    def get(self, name: str) -> int:
        """A register's value, decoded (signed per the model), after bringing motion up to now."""
        self.update()
        reg = self.model.register(name)
        return reg.decode(bytes(self.memory[reg.address : reg.address + reg.size]), self.big_endian)

    def set(self, name: str, value: int) -> None:
        """Poke a register, bypassing every access rule (an EEPROM poke persists). Setting
        present_position moves the horn (encoder) to match; use it with torque off."""
        self.update()
        if name == "present_position":
            self._set_present(float(value))
            self._refresh()
            return
        if name == "hardware_error_status":
            self.hardware_error = value
            return
        reg = self.model.register(name)
        self._store(reg, value)
        if reg.eeprom:
            self._persist(reg.address, reg.size)
        if name in ("torque_enable", "goal_position", "profile_velocity", "homing_offset"):
            self._start_motion()  # a poke has the same physical consequences as a write
        self._refresh()

    def turn_by_hand(self, delta_ticks: float) -> None:
        """The horn turned (torque off, or forced): the encoder wraps like a real one."""
        self.update()
        self._raw = (self._raw + delta_ticks) % self._encoder_ticks
        self._after_external_move()

    def set_raw_position(self, ticks: float) -> None:
        """Put the encoder at ``ticks`` (mod one turn), as if turned there by hand."""
        self.update()
        self._raw = float(ticks) % self._encoder_ticks
        self._after_external_move()

    @property
    def raw_position(self) -> float:
        self.update()
        return self._raw

    def power_cycle(self) -> None:
        """Power off and on: RAM back to defaults, EEPROM as persisted, horn where it was."""
        for reg in self.model.registers.values():
            if not reg.eeprom:
                self._store(reg, reg.default)
        self.memory[: self.model.eeprom_end] = self._nv
        self.pending_write = None
        self._power_on()

    def set_hardware_error(self, name: str) -> None:
        """Raise a hardware alarm by canonical name (``overload``, ``overheating`` ...)."""
        masks = {v: k for k, v in self.model.hardware_error_bits.items()}
        if name not in masks:
            raise UnknownModelError(
                f"{self.model.name} has no hardware error {name!r}",
                hint=f"known: {', '.join(sorted(masks))}",
            )
        self.hardware_error |= masks[name]
        if self._alarm_stops_torque(masks[name]):
            self._store_name("torque_enable", 0)
            self._moving = False
        self._refresh()

    def clear_hardware_error(self) -> None:
        self.hardware_error = 0
        self._refresh()

    # --- an external physical model (armctl.physics) ---------------------------------------------

    def peek(self, name: str) -> int:
        """A register's value now, without advancing anything (for the dynamics model)."""
        return self._reg_value(name)

    def goal_ticks(self) -> float:
        """Where the position controller is driving (the goal, clipped as the firmware clips)."""
        return self._target()

    def apply_physical(
        self, present: float, speed: float, moving: bool, registers: Mapping[str, int]
    ) -> None:
        """The dynamics model's state now: present position and speed (ticks, ticks/s), the
        moving flag, and raw values of the sensed registers it models (present_load ...)."""
        self._set_present(present)
        self._speed = speed
        self._moving = moving
        for name, value in registers.items():
            reg = self.model.registers.get(name)
            if reg is not None:
                lo, hi = reg.bounds()
                self._store(reg, max(lo, min(hi, int(value))))
        self._t = self.clock.now()
        self._refresh()

    # --- what the wire asks ----------------------------------------------------------------------

    def update(self) -> None:
        """Integrate motion up to ``clock.now()`` (nothing to do while standing still)."""
        if self.dynamics is not None:
            self.dynamics.advance(self.clock.now())
            return
        now = self.clock.now()
        dt = now - self._t
        self._t = now
        if dt <= 0 or not self._moving:
            return
        if not self.torque_on:
            self._moving = False
            self._speed = 0.0
        else:
            present = self.present
            goal = self._target()
            speed = self.profile_speed()
            step = speed * dt
            if abs(goal - present) <= step:
                self._set_present(float(goal))
                self._moving = False
                self._speed = 0.0
            else:
                self._set_present(present + math.copysign(step, goal - present))
                self._speed = math.copysign(speed, goal - present)
        self._refresh()

    def read(self, address: int, size: int) -> bytes:
        self.update()
        if address + size > len(self.memory):
            raise WriteRejected("access")
        return bytes(self.memory[address : address + size])

    def write(self, address: int, data: bytes) -> None:
        """Apply a host write, per vendor rules; raise WriteRejected (nothing written) if the
        firmware would refuse it."""
        self.update()
        end = address + len(data)
        if end > len(self.memory):
            raise WriteRejected("access")
        touched = self._touched.get((address, end))
        if touched is None:
            touched = [
                r
                for r in self.model.registers.values()
                if r.address < end and address < r.address + r.size
            ]
            self._touched[(address, end)] = touched
        eeprom = address < self.model.eeprom_end
        for reg in touched:
            if not (address <= reg.address and reg.address + reg.size <= end):
                raise WriteRejected("data_length")
            if not reg.writable:
                raise WriteRejected("access")
            value = reg.decode(
                bytes(data[reg.address - address : reg.address - address + reg.size]),
                self.big_endian,
            )
            lo, hi = reg.bounds()
            if not lo <= value <= hi:
                raise WriteRejected("data_range")
        if eeprom and self.wire == "dxl2" and self.torque_on:
            raise WriteRejected("access")  # e-manual: EEPROM is writable only with torque off
        if eeprom and self.wire == "dxl1" and self._reg_value("lock") == 1:
            log.debug("id %d: EEPROM write ignored, Lock is set", self.id)
            return
        goal = self.model.registers.get("goal_position")
        if goal is not None and goal in touched and self.wire != "feetech":
            value = goal.decode(
                bytes(data[goal.address - address : goal.address - address + goal.size]),
                self.big_endian,
            )
            if self.in_position_mode() and not self._within_limits(value):
                raise WriteRejected("data_limit" if self.wire == "dxl2" else "angle_limit")
        was_on = self.torque_on
        self.memory[address:end] = data
        self.writes.append((self.clock.now(), address, bytes(data)))
        if len(self.writes) > 2 * _KEEP_WRITES:  # bounded, in amortised O(1)
            del self.writes[:-_KEEP_WRITES]
        if eeprom and (self.wire != "feetech" or self._reg_value("lock") == 0):
            self._persist(address, min(end, self.model.eeprom_end) - address)
        self._after_write(touched, was_on)

    # --- internals -------------------------------------------------------------------------------

    @property
    def torque_on(self) -> bool:
        return self._reg_value("torque_enable") != 0

    @property
    def hardware_error(self) -> int:
        """The alarm bits (hardware_error_bits masks); 1.0 servos without such a register report
        them in every status packet's error byte."""
        return self._hw_error

    @hardware_error.setter
    def hardware_error(self, value: int) -> None:
        self._hw_error = value & 0xFF
        self._refresh()

    @property
    def present(self) -> float:
        """Present position (ticks, unwrapped float) from the encoder, per vendor rule."""
        offset = self._reg_value("homing_offset")
        if self.wire == "feetech":
            return (self._raw - offset) % self._encoder_ticks
        return self._raw + offset

    def _set_present(self, present: float) -> None:
        offset = self._reg_value("homing_offset")
        if self.wire == "feetech":
            self._raw = (present + offset) % self._encoder_ticks
        else:
            self._raw = (present - offset) % self._encoder_ticks

    def profile_speed(self) -> float:
        """Ticks/s of a move now: the profile/goal speed, or the model's max when 0 or absent."""
        max_speed = self.model.max_speed or 1000.0
        reg = self.model.registers.get("profile_velocity")
        raw = abs(self._reg_value("profile_velocity")) if reg is not None else 0
        if raw == 0:
            goal_time = self._reg_value("goal_time")  # Feetech: time-based move when speed is 0
            if goal_time > 0 and self._moving_from is not None:
                return min(max_speed, abs(self._target() - self._moving_from) / (goal_time / 1000))
            return max_speed
        return min(max_speed, raw * (self.model.velocity_unit or 1.0))

    def _target(self) -> float:
        goal = float(self._reg_value("goal_position"))
        if self.wire == "feetech" and self.in_position_mode():
            lo, hi = self._limits()
            if lo < hi:  # the STS firmware stops at a limit rather than refusing the goal
                goal = min(max(goal, lo), hi)
        return goal

    def _limits(self) -> tuple[int, int]:
        return self._reg_value("min_position_limit"), self._reg_value("max_position_limit")

    def _within_limits(self, value: int) -> bool:
        lo, hi = self._limits()
        if lo == hi == 0:  # AX/MX wheel mode has no position limits
            return True
        return lo <= value <= hi

    def in_position_mode(self) -> bool:
        if self.wire == "dxl2":  # position, or current-based position (X series with current)
            return self._reg_value("operating_mode") in (3, 5)
        if self.wire == "feetech":
            return self._reg_value("operating_mode") == 0
        return self._limits() != (0, 0)

    def _after_write(self, touched: list[Register], was_on: bool) -> None:
        names = {r.name for r in touched}
        if self.hardware_error and self.torque_on and self._alarm_stops_torque(self.hardware_error):
            self._store_name("torque_enable", 0)  # an alarm keeps torque off until reboot
        if "goal_position" in names:
            if self.wire == "feetech" and not self.hardware_error:
                self._store_name("torque_enable", 1)  # STS/SCS: a goal turns torque on by itself
            self._start_motion()
        elif "torque_enable" in names and self.torque_on and not was_on:
            self._start_motion()
        if self.wire == "feetech" and self._reg_value("torque_enable") == 128:
            # STS: torque_enable = 128 makes the current position the middle (2048)
            offset = round(self._raw - 2048)
            offset = (offset + 2048) % 4096 - 2048
            self._store_name("homing_offset", max(-2047, min(2047, offset)))
            self._store_name("torque_enable", 0)
            if self._reg_value("lock") == 0:
                reg = self.model.register("homing_offset")
                self._persist(reg.address, reg.size)
        self._refresh()

    def _start_motion(self) -> None:
        self._moving_from = self.present
        self._moving = self.torque_on and abs(self._target() - self.present) > 1e-9

    def _after_external_move(self) -> None:
        if self.torque_on:
            self._start_motion()  # a holding servo pushes back toward its goal
        self._refresh()

    def _alarm_stops_torque(self, mask: int) -> bool:
        """Whether an alarm cuts torque: Dynamixel X per its Shutdown (63); Feetech STS per its
        Unloading Condition (19), where an overload limits the output to the Protective Torque
        instead (armctl.physics.world does that); others: everything but input voltage."""
        shutdown = self.model.registers.get("shutdown")
        if shutdown is not None:
            return bool(self.memory[shutdown.address] & mask)
        unloading = self.model.registers.get("unloading_condition")
        if unloading is not None:
            overload = next((m for m, n in self.model.hardware_error_bits.items()
                             if n == "overload"), 0)
            return bool(self._reg_value("unloading_condition") & mask & ~overload)
        return bool(mask & ~1)  # without a shutdown register: everything but input voltage

    def _power_on(self) -> None:
        self._store_name("torque_enable", 0)
        self.hardware_error = 0
        self._moving = False
        self._moving_from = None
        if "goal_position" in self.model.registers:
            self._store_name("goal_position", round(self.present))
        self._t = self.clock.now()
        self._refresh()

    def _refresh(self) -> None:
        regs = self.model.registers
        if "present_position" in regs:
            self._store(regs["present_position"], round(self.present))
        if "present_velocity" in regs:
            unit = self.model.velocity_unit or 1.0
            reg = regs["present_velocity"]
            lo, hi = reg.bounds()
            self._store(reg, max(lo, min(hi, round(self._speed / unit))))
        if "moving" in regs:
            self._store(regs["moving"], 1 if self._moving else 0)
        if "hardware_error_status" in regs:
            self.memory[regs["hardware_error_status"].address] = self._hw_error

    def _persist(self, address: int, size: int) -> None:
        end = min(address + size, self.model.eeprom_end)
        if address < end:
            nv = bytearray(self._nv)
            nv[address:end] = self.memory[address:end]
            self._nv = bytes(nv)

    def _reg_value(self, name: str) -> int:
        reg = self.model.registers.get(name)
        if reg is None:
            return 0
        return reg.decode(bytes(self.memory[reg.address : reg.address + reg.size]), self.big_endian)

    def _default(self, name: str, fallback: int) -> int:
        reg = self.model.registers.get(name)
        return reg.default if reg is not None else fallback

    def _store(self, reg: Register, value: int) -> None:
        self.memory[reg.address : reg.address + reg.size] = reg.encode(value, self.big_endian)

    def _store_name(self, name: str, value: int) -> None:
        reg = self.model.registers.get(name)
        if reg is None:
            raise UnsupportedError(f"{self.model.name} has no register {name!r}")
        self._store(reg, value)
