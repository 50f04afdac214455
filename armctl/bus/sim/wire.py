"""``SimWire``: a stand-in for ``serial.Serial`` with emulated servos on the other end.

Both vendors' SDKs drive a port through a handful of calls (``write``, a non-blocking ``read``,
``in_waiting``, ``reset_input_buffer``, ``flush`` ...). SimWire implements those, frames what the
host writes exactly as servo firmware would (resynchronising after garbage), executes each
instruction on the servos that hear it, and queues their status packets, so the real SDK code runs
unchanged on top.

Timing. Each reply is stamped (in ``trace`` and ``reply_times``) with when it would start on a
real bus: the end of the host packet (10 bits a byte at ``baudrate``), plus the servo's return
delay, after any reply before it in the same exchange. By default replies are readable at once
(``read`` never waits, so tests on a VirtualClock run at full speed). With ``realtime=True`` (the
pty server) a reply becomes readable only when the wire's clock reaches its stamp, as on a real
bus.
A servo hears nothing unless its baud_rate register selects the wire's ``baudrate``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING

import serial

from armctl.bus.defaults import DEFAULT_BAUDRATE
from armctl.bus.models import ModelTable, model_by_name
from armctl.bus.protocol import (
    BROADCAST_ID,
    INSTRUCTIONS,
    Framer,
    Instruction,
    decode,
    encode_instruction,
    encode_status,
    parse_instruction,
    wire_for,
)
from armctl.bus.sim.faults import Faults
from armctl.bus.sim.servo import SimServo, WriteRejected
from armctl.bus.sim.trace import DecodedInstruction, TraceEntry, decode_trace
from armctl.clock import RealClock
from armctl.errors import ConfigError, CorruptReplyError

if TYPE_CHECKING:
    from armctl.clock import Clock

log = logging.getLogger(__name__)

# protocol 1.0 has error bits, not codes: how the firmware reports each refusal
_V1_REFUSAL = {
    "data_range": "range",
    "data_length": "range",
    "access": "range",
    "data_limit": "angle_limit",
    "angle_limit": "angle_limit",
    "instruction": "instruction",
    "checksum": "checksum",
}


class SimWire:
    def __init__(
        self,
        family: str = "dynamixel",
        protocol: float | None = None,
        servos: Mapping[int, str | ModelTable] | None = None,
        clock: Clock | None = None,
        baudrate: int = DEFAULT_BAUDRATE,
        port: str = "sim",
        realtime: bool = False,
    ) -> None:
        self.family = family.strip().lower()
        self.wire = wire_for(self.family, protocol)
        self.protocol = 2.0 if self.wire == "dxl2" else 1.0
        self.clock: Clock = clock if clock is not None else RealClock()
        self.port = port
        self.name = port
        self.timeout: float | None = 0
        self.write_timeout: float | None = None
        self._baudrate = int(baudrate)
        self.is_open = True
        self.trace: list[TraceEntry] = []
        self.record_trace = True
        self.faults = Faults(self)
        self._framer = Framer(self.wire)
        self._rx = bytearray()  # readable now
        self._later: list[tuple[float, bytes]] = []  # (ready time, bytes), realtime mode only
        # late replies on an instant wire: (wall-clock time due, bytes); see ``_release``
        self._held: list[tuple[float, bytes]] = []
        self.realtime = realtime
        self.reply_times: list[tuple[int, float]] = []  # (servo id, start time) of each reply
        self._bus_free_at = 0.0
        self._lock = threading.RLock()
        self.servos: dict[int, SimServo] = {}
        for servo_id, model in (servos or {}).items():
            self.add_servo(servo_id, model)

    def attach_host(self, other: SimWire) -> None:
        """Make ``other`` a second host on this wire's servos: the same servo objects under the
        same lock, so two hosts (a command and the live view's share) see one set of servos and
        exchange one packet at a time."""
        other.servos = self.servos
        other._lock = self._lock

    @property
    def lock(self) -> threading.RLock:
        """The wire's lock: held by whatever changes servos from another thread (the scripted
        hand beside a pty server), so a reply never mixes two moments."""
        return self._lock

    # --- building the bus ------------------------------------------------------------------------

    def add_servo(self, servo_id: int, model: str | ModelTable) -> SimServo:
        table = model_by_name(model) if isinstance(model, str) else model
        if table.vendor != self.family:
            raise ConfigError(
                f"servo {servo_id}: {table.name} is a {table.vendor} servo, not {self.family}",
                hint="put each family on its own bus",
            )
        if self.protocol not in table.protocols:
            raise ConfigError(
                f"servo {servo_id}: {table.name} does not speak protocol {self.protocol}",
                hint=f"it speaks {', '.join(str(p) for p in table.protocols)}",
            )
        if not 0 <= servo_id <= 252:
            raise ConfigError(f"servo id {servo_id} out of range 0..252")
        with self._lock:
            servo = SimServo(table, servo_id, self.clock, self.wire)
            servo.set("baud_rate", self._baud_value(table, servo_id))
            self.servos[servo_id] = servo
        return servo

    def servo(self, servo_id: int) -> SimServo:
        """The servo now at ``servo_id`` (a typed error, not a KeyError, if there is none)."""
        servo = self.servos.get(servo_id)
        if servo is None:
            raise ConfigError(
                f"no servo {servo_id} on the simulated bus",
                hint=f"its ids: {', '.join(str(i) for i in sorted(self.servos))}",
            )
        return servo

    def _baud_value(self, table: ModelTable, servo_id: int) -> int:
        value = table.baud_value(self._baudrate)
        if value is None:
            raise ConfigError(
                f"servo {servo_id}: {table.name} cannot run at {self._baudrate} bps",
                hint=f"it can: {', '.join(str(b) for b in sorted(table.baud_rates.values()))}",
            )
        return value

    # --- the serial.Serial surface the SDKs use --------------------------------------------------

    @property
    def baudrate(self) -> int:
        return self._baudrate

    @baudrate.setter
    def baudrate(self, value: int) -> None:
        """Changing the host's speed does not change the servos': they stop hearing it. Replies
        still on their way at the old speed (a late one, on a loaded machine) are lost: at the
        new speed a real UART reads them as framing errors, never as a packet."""
        with self._lock:
            if int(value) != self._baudrate:
                self._rx.clear()
                self._held.clear()
                self._later.clear()
            self._baudrate = int(value)
            self._framer.reset()

    @property
    def byte_time(self) -> float:
        """Seconds per byte on the wire: 10 bits (start, 8 data, stop)."""
        return 10.0 / self._baudrate

    @property
    def in_waiting(self) -> int:
        self._check_port()
        with self._lock:
            self._release()
            return len(self._rx)

    def write(self, data: bytes | bytearray | list[int]) -> int:
        self._check_port()
        chunk = bytes(data)
        with self._lock:
            now = self.clock.now()
            if self.record_trace:
                self.trace.append(TraceEntry("tx", chunk, now))
            # the host packet has left the adapter when its last byte is on the wire
            self._bus_free_at = max(now, self._bus_free_at) + len(chunk) * self.byte_time
            if self._held:  # late replies from before: they arrive behind this packet's clear
                for _due, held in self._held:
                    self._rx += held
                self._held.clear()
            for frame in self._framer.feed(chunk):
                if self.faults.host_packet():
                    break
                self._execute(frame)
            self._framer.pop_errors()
        self._check_port()
        return len(chunk)

    def read(self, size: int = 1) -> bytes:
        self._check_port()
        with self._lock:
            self._release()
            out = bytes(self._rx[:size])
            del self._rx[:size]
        return out

    def reset_input_buffer(self) -> None:
        with self._lock:
            self._release()
            self._rx.clear()

    def _release(self) -> None:
        if self._held:
            # Lateness is host-side (a busy host, the USB latency timer), so it is counted on
            # the wall clock the host's timeouts run on, even when servos move on a virtual one.
            wall = time.monotonic()
            while self._held and self._held[0][0] <= wall:
                self._rx += self._held.pop(0)[1]
        if self._later:
            now = self.clock.now()
            while self._later and self._later[0][0] <= now:
                self._rx += self._later.pop(0)[1]

    def next_reply_in(self) -> float | None:
        """Seconds until the next reply on its way becomes readable (0.0: one is readable now),
        or None when none is: a server in real time (the pty's) sleeps exactly that long instead
        of polling, so a reply leaves when it is due, not up to a poll period later."""
        with self._lock:
            if self._rx:
                return 0.0
            waits = []
            if self._later:
                waits.append(self._later[0][0] - self.clock.now())
            if self._held:
                waits.append(self._held[0][0] - time.monotonic())
            return max(0.0, min(waits)) if waits else None

    def reset_output_buffer(self) -> None:
        pass  # writes are delivered at once: nothing is ever waiting to go out

    def flush(self) -> None:
        pass

    def open(self) -> None:
        self.is_open = True

    def close(self) -> None:
        self.is_open = False

    def _check_port(self) -> None:
        if self.faults.disconnected or not self.is_open:
            what = "vanished (simulated unplug)" if self.faults.disconnected else "is closed"
            raise serial.SerialException(f"simulated port {self.port} {what}")

    # --- test-side API ---------------------------------------------------------------------------

    def instructions(self) -> list[DecodedInstruction]:
        with self._lock:
            return decode_trace(self.wire, self.trace, self._models())

    def goal_writes(self) -> list[tuple[float, dict[int, int]]]:
        """``(time, {id: goal_ticks})`` for every write or sync write that set goal_position."""
        out: list[tuple[float, dict[int, int]]] = []
        for inst in self.instructions():
            if inst.instruction not in ("write", "sync_write", "reg_write", "bulk_write"):
                continue
            goals = {
                servo_id: regs["goal_position"]
                for servo_id, regs in inst.registers.items()
                if "goal_position" in regs
            }
            if goals:
                out.append((inst.time, goals))
        return out

    def clear_trace(self) -> None:
        with self._lock:
            self.trace.clear()
            self.reply_times.clear()

    def _models(self) -> dict[int, ModelTable]:
        return {servo.id: servo.model for servo in self.servos.values()}

    # --- executing host packets ------------------------------------------------------------------

    def _hearing(self, servo_id: int) -> list[SimServo]:
        """Servos that hear a packet to ``servo_id`` (matching id and baud rate)."""
        out = []
        for servo in self.servos.values():
            if servo_id not in (BROADCAST_ID, servo.id) or servo.id in self.faults.muted:
                continue
            if servo.model.baud_rates.get(servo.baud_value) != self._baudrate:
                continue
            out.append(servo)
        out.sort(key=lambda s: s.id)
        return out

    def _execute(self, frame: bytes) -> None:
        try:
            packet = decode(self.wire, frame, status=False)
        except CorruptReplyError:
            return
        try:
            inst = parse_instruction(packet)
        except CorruptReplyError as exc:
            log.debug("sim: ignoring malformed instruction: %s", exc)
            if self.wire != "feetech" and packet.id != BROADCAST_ID:
                known = packet.code in INSTRUCTIONS[self.wire].values()
                for servo in self._hearing(packet.id):
                    self._reply(servo, "data_length" if known else "instruction", b"", "error")
            return
        handler = getattr(self, f"_do_{inst.name}", None)
        if handler is None:
            for servo in self._hearing(inst.id) if inst.id != BROADCAST_ID else []:
                self._reply(servo, "instruction", b"", "error")
            return
        handler(inst)
        self.servos = {servo.id: servo for servo in self.servos.values()}  # an id may have changed

    def _do_ping(self, inst: Instruction) -> None:
        for servo in self._hearing(inst.id):
            params = b""
            if self.wire == "dxl2":
                params = servo.model.register("model_number").encode(servo.model.model_number)
                params += bytes((servo.get("firmware_version") & 0xFF,))
            self._reply(servo, None, params, "ping")

    def _do_read(self, inst: Instruction) -> None:
        if inst.id == BROADCAST_ID:
            return
        for servo in self._hearing(inst.id):
            self._answer_read(servo, inst.address or 0, inst.size or 0)

    def _answer_read(self, servo: SimServo, address: int, size: int) -> None:
        try:
            data = servo.read(address, size)
        except WriteRejected as exc:
            self._reply(servo, exc.reason, b"", "read")
            return
        self._reply(servo, None, data, "read")

    def _do_write(self, inst: Instruction) -> None:
        for servo in self._hearing(inst.id):
            reason = self._apply(servo, inst.address or 0, inst.data[inst.id])
            if inst.id != BROADCAST_ID:
                self._reply(servo, reason, b"", "write")

    def _do_reg_write(self, inst: Instruction) -> None:
        for servo in self._hearing(inst.id):
            servo.pending_write = (inst.address or 0, inst.data[inst.id])
            if inst.id != BROADCAST_ID:
                self._reply(servo, None, b"", "write")

    def _do_action(self, inst: Instruction) -> None:
        for servo in self._hearing(inst.id):
            if servo.pending_write is not None:
                address, data = servo.pending_write
                servo.pending_write = None
                self._apply(servo, address, data)
            if inst.id != BROADCAST_ID:
                self._reply(servo, None, b"", "write")

    def _do_sync_write(self, inst: Instruction) -> None:
        for servo in self._hearing(BROADCAST_ID):
            if servo.id in inst.data:
                self._apply(servo, inst.address or 0, inst.data[servo.id])

    def _do_bulk_write(self, inst: Instruction) -> None:
        targets = {servo_id: address for servo_id, address, _ in inst.reads}
        for servo in self._hearing(BROADCAST_ID):
            if servo.id in inst.data:
                self._apply(servo, targets[servo.id], inst.data[servo.id])

    def _do_sync_read(self, inst: Instruction) -> None:
        """Each listed servo answers in the order the packet lists them (the order the SDKs
        read their replies in), as if it were a read of its own."""
        hearing = {servo.id: servo for servo in self._hearing(BROADCAST_ID)}
        for servo_id in inst.ids:
            servo = hearing.get(servo_id)
            if servo is not None and servo.model.family != "scs":  # SCS has no sync read
                self._answer_read(servo, inst.address or 0, inst.size or 0)

    def _do_bulk_read(self, inst: Instruction) -> None:
        hearing = {servo.id: servo for servo in self._hearing(BROADCAST_ID)}
        for servo_id, address, size in inst.reads:
            if servo_id in hearing:
                self._answer_read(hearing[servo_id], address, size)

    def _do_reboot(self, inst: Instruction) -> None:
        for servo in self._hearing(inst.id):
            if inst.id != BROADCAST_ID:
                self._reply(servo, None, b"", "write")
            servo.power_cycle()

    def _do_factory_reset(self, inst: Instruction) -> None:
        for servo in self._hearing(inst.id):
            if inst.id != BROADCAST_ID:
                self._reply(servo, None, b"", "write")
            keep = {"id": servo.id, "baud_rate": servo.get("baud_rate")}
            for reg in servo.model.registers.values():
                if reg.eeprom and reg.writable:
                    servo.set(reg.name, reg.default)
            # option 0x01 keeps the id, 0x02 keeps id and baud (protocol 2.0); 1.0 keeps neither
            option = inst.option or 0
            if option in (1, 2):
                servo.set("id", keep["id"])
            if option == 2:
                servo.set("baud_rate", keep["baud_rate"])
            servo.power_cycle()

    def _apply(self, servo: SimServo, address: int, data: bytes) -> str | None:
        try:
            servo.write(address, data)
        except WriteRejected as exc:
            log.debug("sim: id %d refused write at %d: %s", servo.id, address, exc.reason)
            return exc.reason
        return None

    # --- replies ---------------------------------------------------------------------------------

    def _reply(self, servo: SimServo, refusal: str | None, params: bytes, kind: str) -> None:
        if not self._status_level_allows(servo, kind):
            return
        sid, error, params, mangle = self.faults.shape_reply(
            servo.id, self._error_byte(servo, refusal), params
        )
        if mangle == "wrong_instruction":
            # protocol 2.0: a packet that is not a status (0x55); 1.0/Feetech: an echoed read
            frame = encode_instruction(self.wire, sid, 0x02, params)
        else:
            frame = encode_status(self.wire, sid, error, params)
        start = self._bus_free_at + servo.get("return_delay") * 2e-6
        sent = self.faults.filter_reply(servo.id, frame)
        if sent is None:
            return
        self._bus_free_at = start + len(sent) * self.byte_time
        if self.record_trace:  # like the trace: an endless dry run must not grow without bound
            self.reply_times.append((servo.id, start))
        late = self.faults.reply_delay(servo.id)
        if self.realtime:
            # a late reply (a busy host, a USB latency timer) delays what comes after it too:
            # the host receives bytes in the order they crossed the wire
            ready = self._bus_free_at + late
            if self._later:
                ready = max(ready, self._later[-1][0])
            self._later.append((ready, sent))
        elif late > 0.0:
            due = time.monotonic() + late
            if self._held:  # bytes reach the host in the order they crossed the wire
                due = max(due, self._held[-1][0])
            self._held.append((due, sent))
        else:
            self._rx += sent
        if self.record_trace:
            self.trace.append(TraceEntry("rx", sent, start))

    def _status_level_allows(self, servo: SimServo, kind: str) -> bool:
        if kind == "ping":
            return True
        level = (
            servo.get("status_return_level")
            if "status_return_level" in servo.model.registers
            else 2
        )
        if self.wire == "feetech":  # 0: answer ping and read only; 1: answer everything
            return kind == "read" or level >= 1
        if kind == "read":
            return level >= 1
        return level >= 2

    def _error_byte(self, servo: SimServo, refusal: str | None) -> int:
        model = servo.model
        if self.wire == "dxl2":
            codes = {name: code for code, name in model.error_codes.items()}
            error = codes.get(refusal, 1) if refusal else 0
            return error | (0x80 if servo.hardware_error else 0)
        bits = {name: mask for mask, name in model.error_bits.items()}
        error = servo.hardware_error
        if refusal and self.wire == "dxl1":
            error |= bits.get(_V1_REFUSAL.get(refusal, "range"), 0)
        return error & 0x7F
