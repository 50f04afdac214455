"""Fault injection for the simulated wire: the failures a controller must survive on real cables."""

from __future__ import annotations

import random
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal, Protocol


class _Alarmable(Protocol):
    def set_hardware_error(self, name: str) -> None: ...
    def clear_hardware_error(self) -> None: ...


class FaultyWire(Protocol):
    """What faults need of the wire they are injected into (a ``SimWire``): its servos. A
    Protocol, so the wire can own its ``Faults`` without the two modules importing each other."""

    @property
    def servos(self) -> Mapping[int, _Alarmable]: ...
    def servo(self, servo_id: int) -> _Alarmable: ...


#: ways a well-framed reply (valid checksum or CRC) can still be the wrong answer
Mangle = Literal["short", "long", "wrong_id", "wrong_instruction", "error"]
MANGLES: tuple[Mangle, ...] = ("short", "long", "wrong_id", "wrong_instruction", "error")


@dataclass
class _Rule:
    """Applies to the next ``left`` replies (None: all) from ``servo_id`` (None: any)."""

    left: int | None
    servo_id: int | None

    def take(self, servo_id: int) -> bool:
        if self.servo_id is not None and self.servo_id != servo_id:
            return False
        if self.left is None:
            return True
        if self.left <= 0:
            return False
        self.left -= 1
        return True


class Faults:
    def __init__(self, wire: FaultyWire) -> None:
        self._wire = wire
        self.muted: set[int] = set()
        self._corrupt_left: int | None = 0  # None = every reply
        self._corrupt_id: int | None = None
        self._drop_every = 0
        self._reply_count = 0
        self._disconnect_after: int | None = None
        self._vanished = False
        self._mangles: list[tuple[Mangle, _Rule]] = []
        self._late: tuple[_Rule, float, tuple[float, float], random.Random] | None = None

    def mangle_replies(self, kind: Mangle, count: int | None = 1, id: int | None = None) -> None:
        """The next ``count`` replies (None: all) from ``id`` (None: any) arrive well framed, with
        a valid checksum/CRC, but wrong: ``short`` (one data byte missing), ``long`` (one extra),
        ``wrong_id`` (from id + 1), ``wrong_instruction`` (protocol 2.0: not a status packet;
        1.0 and Feetech, which have no such field: an echo of a host instruction code), or
        ``error`` (the error field set: input voltage / result fail)."""
        if kind not in MANGLES:
            raise ValueError(f"unknown reply mangle {kind!r}; one of {MANGLES}")
        self._mangles.append((kind, _Rule(count, id)))

    def late_replies(
        self,
        probability: float = 1.0,
        delay_s: tuple[float, float] = (0.002, 0.030),
        *,
        count: int | None = None,
        id: int | None = None,
        seed: int = 0,
    ) -> None:
        """Each reply (from ``id``, None: any), with ``probability``, arrives ``delay_s`` late
        (uniform in the range, wall-clock time, like the host's own timeouts). It becomes
        readable that much later, or when the host writes its next packet if that comes first,
        that is, right after the host cleared its input for the next request: the case that
        makes a controller take an old answer for a new one."""
        if not 0.0 <= probability <= 1.0:
            raise ValueError("probability must be within 0..1")
        self._late = (_Rule(count, id), probability, delay_s, random.Random(seed))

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
        self._mangles.clear()
        self._late = None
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

    def shape_reply(
        self, servo_id: int, error: int, params: bytes
    ) -> tuple[int, int, bytes, Mangle | None]:
        """(id, error, params, mangle) of the reply as the faulty servo sends it."""
        for kind, rule in self._mangles:
            if not rule.take(servo_id):
                continue
            if kind == "short":
                return servo_id, error, params[:-1] if params else b"", kind
            if kind == "long":
                return servo_id, error, params + b"\x00", kind
            if kind == "wrong_id":
                return (servo_id + 1) % 253, error, params, kind
            if kind == "error":
                return servo_id, error | 0x01, params, kind
            return servo_id, error, params, kind
        return servo_id, error, params, None

    def reply_delay(self, servo_id: int) -> float:
        """Extra seconds before this reply reaches the host (0: on time)."""
        if self._late is None:
            return 0.0
        rule, probability, (lo, hi), rng = self._late
        if rng.random() >= probability or not rule.take(servo_id):
            return 0.0
        return rng.uniform(lo, hi)
