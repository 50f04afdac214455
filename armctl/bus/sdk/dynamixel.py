"""Dynamixel protocol 1.0 and 2.0 on ROBOTIS's own ``dynamixel_sdk``.

Everything vendor-specific the base class cannot know lives here: the SDK's port and packet
handlers, its result codes (translated in ``sdk_errors``), two's-complement values, and how to
read many servos at once. Protocol 2.0 has Sync Read. Protocol 1.0 has none: MX-series firmware
has Bulk Read (one request, every servo answers in turn), AX-12A has neither, so it falls back to
one read per servo. ``scripts/bench_bus.py`` measures the two fallbacks against each other.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any, ClassVar

import dynamixel_sdk as dxl

from armctl.bus import sdk_errors
from armctl.bus.defaults import (
    DEFAULT_BAUDRATE,
    DEFAULT_LATENCY_MS,
    DEFAULT_RETRIES,
    DYNAMIXEL_PROTOCOL,
    DYNAMIXEL_PROTOCOLS,
)
from armctl.bus.sdk.base import SdkBus
from armctl.bus.sdk.port import PORT_ERRORS, PortExtras
from armctl.bus.transport import SyncPlan
from armctl.clock import Clock
from armctl.errors import BusError, ConfigError, CorruptReplyError

log = logging.getLogger(__name__)

_OK = dxl.COMM_SUCCESS
_SDK_BAUDS: tuple[int, ...] = (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
    1_000_000, 1_152_000, 2_000_000, 2_500_000, 3_000_000, 3_500_000, 4_000_000,
)


class _Port(PortExtras, dxl.PortHandler):  # type: ignore[misc]
    """The SDK's port handler, able to run on a given serial object and with a settable latency
    (``PortExtras``): the SDK sizes every reply timeout from a 16 ms module constant."""

    def __init__(self, name: str, latency_ms: float) -> None:
        super().__init__(name)
        self.latency_ms = latency_ms


class DynamixelBus(SdkBus):
    """ROBOTIS Dynamixel servos, protocol 1.0 (AX, MX) or 2.0 (X series), on ``dynamixel_sdk``.

    With ``serial=`` given (a pyserial-like object such as ``SimWire``) no device is opened and no
    lock is taken; otherwise ``open()`` takes the device's advisory lock (``PortBusyError`` names
    the holder) and opens it.
    """

    backend: ClassVar[str] = "dynamixel"
    SDK_NAME: ClassVar[str] = "dynamixel_sdk"
    RX_TIMEOUT: ClassVar[int] = dxl.COMM_RX_TIMEOUT  # -3001
    TX_FAIL: ClassVar[int] = dxl.COMM_TX_FAIL  # -1001
    TX_ERROR: ClassVar[int] = dxl.COMM_TX_ERROR  # -2000
    SDK_BAUDS: ClassVar[tuple[int, ...]] = _SDK_BAUDS
    BAUDRATES: ClassVar[tuple[int, ...]] = (
        1_000_000, 57_600, 115_200, 2_000_000, 3_000_000, 4_000_000, 9_600,
    )

    def __init__(
        self,
        port: str,
        baudrate: int = DEFAULT_BAUDRATE,
        *,
        protocol: float = DYNAMIXEL_PROTOCOL,
        servos: Mapping[int, str] | None = None,
        retries: int = DEFAULT_RETRIES,
        serial: Any = None,
        latency_ms: float = DEFAULT_LATENCY_MS,
        read_fallback: str = "auto",
        clock: Clock | None = None,
    ) -> None:
        if protocol not in DYNAMIXEL_PROTOCOLS:
            raise ConfigError(f"Dynamixel protocol must be 1.0 or 2.0, not {protocol!r}",
                              key="bus.protocol")
        self._check_baud(baudrate)
        if read_fallback not in ("auto", "bulk", "sequential"):
            raise ConfigError(f"read_fallback must be auto, bulk or sequential, not "
                              f"{read_fallback!r}")
        super().__init__(port, baudrate, protocol=float(protocol), servos=servos, retries=retries,
                         clock=clock)
        for sid, model in self.models.items():
            if model.vendor != "dynamixel" or float(protocol) not in model.protocols:
                raise ConfigError(
                    f"servo {sid} ({model.name}) does not speak Dynamixel protocol {protocol}",
                    key="bus.protocol",
                )
        self._init_port(serial, latency_ms)
        self.read_fallback = read_fallback
        self._ph: Any = None
        self._V2 = float(protocol) == 2.0

    # ----------------------------------------------------------------- lifecycle
    def _new_port(self) -> _Port:
        return _Port(self.port, self._latency_ms)

    def _on_open(self) -> None:
        self._ph = dxl.PacketHandler(self.protocol)

    def _io(self) -> tuple[_Port, Any]:
        port: _Port = self._require_port()
        return port, self._ph

    # ----------------------------------------------------------------- raw access
    def broadcast_ping(self) -> dict[int, int]:
        """Protocol 2.0: every servo answers one ping (0.8 s in all, vs 34 ms per empty id)."""
        with self._transaction():
            port, ph = self._io()
            try:
                found, result = ph.broadcastPing(port)
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None
        if result not in (_OK, dxl.COMM_RX_TIMEOUT):
            raise sdk_errors.comm_error("dynamixel", result, None, "broadcast ping")
        return {int(sid): int(v[0]) for sid, v in (found or {}).items()}

    def scan(self, ids: Any = range(0, 253)) -> dict[int, int]:
        ids = list(ids)
        if self.protocol == 2.0 and len(ids) > 24:
            try:
                found = self.broadcast_ping()
                return {sid: found[sid] for sid in ids if sid in found}
            except CorruptReplyError as exc:  # collisions or noise: ask one by one
                log.debug("broadcast ping failed (%s); scanning id by id", exc)
        return super().scan(ids)

    def _prepare_read_plan(self, plan: SyncPlan) -> None:
        if self.protocol == 2.0:
            plan.mode = "sync"
        elif self.read_fallback != "auto":
            plan.mode = self.read_fallback
        else:
            # Bulk Read exists on MX-series protocol 1.0 firmware only (AX-12A: "not supported").
            families = {self.models[sid].family for sid in plan.ids}
            plan.mode = "bulk" if families <= {"mx"} else "sequential"

    def _send_bulk_read(self, plan: SyncPlan, port: Any) -> int:
        # SDK quirk (dynamixel-sdk 4.1.0): GroupBulkRead.txPacket passes protocol 1.0's
        # bulkReadTx an extra argument and raises TypeError. Build the 1.0 parameter list
        # (length, id, address per servo) and call the packet handler directly.
        param = plan.handle
        if param is None:
            param = plan.handle = [b for sid in plan.ids for b in (plan.size, sid, plan.address)]
        return int(self._ph.bulkReadTx(port, param, len(param)))

    # ----------------------------------------------------------------- EEPROM
    def _unlock_eeprom(self, servo_id: int) -> bool:
        model = self.models[servo_id]
        if "lock" in model.registers and self.read(servo_id, "lock"):
            raise BusError(
                f"servo {servo_id} ({model.name}) has its EEPROM locked (Lock = 1)",
                servo_id=servo_id,
                hint="the lock clears only when the servo is power-cycled",
            )
        return False


__all__ = ["DynamixelBus"]
