"""Fault injection for the simulated wire: the failures a controller must survive on real cables."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from armctl.bus.sim.wire import SimWire


class Faults:
    def __init__(self, wire: SimWire) -> None:
        self._wire = wire
        self.muted: set[int] = set()
        self._corrupt_left: int | None = 0  # None = every reply
        self._corrupt_id: int | None = None
        self._drop_every = 0
        self._reply_count = 0
        self._disconnect_after: int | None = None
        self._vanished = False

    def mute(self, servo_id: int) -> None:
        """The servo is gone (a loose cable): it neither answers nor obeys anything."""
        self.muted.add(servo_id)

    def unmute(self, servo_id: int) -> None:
        self.muted.discard(servo_id)

    def corrupt_replies(self, count: int | None = None, id: int | None = None) -> None:
        """Flip the checksum / CRC of the next ``count`` replies (None: all) from ``id``
        (None: any servo)."""
        self._corrupt_left = count
        self._corrupt_id = id

    def drop_every(self, n: int) -> None:
        """Every ``n``-th reply (counted over all servos) is lost; 0 turns this off."""
        if n < 0:
            raise ValueError("drop_every needs n >= 0")
        self._drop_every = n
        self._reply_count = 0

    def set_hardware_error(self, servo_id: int, name: str) -> None:
        """Raise a hardware alarm on a servo (its error byte / alert bit follow vendor rules)."""
        self._wire.servo(servo_id).set_hardware_error(name)

    def disconnect_after(self, n_packets: int = 0) -> None:
        """After ``n_packets`` more host packets the port vanishes (SerialException on I/O)."""
        self._disconnect_after = n_packets

    def clear(self) -> None:
        self.muted.clear()
        self._corrupt_left = 0
        self._corrupt_id = None
        self._drop_every = 0
        self._reply_count = 0
        self._disconnect_after = None
        self._vanished = False
        for servo in self._wire.servos.values():
            servo.clear_hardware_error()

    # --- used by the wire ------------------------------------------------------------------------

    def host_packet(self) -> bool:
        """Count a host packet; True if the port vanishes before this one is delivered."""
        if self._disconnect_after is None:
            return False
        if self._disconnect_after <= 0:
            self._vanished = True
            return True
        self._disconnect_after -= 1
        return False

    @property
    def disconnected(self) -> bool:
        return self._vanished

    def filter_reply(self, servo_id: int, frame: bytes) -> bytes | None:
        """The reply as it reaches the host: maybe dropped, maybe corrupted."""
        if servo_id in self.muted:
            return None
        self._reply_count += 1
        if self._drop_every and self._reply_count % self._drop_every == 0:
            return None
        wanted = self._corrupt_id is None or self._corrupt_id == servo_id
        if wanted and (self._corrupt_left is None or self._corrupt_left > 0):
            if self._corrupt_left is not None:
                self._corrupt_left -= 1
            return frame[:-1] + bytes(((frame[-1] ^ 0xFF),))
        return frame
