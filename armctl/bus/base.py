"""The one small interface every servo bus offers.

A bus speaks ids, register names and raw integer values (ticks). It knows nothing of arms, joints,
angles or geometry: ``armctl.joints`` turns radians into ticks, ``armctl.arm`` decides what to send.

Backends (``dynamixel``, ``feetech``) subclass ``Bus`` and implement the handful of ``_raw_*``
methods on top of the vendor SDK; register names, models, value encoding, retries and all-or-nothing
checks live here once. The ``sim`` backend is not a separate class: it is a real backend whose serial
port is a stand-in that emulates servos byte for byte (see ``armctl.bus.sim``).
"""

from __future__ import annotations

import abc
import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import ClassVar

from armctl.bus.models import ModelTable, Register, model_by_name, model_by_number
from armctl.errors import (
    BusError,
    BusTimeoutError,
    CorruptReplyError,
    UnknownModelError,
    UnsupportedError,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ServoStatus:
    """One servo's health, in SI units where the model says how to convert."""

    servo_id: int
    position: int  # ticks
    voltage: float | None  # volts
    temperature: float | None  # degrees Celsius
    load: float | None  # percent of max, signed, where the model reports it
    moving: bool | None
    torque_enabled: bool | None
    error_flags: tuple[str, ...] = field(default=())


class Bus(abc.ABC):
    """A serial servo bus (one port, one baud rate, one protocol).

    Use as a context manager. ``servos`` maps id -> model name (e.g. ``{1: "xl430-w250"}``); ids not
    listed can still be pinged and scanned, and are identified by their model number on first ping.
    """

    backend: ClassVar[str]

    def __init__(
        self,
        port: str,
        baudrate: int = 1_000_000,
        *,
        protocol: float | None = None,
        servos: Mapping[int, str] | None = None,
        retries: int = 2,
    ) -> None:
        self.port = port
        self.baudrate = int(baudrate)
        self.protocol = protocol
        self.retries = int(retries)
        self.models: dict[int, ModelTable] = {}
        for sid, name in (servos or {}).items():
            self.models[int(sid)] = model_by_name(name)
        self.is_open = False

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

    @abc.abstractmethod
    def open(self) -> None:
        """Open the port. Raises ``PortUnavailableError`` (or ``PortBusyError``)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Close the port. Idempotent; never raises for an already-closed port."""

    # ----------------------------------------------------------------- raw access (backends)
    @abc.abstractmethod
    def _raw_ping(self, servo_id: int) -> int:
        """Return the model number, or raise a typed ``BusError``."""

    @abc.abstractmethod
    def _raw_read(self, servo_id: int, address: int, size: int) -> int:
        """Unsigned value of ``size`` bytes, in the vendor's byte order."""

    @abc.abstractmethod
    def _raw_write(self, servo_id: int, address: int, size: int, value: int) -> None:
        """Write an unsigned value and wait for the status reply."""

    @abc.abstractmethod
    def _raw_sync_write(self, address: int, size: int, values: Mapping[int, int]) -> None:
        """One packet for all ids (no replies on the wire)."""

    @abc.abstractmethod
    def _raw_sync_read(self, address: int, size: int, ids: Sequence[int]) -> dict[int, int]:
        """All ids or an exception: never a partial result."""

    @abc.abstractmethod
    def encode(self, register: Register, value: int) -> int:
        """Signed value -> the unsigned value stored (two's complement or sign-magnitude)."""

    @abc.abstractmethod
    def decode(self, register: Register, raw: int) -> int:
        """Inverse of ``encode``."""

    # ----------------------------------------------------------------- models and registers
    def model_of(self, servo_id: int) -> ModelTable:
        model = self.models.get(servo_id)
        if model is None:
            number = self.ping(servo_id)
            model = self.models[servo_id] = model_by_number(number, vendor=self.backend)
        return model

    def register(self, servo_id: int, name: str) -> Register:
        model = self.model_of(servo_id)
        try:
            return model.registers[name]
        except KeyError:
            raise UnsupportedError(
                f"servo {servo_id} ({model.name}) has no register {name!r}",
                servo_id=servo_id,
                hint=f"known registers: {', '.join(sorted(model.registers))}",
            ) from None

    def _common_register(self, ids: Iterable[int], name: str) -> Register:
        """The register all ``ids`` share (sync packets need one address and size for all)."""
        regs = {sid: self.register(sid, name) for sid in ids}
        first = next(iter(regs.values()))
        for sid, reg in regs.items():
            if (reg.address, reg.size) != (first.address, first.size):
                raise UnsupportedError(
                    f"{name!r} is at a different address on servo {sid}; cannot sync "
                    "servos of these models in one packet",
                    servo_id=sid,
                )
        return first

    # ----------------------------------------------------------------- public API
    def ping(self, servo_id: int) -> int:
        """Model number of the servo at ``servo_id``."""
        return self._retry(lambda: self._raw_ping(servo_id), servo_id)

    def scan(self, ids: Iterable[int] = range(0, 253)) -> dict[int, int]:
        """id -> model number for every id that answers."""
        found: dict[int, int] = {}
        for sid in ids:
            try:
                found[sid] = self._raw_ping(sid)
            except BusTimeoutError:
                continue
        return found

    def read(self, servo_id: int, name: str) -> int:
        reg = self.register(servo_id, name)
        raw = self._retry(lambda: self._raw_read(servo_id, reg.address, reg.size), servo_id)
        return self.decode(reg, raw)

    def write(self, servo_id: int, name: str, value: int) -> None:
        reg = self.register(servo_id, name)
        reg.check(int(value), servo_id)
        self._raw_write(servo_id, reg.address, reg.size, self.encode(reg, int(value)))

    def sync_write(self, name: str, values: Mapping[int, int]) -> None:
        """Write ``name`` on many servos in a single packet; every value checked before sending."""
        if not values:
            return
        reg = self._common_register(values, name)
        encoded = {}
        for sid, value in values.items():
            self.register(sid, name).check(int(value), sid)
            encoded[sid] = self.encode(reg, int(value))
        self._raw_sync_write(reg.address, reg.size, encoded)

    def sync_read(self, name: str, ids: Sequence[int]) -> dict[int, int]:
        if not ids:
            return {}
        reg = self._common_register(ids, name)
        raw = self._retry(lambda: self._raw_sync_read(reg.address, reg.size, list(ids)), None)
        return {sid: self.decode(reg, raw[sid]) for sid in ids}

    # convenience, in the words a controller uses
    def write_goals(self, goals: Mapping[int, int]) -> None:
        self.sync_write("goal_position", goals)

    def read_positions(self, ids: Sequence[int]) -> dict[int, int]:
        return self.sync_read("present_position", ids)

    def set_torque(self, ids: Iterable[int], enabled: bool) -> None:
        for sid in ids:
            self.write(sid, "torque_enable", 1 if enabled else 0)

    @abc.abstractmethod
    def read_status(self, servo_id: int) -> ServoStatus: ...

    @abc.abstractmethod
    def set_profile(
        self, ids: Iterable[int], velocity: int | None, acceleration: int | None
    ) -> None:
        """Firmware speed/acceleration limits in the model's raw units, where the model has them."""

    @abc.abstractmethod
    def write_eeprom(self, servo_id: int, name: str, value: int) -> None:
        """Write a persistent register the vendor's way (torque off, unlock) and verify by reading
        it back; raises ``BusError`` if the read-back differs."""

    # ----------------------------------------------------------------- helpers
    def _retry(self, fn: object, servo_id: int | None) -> int | dict[int, int]:  # type: ignore[return]
        """Reads are idempotent: retry timeouts and corrupt replies a bounded number of times."""
        last: BusError | None = None
        for attempt in range(self.retries + 1):
            try:
                return fn()  # type: ignore[operator,no-any-return]
            except (BusTimeoutError, CorruptReplyError) as exc:
                last = exc
                log.debug("retry %d after %s", attempt + 1, exc)
        assert last is not None
        raise last

    @staticmethod
    def unknown_model(servo_id: int, number: int) -> UnknownModelError:
        return UnknownModelError(f"servo {servo_id} reports unknown model number {number}")


__all__ = ["Bus", "BusError", "ServoStatus"]
