"""Feetech STS/SMS (little-endian) and SCS (big-endian) servos on ``feetech-servo-sdk``.

The SDK (scservo_sdk 1.0.0) is a port of ROBOTIS's protocol 1.0 code with a few traps, each worked
around in exactly one place below, with a comment naming the quirk:

- ``PortHandler.clearPort()`` calls ``flush()`` (wait for output) instead of
  ``reset_input_buffer()``: a late reply is then read as the answer to the next request, and every
  answer after it is off by one. -> ``_Port.clearPort``.
- ``GroupSyncRead``: when one servo is missing, the servos after it keep the previous cycle's data
  and ``isAvailable`` still says yes. -> armctl does not use the group: a sync read is framed
  and checked by ``armctl.bus.sdk.hotpath`` (every reply, or ``SdkBus._receive_all`` says what is
  wrong), and a failed cycle is discarded whole.
- Endianness is a module-wide global set by ``PacketHandler(end)``, consulted by ``SCS_MAKEWORD``
  and friends: an STS bus and an SCS bus in one process would corrupt each other's values. ->
  armctl never calls ``PacketHandler()`` nor any SDK helper that reads the global (``ping``,
  ``read2ByteTxRx``, ``write2ByteTxRx``, ``GroupSyncRead.getData``): it moves raw bytes through the
  SDK and packs them itself in the servo's own byte order (``Bus.byteorder``).
- An STS3215 switches torque on by itself when Goal_Position is written. -> ``_guard_goal`` refuses
  a goal for a servo whose torque is off, so on every backend a goal write never changes torque.
- EEPROM writes are only persisted while the Lock register is 0. -> ``_unlock_eeprom`` /
  ``_lock_eeprom`` around ``Bus.write_eeprom`` (which verifies by reading back).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any, ClassVar

import scservo_sdk as scs

from armctl.bus.defaults import DEFAULT_BAUDRATE, DEFAULT_LATENCY_MS, DEFAULT_RETRIES
from armctl.bus.models import ModelTable, all_models
from armctl.bus.sdk.base import SdkBus
from armctl.bus.sdk.port import PortExtras
from armctl.bus.transport import SyncPlan
from armctl.clock import Clock
from armctl.errors import (
    ConfigError,
    UnsupportedError,
)

log = logging.getLogger(__name__)

_OK = scs.COMM_SUCCESS
_SDK_BAUDS: tuple[int, ...] = (
    4800, 9600, 14400, 19200, 38400, 57600, 115200, 128000, 250000, 500000, 1_000_000,
)


class _Port(PortExtras, scs.PortHandler):  # type: ignore[misc]
    """The SDK's port handler with its input-clearing bug fixed, on a given serial object if
    asked, and with a settable latency (``PortExtras``)."""

    def __init__(self, name: str, latency_ms: float) -> None:
        super().__init__(name)
        self.latency_ms = latency_ms

    def clearPort(self) -> None:
        # SDK quirk (feetech-servo-sdk 1.0.0): clearPort() calls ser.flush(), which waits for
        # *output*; stale input (a late reply after a timeout) then answers the next request.
        self.ser.reset_input_buffer()


def _feetech_numbers() -> dict[int, ModelTable]:
    return {m.model_number: m for m in all_models().values() if m.vendor == "feetech"}


class FeetechBus(SdkBus):
    """Feetech STS/SMS and SCS servos on ``scservo_sdk``; see the module docstring for the quirks.

    STS/SMS have Sync Read; SCS has none and is read servo by servo. Negative values are
    sign-magnitude (bit 15 for positions and speeds, bit 11 for the STS homing offset), as the
    model table's ``sign_bit`` says.
    """

    backend: ClassVar[str] = "feetech"
    SDK_NAME: ClassVar[str] = "feetech-servo-sdk"
    RX_TIMEOUT: ClassVar[int] = scs.COMM_RX_TIMEOUT  # -6
    TX_FAIL: ClassVar[int] = scs.COMM_TX_FAIL  # -2
    TX_ERROR: ClassVar[int] = scs.COMM_TX_ERROR  # -4
    SDK_BAUDS: ClassVar[tuple[int, ...]] = _SDK_BAUDS
    _MODEL_ADDRESS: ClassVar[int] = 3  # the model number, on every Feetech series
    BAUDRATES: ClassVar[tuple[int, ...]] = (
        1_000_000, 500_000, 250_000, 128_000, 115_200, 57_600, 38_400, 19_200,
    )

    def __init__(
        self,
        port: str,
        baudrate: int = DEFAULT_BAUDRATE,
        *,
        servos: Mapping[int, str] | None = None,
        retries: int = DEFAULT_RETRIES,
        serial: Any = None,
        latency_ms: float = DEFAULT_LATENCY_MS,
        protocol: float | None = None,
        clock: Clock | None = None,
    ) -> None:
        self._check_baud(baudrate)
        if protocol not in (None, 0, 1, 1.0):
            raise ConfigError(f"Feetech buses have no protocol {protocol!r}; leave it unset",
                              key="bus.protocol")
        super().__init__(port, baudrate, protocol=None, servos=servos, retries=retries,
                         clock=clock)
        for sid, model in self.models.items():
            if model.vendor != "feetech":
                raise ConfigError(f"servo {sid} ({model.name}) is not a Feetech servo")
        self._init_port(serial, latency_ms)
        # Not PacketHandler(end): that sets the SDK's module-global endianness (see docstring).
        self._ph: Any = scs.protocol_packet_handler()

    # ----------------------------------------------------------------- lifecycle
    def _new_port(self) -> _Port:
        return _Port(self.port, self._latency_ms)

    # ----------------------------------------------------------------- raw access
    def _model_number(self, servo_id: int, data: bytes) -> int:
        """STS stores the model number little-endian, SCS big-endian: a servo we know decides;
        an unknown one is whichever reading names a known Feetech model."""
        if servo_id in self.models:
            return int.from_bytes(data, self.byteorder(servo_id))
        little, big = int.from_bytes(data, "little"), int.from_bytes(data, "big")
        known = _feetech_numbers()
        if little not in known and big in known and known[big].big_endian:
            return big
        return little

    def _prepare_read_plan(self, plan: SyncPlan) -> None:
        # SCS firmware has no Sync Read instruction: read those servo by servo.
        scs_like = any(self.models[sid].big_endian or self.models[sid].family == "scs"
                       for sid in plan.ids)
        plan.mode = "sequential" if scs_like else "sync"

    # ----------------------------------------------------------------- goals and torque
    def sync_write(self, name: str, values: Mapping[int, int]) -> None:
        if name == "goal_position" and not self._torque_on.issuperset(values):
            self._guard_goal(values)
        super().sync_write(name, values)

    def write(self, servo_id: int, name: str, value: int) -> None:
        if name == "goal_position" and servo_id not in self._torque_on:
            self._guard_goal((servo_id,))
        super().write(servo_id, name, value)

    def engage(self, hold: Mapping[int, int]) -> None:
        """Torque on, holding ``hold``, in one sync write of the goals.

        Servo quirk (STS3215 firmware): a goal write switches torque on by itself and drives the
        horn to that goal, while enabling torque drives it to whatever stale goal the register
        still holds. Writing the present position as the goal is therefore the one way to
        stiffen a limp arm without moving it; it is the only goal write ``_guard_goal`` allows
        with torque off. Torque is then written explicitly too, so it is confirmed by a status
        reply and recorded.
        """
        super().sync_write("goal_position", hold)
        self.set_torque(list(hold), True)

    def _guard_goal(self, ids: Any) -> None:
        # Servo quirk (STS3215 firmware): writing Goal_Position switches torque on by itself, so a
        # limp arm would stiffen and move. Refuse instead, before anything reaches the wire; the
        # torque state of servos we have not yet switched is read once.
        limp = []
        for sid in ids:
            if sid not in self._torque_on and not self.read(sid, "torque_enable"):
                limp.append(sid)
        if limp:
            raise UnsupportedError(
                f"refusing to write goal_position to servo(s) {', '.join(map(str, limp))}: "
                "torque is off, and a Feetech servo would switch it on by itself",
                servo_id=limp[0],
                hint="turn torque on first (armctl torque on)",
            )

    # ----------------------------------------------------------------- EEPROM
    def _unlock_eeprom(self, servo_id: int) -> bool:
        if "lock" not in self.models[servo_id].registers:
            return False
        self.write(servo_id, "lock", 0)
        return True

    def _lock_eeprom(self, servo_id: int) -> None:
        self.write(servo_id, "lock", 1)


__all__ = ["FeetechBus"]
