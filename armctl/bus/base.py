"""The one small interface every servo bus offers.

A bus speaks ids, register names and raw integer values (ticks). It knows nothing of arms, joints,
angles or geometry: ``armctl.plan.joints`` turns radians into ticks, ``armctl.arm.core`` decides
what to send.

``Bus`` is two layers, by responsibility: ``armctl.bus.transport.RegisterBus`` moves register
values (backend hooks, lookups, checking, the tables' codec, sync reads and writes, retries,
error translation), and ``Bus`` adds what a controller asks of servos: the one model check,
torque, supply voltage, status, values in their units, speed caps and verified EEPROM writes.
Backends (``dynamixel``, ``feetech``) subclass it through ``armctl.bus.sdk.base``. The ``sim``
backend is not a separate class: it is a real backend whose serial port is a stand-in that
emulates servos byte for byte (see ``armctl.bus.sim`` and ``armctl.bus.simbus``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from types import TracebackType

from armctl.bus import sdk_errors
from armctl.bus.models import ModelTable, Register, model_by_name, model_by_number
from armctl.bus.status import (
    STATUS_REGISTERS,
    ServoStatus,
    in_units,
    raw_of,
    sensed_bounds,
    servo_status,
)
from armctl.bus.transport import ByteOrder, RegisterBus, SyncPlan
from armctl.bus.values import as_int
from armctl.errors import (
    BusError,
    BusTimeoutError,
    ConfigError,
    CorruptReplyError,
    HardwareError,
    PortUnavailableError,
    UnknownModelError,
    UnsupportedError,
)

log = logging.getLogger(__name__)


class Bus(RegisterBus):
    """A serial servo bus (one port, one baud rate, one protocol).

    Use as a context manager. ``servos`` maps id -> model name (e.g. ``{1: "xl430-w250"}``); ids not
    listed can still be pinged and scanned, and are identified by their model number on first use.

    Reads (and writes, which are idempotent register stores) that time out or come back corrupt
    are retried ``retries`` times, then raise ``BusTimeoutError``/``CorruptReplyError`` naming the
    servo. A servo that answers with its error byte set raises ``ServoError`` or, for hardware
    alarms, ``HardwareError`` with the manual's flag names. A vanished port raises
    ``PortUnavailableError``.
    All methods are thread-safe (one lock per bus; the SDKs are not).
    """

    # ----------------------------------------------------------------- lifecycle
    def __enter__(self) -> Bus:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def check_model(
        self,
        servo_id: int,
        expected: ModelTable | str,
        *,
        who: str | None = None,
        number: int | None = None,
        expected_by: str = "the config says",
        hint: str = "fix the config's model, or the servo's id",
    ) -> ModelTable:
        """Is the servo at ``servo_id`` the model ``expected``? The one model check (an arm's
        start, a dry run's read of the real arm, doctor, calibration, servo setup, an id change).

        The servo is pinged unless ``number`` (the model number it already reported, e.g. to a
        scan) is given; a ping that fails raises its own error unchanged (each caller knows
        what silence means). Another model raises ``UnknownModelError`` naming both: "``who``
        is model number N (its name), ``expected_by`` NAME (number)"."""
        want = model_by_name(expected) if isinstance(expected, str) else expected
        if number is None:
            number = self.ping(servo_id)
        if number != want.model_number:
            try:
                actual = model_by_number(number, vendor=self.backend).name
            except UnknownModelError:
                actual = "an unknown model"
            raise UnknownModelError(
                f"{who or f'servo {servo_id}'} is model number {number} ({actual}), "
                f"{expected_by} {want.name} ({want.model_number})",
                servo_id=servo_id,
                hint=hint,
            )
        return want

    def verify_models(self) -> dict[int, ModelTable]:
        """Ping every configured servo and check it is the model the config says it is."""
        for sid, model in self.models.items():
            self.check_model(sid, model)
        return dict(self.models)

    def read_units(
        self, servo_id: int, names: Iterable[str], what: str
    ) -> tuple[dict[str, float], int]:
        """``read_registers``, with each value checked against what its register can hold or
        sense (``CorruptReplyError`` otherwise) and given in the table's unit: volts, degrees
        Celsius, seconds, and percent of the maximum for loads. Callers above the bus never
        scale a raw value themselves."""
        model = self.model_of(servo_id)
        raw, errors = self.read_registers(servo_id, names, what)
        values: dict[str, float] = {}
        for name, value in raw.items():
            lo, hi = sensed_bounds(model.registers[name])
            if not lo <= value <= hi:
                raise CorruptReplyError(f"servo {servo_id}: {name} reads {value}, which it "
                                        "cannot be", servo_id=servo_id)
            values[name] = in_units(model, name, value)
        return values, errors

    def read_unit(self, servo_id: int, name: str) -> float:
        """One register, read as ``read`` does (a flagged error raises), in the table's unit
        (see ``read_units``)."""
        return in_units(self.model_of(servo_id), name, self.read(servo_id, name))

    def raw_of(self, servo_id: int, name: str, value: float) -> int:
        """The raw value of register ``name`` nearest ``value`` in the table's unit (amperes,
        volts ...), for a write; the write checks its range."""
        return raw_of(self.model_of(servo_id), name, value)

    def write_goals(self, goals: Mapping[int, int]) -> None:
        self.sync_write("goal_position", goals)

    def read_positions(self, ids: Sequence[int]) -> dict[int, int]:
        return self.sync_read("present_position", ids)

    def ask_positions(self, ids: Sequence[int]) -> None:
        """Ask for ``read_positions(ids)`` now, take it with ``take_positions`` (see
        ``sync_read_ask``: the wire carries the read while the caller works)."""
        self.sync_read_ask("present_position", ids)

    def take_positions(self, ids: Sequence[int]) -> dict[int, int]:
        return self.sync_read_take("present_position", ids)

    def engage(self, hold: Mapping[int, int]) -> None:
        """Switch torque on so that each servo holds exactly ``hold`` (its present position).

        On Dynamixel the goal register keeps its old value while torque is off, and enabling
        torque drives the horn back to it: so the goal is written first (allowed with torque
        off), then torque. Backends whose servos behave otherwise override this.
        """
        self.write_goals(hold)
        self.set_torque(list(hold), True)

    def torque_states(self, ids: Sequence[int]) -> dict[int, bool]:
        """Whether each servo's torque is on now, in one sync read where the protocol has one.

        Torque can go off behind the controller's back (a brown-out or reboot, the firmware's
        own overload protection): moves read this every few control periods and stop."""
        states = {sid: bool(v) for sid, v in self.sync_read("torque_enable", ids).items()}
        for sid, on in states.items():
            self._note_torque(sid, on)
        return states

    def check_voltages(self, ids: Sequence[int]) -> dict[int, float]:
        """Supply voltage of each servo (volts); a servo outside its model's rated range raises
        ``HardwareError`` naming it (the range ``armctl doctor`` checks). Models that do not
        report their voltage are left out."""
        have = [sid for sid in ids if "present_voltage" in self.model_of(sid).registers]
        raw = self.sync_read("present_voltage", have) if have else {}
        volts: dict[int, float] = {}
        for sid, value in raw.items():
            model = self.models[sid]
            v = value * model.registers["present_voltage"].scale
            volts[sid] = v
            lo, hi = model.voltage_min, model.voltage_max
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                side = "below" if lo is not None and v < lo else "above"
                raise HardwareError(
                    f"servo {sid} ({model.name}) reports {v:.1f} V, {side} its rated "
                    f"{lo:g}..{hi:g} V; refusing to move",
                    servo_id=sid,
                    hint="check the power supply (a 12 V supply on 7.4 V servos, a flat "
                         "battery, a thin cable); armctl doctor checks it",
                )
        return volts

    def set_torque(self, ids: Iterable[int], enabled: bool) -> None:
        """Torque on/off servo by servo, confirmed by each status reply.

        If one servo fails, the others are still switched (a limp command must reach every servo
        that can hear it) and the first error is raised afterwards.
        """
        first: BusError | None = None
        for sid in ids:
            try:
                self.write(sid, "torque_enable", 1 if enabled else 0)
            except BusError as exc:
                if isinstance(exc, PortUnavailableError):
                    raise
                first = first or exc
        if first is not None:
            raise first

    def read_status(self, servo_id: int) -> ServoStatus:
        """Position, voltage, temperature, load, moving, torque and error flags of one servo
        (``armctl.bus.status`` says what they mean). A servo with a hardware alarm still
        answers: the alarm is reported in ``error_flags`` instead of raised."""
        model = self.model_of(servo_id)
        if "present_position" not in model.registers:
            raise UnsupportedError(f"{model.name} has no present_position", servo_id=servo_id)
        values, errors = self.read_registers(servo_id, STATUS_REGISTERS, "status read")
        torque: bool | None = None
        if "torque_enable" in model.registers:
            on, _ = self.read_registers(servo_id, ("torque_enable",), "read of torque_enable")
            torque = bool(on["torque_enable"])
            self._note_torque(servo_id, torque)
        flags = [f for f in self.error_flags(servo_id, errors) if f != "hardware_alert"]
        if "hardware_error_status" in model.registers:
            hw, _ = self.read_registers(servo_id, ("hardware_error_status",),
                                        "read of hardware_error_status")
            flags.extend(f for f in sdk_errors.hardware_flags(model, hw["hardware_error_status"])
                         if f not in flags)
        return servo_status(servo_id, model, values, torque, flags)

    def set_profile(
        self, ids: Iterable[int], velocity: int | None, acceleration: int | None
    ) -> None:
        """Firmware speed/acceleration limits in the model's raw units, where the model has them.

        A model without the register (AX-12A has no acceleration) is skipped for that value; the
        value itself is checked against the register's range like any other write.
        """
        for sid in ids:
            model = self.model_of(sid)
            for name, value in (("profile_velocity", velocity),
                                ("profile_acceleration", acceleration)):
                if value is None:
                    continue
                if name not in model.registers:
                    log.debug("servo %d (%s) has no %s; skipped", sid, model.name, name)
                    continue
                self.write(sid, name, value)

    def cap_speed(self, ticks_per_s: Mapping[int, float]) -> None:
        """A firmware speed cap per servo, given in ticks per second: its profile velocity
        (Dynamixel) or goal speed (Feetech) set to the raw value of at least that speed (the
        table's ``velocity_unit``, rounded up; at least 1, since 0 means "no limit"; at most the
        register's maximum). Models without the register or its unit are skipped."""
        for sid, speed in ticks_per_s.items():
            model = self.model_of(sid)
            unit = model.velocity_unit
            reg = model.registers.get("profile_velocity")
            if not unit or reg is None:
                log.debug("servo %d (%s) has no speed cap; skipped", sid, model.name)
                continue
            lo, hi = reg.bounds()
            raw = math.ceil(speed / unit)
            self.set_profile([sid], int(min(max(raw, max(lo, 1)), hi)), None)

    def write_eeprom(self, servo_id: int, name: str, value: int) -> None:
        """Write a persistent register the vendor's way and verify it by reading it back.

        Torque must be off (Dynamixel refuses EEPROM writes otherwise; armctl applies the same
        rule to Feetech rather than letting an arm drop when it switches torque off by itself).
        The backend's ``_unlock_eeprom``/``_lock_eeprom`` add the vendor's steps (Feetech's
        Lock). Writing ``id`` moves the servo: the read-back is done at the new id. Writing
        ``baud_rate`` switches the servo to the new speed at once: the bus follows it there
        before the lock is written back and the value read back (at the old speed the servo no
        longer hears a word).
        """
        reg = self.register(servo_id, name)
        if not reg.eeprom:
            raise UnsupportedError(
                f"{name!r} is not an EEPROM register", servo_id=servo_id, hint="use write()"
            )
        v = as_int(value, name, servo_id)
        reg.check(v, servo_id)
        if "torque_enable" in self.model_of(servo_id).registers and self.read(
            servo_id, "torque_enable"
        ):
            raise BusError(
                f"servo {servo_id} has torque on; EEPROM ({name}) can only be written with "
                "torque off",
                servo_id=servo_id,
                hint="turn torque off first (armctl torque off), with the arm supported",
            )
        if name == "id" and v != servo_id and v in self.models:
            raise ConfigError(f"id {v} is already taken by another servo on this bus")
        unlocked = self._unlock_eeprom(servo_id)
        target = servo_id
        try:
            if name == "id" and v != servo_id:
                self._move_id(servo_id, v, reg)
                target = v
            else:
                self.write(servo_id, name, v)
                if name == "baud_rate":
                    new_bps = self.model_of(servo_id).baud_rates.get(v)
                    if new_bps is not None and new_bps != self.baudrate:
                        log.info("servo %d: now at %d bps; the bus follows", servo_id, new_bps)
                        self.set_baudrate(new_bps)
        finally:
            if unlocked:
                self._lock_eeprom(target)
        back = self.read(target, name)
        if back != v:
            raise BusError(
                f"servo {target}: {name} reads back {back} after writing {v}",
                servo_id=target,
                hint="the EEPROM may be locked (power-cycle the servo) or the value refused",
            )

    def _move_id(self, old: int, new: int, reg: Register) -> None:
        """Write a new id. Firmware answers that write from the old or the new id (manuals
        differ and the SDKs only accept the old): one try, a missing reply tolerated, then the
        servo must answer a ping at ``new`` with the same model."""
        model = self.models[old]
        data = new.to_bytes(reg.size, self.byteorder(old))
        what = f"write of id={new}"
        try:
            error = self._raw_write_bytes(old, reg.address, data, what, accept=(new,))
            if error:
                raise self._status_error(old, error, what)
        except BusTimeoutError:
            log.debug("no reply from servo %d to its id change; checking id %d", old, new)
        self.models[new] = self.models.pop(old)
        self._torque_on.discard(old)
        self.forget_plans()
        self.check_model(new, model, who=f"after moving servo {old} to id {new}, id {new}",
                         expected_by="before the move it was",
                         hint="another servo may answer at that id: armctl scan")

    def _unlock_eeprom(self, servo_id: int) -> bool:
        """Backend hook before an EEPROM write; returns True if ``_lock_eeprom`` must follow."""
        return False

    def _lock_eeprom(self, servo_id: int) -> None:
        """Backend hook after an EEPROM write (Feetech: Lock = 1)."""
        return None


__all__ = ["Bus", "BusError", "ByteOrder", "ServoStatus", "SyncPlan"]
