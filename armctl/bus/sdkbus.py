"""What the two SDK backends share: opening a port (or attaching a stand-in), the device lock,
closing, changing speed, and recognising a port that vanished.

The vendors' SDKs have near-identical port handlers (the Feetech one is a fork of ROBOTIS's), so
one life cycle serves both; each backend supplies its SDK's port class and packet handler.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Sequence
from typing import Any, ClassVar

import serial

from armctl.bus import sdk_errors
from armctl.bus.base import Bus, SyncPlan
from armctl.bus.portlock import PortLock
from armctl.errors import ConfigError, CorruptReplyError, PortUnavailableError

log = logging.getLogger(__name__)

try:  # a tty whose other end vanished raises termios.error, which is not an OSError
    import termios

    PORT_ERRORS: tuple[type[BaseException], ...] = (
        serial.SerialException, OSError, termios.error
    )
except ImportError:  # pragma: no cover - Windows
    PORT_ERRORS = (serial.SerialException, OSError)


class PortExtras:
    """Mixed into each SDK's ``PortHandler``: a per-port latency (the SDKs hard-code 16 ms in
    their reply timeout), attaching a stand-in serial object, and changing speed in place."""

    latency_ms: float
    ser: Any
    baudrate: int
    is_open: bool
    tx_time_per_byte: float
    packet_start_time: float
    packet_timeout: float

    getCurrentTime: Any  # provided by the SDK's PortHandler (mixed in after this class)

    def setPacketTimeout(self, packet_length: int) -> None:
        # The SDKs' formula, with their LATENCY_TIMER constant made per-port: a servo that is
        # not there costs 2 x latency + 2 ms, 34 ms on a default FTDI adapter, 4 ms at 1 ms.
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + 2.0

    def attach(self, ser: Any, baudrate: int) -> None:
        """Use ``ser`` (e.g. a ``SimWire``) as the serial port instead of opening a device."""
        self.ser = ser
        self.is_open = True
        self.set_speed(baudrate)
        ser.reset_input_buffer()

    def set_speed(self, baudrate: int) -> None:
        self.ser.baudrate = baudrate
        self.baudrate = baudrate
        self.tx_time_per_byte = (1000.0 / baudrate) * 10.0


def _open_error(port: str, exc: BaseException) -> PortUnavailableError:
    """Why a port would not open, in words a user can act on (pyserial repeats itself)."""
    import errno

    code = getattr(exc, "errno", None)
    if code == errno.ENOENT:
        return PortUnavailableError(
            f"no such port: {port}",
            hint="is the adapter plugged in? list candidates with `ls /dev/ttyUSB* /dev/ttyACM*` "
            "(or /dev/serial/by-id/), then pass --port",
        )
    if code in (errno.EACCES, errno.EPERM):
        return PortUnavailableError(
            f"permission denied opening {port}",
            hint="add yourself to the port's group: sudo usermod -aG dialout $USER, then log in "
            "again (armctl doctor checks this)",
        )
    if code == errno.EBUSY:
        return PortUnavailableError(
            f"{port} is busy: another program has it open",
            hint="close it (brltty is known to grab CH340 adapters; armctl doctor finds it)",
        )
    return PortUnavailableError(f"cannot open {port}: {exc}")


class SdkBus(Bus):
    """The life cycle of a bus on a vendor SDK's port handler.

    With a ``serial`` stand-in, no device is opened and no lock is taken; otherwise ``open()``
    takes the device's advisory lock (``PortBusyError`` names the holder) and opens it.
    """

    SDK_NAME: ClassVar[str]
    SDK_BAUDS: ClassVar[tuple[int, ...]]

    def _init_port(self, serial_obj: Any, latency_ms: float) -> None:
        self._serial = serial_obj
        self._latency_ms = float(latency_ms)
        self._port: Any = None
        self._portlock: PortLock | None = None

    def _check_baud(self, baudrate: int) -> None:
        if int(baudrate) not in self.SDK_BAUDS:
            raise ConfigError(
                f"baud rate {baudrate} is not one {self.SDK_NAME} can set",
                key="bus.baudrate",
                hint=f"use one of {', '.join(map(str, self.BAUDRATES))}",
            )

    def _new_port(self) -> Any:
        """A fresh port handler of the SDK (with ``PortExtras``)."""
        raise NotImplementedError

    def _on_open(self) -> None:
        """After the port is ready (e.g. create the packet handler)."""

    def open(self) -> None:
        if self.is_open:
            return
        port = self._new_port()
        if self._serial is not None:
            port.attach(self._serial, self.baudrate)
        else:
            lock = PortLock(self.port)
            lock.acquire()
            try:
                port.baudrate = self.baudrate
                if not port.openPort():
                    raise ConfigError(f"baud rate {self.baudrate} rejected by {self.SDK_NAME}")
            except PORT_ERRORS as exc:
                lock.release()
                raise _open_error(self.port, exc) from None
            except BaseException:
                lock.release()
                raise
            self._portlock = lock
        if self.tap is not None:
            from armctl.bus.tap import TapSerial

            port.ser = TapSerial(port.ser, self.tap)
        self._port = port
        self._on_open()
        self.is_open = True

    def close(self) -> None:
        with self._lock:
            port, self._port = self._port, None
            self.is_open = False
            self._forget_plans()
            if port is not None and self._serial is None:
                try:
                    port.closePort()
                except Exception as exc:  # a vanished device may refuse even to close
                    log.debug("closing %s: %s", self.port, exc)
            if self._portlock is not None:
                self._portlock.release()
                self._portlock = None

    def set_baudrate(self, baudrate: int) -> None:
        self._check_baud(baudrate)
        with self._transaction():
            port = self._require_port()
            try:
                port.set_speed(int(baudrate))
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None
            self.baudrate = int(baudrate)

    # The SDKs' packet handlers share these calls and their return shapes; ``_ph`` is the
    # backend's packet handler, result 0 is COMM_SUCCESS in both.
    _ph: Any

    def _raw_read_bytes(self, servo_id: int, address: int, length: int, what: str
                        ) -> tuple[bytes, int]:
        with self._transaction():
            port = self._require_port()
            try:
                data, result, error = self._ph.readTxRx(port, servo_id, address, length)
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None
        if result != 0:
            raise sdk_errors.comm_error(self.backend, result, servo_id, what)
        if len(data) != length:
            raise CorruptReplyError(
                f"servo {servo_id}: short reply ({len(data)} of {length} bytes) during {what}",
                servo_id=servo_id,
            )
        return bytes(data), int(error)

    def _raw_write_bytes(self, servo_id: int, address: int, data: bytes, what: str) -> int:
        with self._transaction():
            port = self._require_port()
            try:
                result, error = self._ph.writeTxRx(port, servo_id, address, len(data), data)
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None
        if result != 0:
            raise sdk_errors.comm_error(self.backend, result, servo_id, what)
        return int(error)

    def _sequential_read(self, plan: SyncPlan) -> list[int]:
        """Where there is no sync or bulk read (protocol 1.0 AX, Feetech SCS): one read per
        servo, each retried, each decoded in its servo's byte order."""
        what = f"read of {plan.name}"
        out: list[int] = []
        for sid, order in zip(plan.ids, plan.orders, strict=True):
            data, error = self._retry(
                functools.partial(self._raw_read_bytes, sid, plan.address, plan.size, what)
            )
            if error:
                raise self._status_error(sid, error, what)
            out.append(int.from_bytes(data, order))
        return out

    def _new_sync_write(self, port: Any, address: int, size: int) -> Any:
        """The SDK's ``GroupSyncWrite`` for one register."""
        raise NotImplementedError

    def _raw_sync_write(self, plan: SyncPlan, data: Sequence[bytes]) -> None:
        """One packet for all servos, no replies. The SDK group object is built once per plan
        and only its parameters change from one control period to the next (hot path)."""
        with self._transaction():
            port = self._require_port()
            group = plan.handle
            if group is None:
                group = plan.handle = self._new_sync_write(port, plan.address, plan.size)
                for sid, d in zip(plan.ids, data, strict=True):
                    group.addParam(sid, d)
            else:
                change = group.changeParam
                for sid, d in zip(plan.ids, data, strict=True):
                    change(sid, d)
            try:
                result = group.txPacket()
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None
        if result != 0:  # COMM_SUCCESS in both SDKs
            raise sdk_errors.comm_error(self.backend, result, None, f"sync write of {plan.name}")

    def _require_port(self) -> Any:
        port = self._port
        if port is None:
            raise PortUnavailableError(
                f"bus on {self.port} is not open", hint="use `with bus:` or call bus.open()"
            )
        return port

    def _vanished(self, port: Any, exc: BaseException) -> PortUnavailableError:
        port.is_using = False  # the SDK leaves its busy flag set when the port raises mid-packet
        return sdk_errors.port_vanished(self.port, exc)
