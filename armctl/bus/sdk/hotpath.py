"""The two packets of a control loop, framed by armctl: the Sync Read of many servos' positions
and the Sync Write of their goals.

Why not the SDK here, when every other transaction goes through it: a teleop cycle is one sync
read and one sync write, and the SDKs spend most of their share of it in Python loops that do
the same work every cycle (the request's checksum or CRC, byte by byte; one ``rxPacket`` per
reply, each reading its frame in pieces and searching for the header). Both packets are the same
bytes from one cycle to the next but for the goals, so armctl builds the request once per
``SyncPlan``, reads all the replies it expects in one go and checks them in one pass
(``scripts/bench_teleop.py``: the sync read costs about 30 us less than through the SDK, the
sync write about 25 us, on 6 STS3215). The framing is ``armctl.bus.protocol.frames``, the code
the emulated servos answer with, and ``tests/bus/test_hotpath.py`` checks that every packet is
byte for byte what the SDK would send.

What is checked is not less than the SDK path checks, it is more at once: a reply is taken only
if it sits where it must, from the servo it must, with the length it must, a zero error field,
a good checksum (CRC on protocol 2.0, status instruction 0x55), and nothing after the last one.
Anything else (a missing or late servo, a short, long, corrupt or stuffed reply, an error bit) is
not judged here: the bytes already read are put back in front of the port, and the SDK path
(``SdkBus._receive_all``) reads them again, so every failure is named exactly as before.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from armctl.bus.protocol import instructions
from armctl.bus.protocol.checksum import crc16
from armctl.bus.protocol.frames import HEADER_V1, HEADER_V2, encode_v1, encode_v2
from armctl.bus.protocol.packets import BROADCAST_ID, INSTRUCTIONS, STATUS, Wire

#: the SDKs' TXPACKET_MAX_LEN (scservo_sdk and dynamixel_sdk protocol 1.0: 250; 2.0: 1024); a
#: longer sync write is left to the SDK, which refuses it
MAX_PACKET = {"dxl1": 250, "feetech": 250, "dxl2": 1024}


class ReadFrames:
    """One plan's Sync Read: its request, built once, and the check of its replies.

    ``request``: the whole packet; ``total``: the bytes of all replies; ``heads``: each reply's
    first bytes as they must be (header, id, length, status instruction on 2.0, a zero error
    field), so that one comparison checks them all."""

    __slots__ = ("heads", "ids", "orders", "request", "size", "step", "total", "v2", "wire_bytes")

    def __init__(self, wire: Wire, address: int, size: int, ids: Sequence[int],
                 orders: Sequence[str], request: bytes | None = None) -> None:
        self.v2 = v2 = wire == "dxl2"
        self.size = size
        self.ids = tuple(ids)
        self.orders = tuple(orders)
        self.request = (instructions.sync_read(wire, address, size, ids) if request is None
                        else request)
        if v2:
            length = size + 4  # instruction, error, CRC
            self.heads = tuple(HEADER_V2 + bytes((sid, length & 0xFF, length >> 8, STATUS, 0))
                               for sid in ids)
            self.step = 11 + size
        else:
            self.heads = tuple(HEADER_V1 + bytes((sid, size + 2, 0)) for sid in ids)
            self.step = 6 + size
        self.total = self.step * len(self.ids)
        self.wire_bytes = len(self.request) + self.total

    @classmethod
    def single(cls, wire: Wire, servo_id: int, address: int, size: int) -> ReadFrames:
        """A Read of one servo: the same reply check, for a Read request."""
        return cls(wire, address, size, (servo_id,), ("little",),
                   instructions.read(wire, servo_id, address, size))

    def data_of(self, buf: bytes) -> bytes | None:
        """A single read's data bytes, if ``buf`` is exactly its reply as it must be."""
        if self.parse(buf) is None:
            return None
        end = self.total - (2 if self.v2 else 1)
        return bytes(buf[end - self.size:end])

    def parse(self, buf: bytes) -> list[int] | None:
        """The values, in ``ids`` order, if ``buf`` is exactly every reply as it must be; else
        None (the caller hands the bytes to the SDK path, which says what is wrong)."""
        if len(buf) != self.total:
            return None
        size = self.size
        step = self.step
        out: list[int] = []
        off = 0
        if self.v2:
            for head, order in zip(self.heads, self.orders, strict=True):
                end = off + 9 + size
                if buf[off:off + 9] != head or crc16(buf[off:end]) != (buf[end] |
                                                                       (buf[end + 1] << 8)):
                    return None
                out.append(int.from_bytes(buf[off + 9:end], order))  # type: ignore[arg-type]
                off += step
        else:
            for head, order in zip(self.heads, self.orders, strict=True):
                end = off + 5 + size
                if buf[off:off + 5] != head or (~sum(buf[off + 2:end]) & 0xFF) != buf[end]:
                    return None
                out.append(int.from_bytes(buf[off + 5:end], order))  # type: ignore[arg-type]
                off += step
        return out


class WriteFrames:
    """One plan's Sync Write: the parameter bytes that do not change (address, size, each id),
    so a cycle only joins its goals in."""

    __slots__ = ("code", "id_bytes", "limit", "prefix", "v2")

    def __init__(self, wire: Wire, address: int, size: int, ids: Sequence[int]) -> None:
        self.v2 = v2 = wire == "dxl2"
        if v2:
            self.prefix = bytes((address & 0xFF, address >> 8, size & 0xFF, size >> 8))
        else:
            self.prefix = bytes((address, size))
        self.code = INSTRUCTIONS[wire]["sync_write"]
        self.id_bytes = tuple(bytes((sid,)) for sid in ids)
        self.limit = MAX_PACKET[wire]

    def packet(self, data: Sequence[bytes]) -> bytes | None:
        """The whole packet for one value per id (each already ``size`` bytes, in ids order),
        or None if it is longer than the SDK would send (``limit``)."""
        params = self.prefix + b"".join(map(bytes.__add__, self.id_bytes, data))
        if self.v2:
            packet = encode_v2(BROADCAST_ID, self.code, params)
            return packet if len(packet) <= self.limit else None
        if len(params) + 6 > self.limit:  # FF FF ID LEN INST ... CHK
            return None
        return encode_v1(BROADCAST_ID, self.code, params)


class Replay:
    """A serial port with bytes already read put back in front: the SDK path re-reads a reply
    the one-pass check would not take, from its first byte, and says what is wrong with it."""

    def __init__(self, ser: Any, head: bytes) -> None:
        self._ser = ser
        self._head = bytearray(head)

    def read(self, size: int = 1) -> bytes:
        head = self._head
        if not head:
            return bytes(self._ser.read(size))
        out = bytes(head[:size])
        del head[:size]
        if len(out) < size:
            out += self._ser.read(size - len(out))
        return out

    @property
    def in_waiting(self) -> int:
        return len(self._head) + int(self._ser.in_waiting)

    def reset_input_buffer(self) -> None:
        self._head.clear()
        self._ser.reset_input_buffer()

    def __getattr__(self, name: str) -> Any:  # write, flush, baudrate, ...: the real port's
        return getattr(self._ser, name)


__all__ = ["MAX_PACKET", "ReadFrames", "Replay", "WriteFrames"]
