"""A streaming framer: bytes arrive in any chunks (split packets, several at once, line noise), and
complete, checked frames come out.

It resynchronises the way servo firmware does: look for the header, trust the length byte, check the
checksum/CRC; on a bad frame drop one byte and look for the next header. Bad frames are not raised
(one chunk may hold good frames after a bad one) but collected in ``errors`` as
``CorruptReplyError`` values for whoever wants them (the sim ignores them, as a servo would).
"""

from __future__ import annotations

from armctl.bus.protocol.checksum import checksum, crc16
from armctl.bus.protocol.frames import HEADER_V1, HEADER_V2
from armctl.bus.protocol.packets import Wire
from armctl.errors import CorruptReplyError

# Longest frame we wait for: the SDKs' own buffers (Dynamixel 2.0 RXPACKET_MAX_LEN is 1024; 1.0 and
# Feetech frames cannot exceed 255 + 4). A longer length field is garbage.
MAX_FRAME_V2 = 1024
MAX_ERRORS_KEPT = 100


class Framer:
    def __init__(self, wire: Wire, *, max_frame: int = MAX_FRAME_V2) -> None:
        self.wire: Wire = wire
        self._buf = bytearray()
        self._max_frame = max_frame
        self.errors: list[CorruptReplyError] = []
        self.discarded = 0  # bytes thrown away while resynchronising

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget a partial frame (a servo's inter-byte timeout, or the host flushing)."""
        self.discarded += len(self._buf)
        self._buf.clear()

    def pop_errors(self) -> list[CorruptReplyError]:
        errors, self.errors = self.errors, []
        return errors

    def feed(self, data: bytes | bytearray | memoryview) -> list[bytes]:
        """Add bytes; return every complete frame whose checksum/CRC is right, in order. For
        protocol 2.0 the frames are returned as sent (still stuffed): decode them with
        ``frames.decode``."""
        self._buf += data
        out: list[bytes] = []
        step = self._step_v2 if self.wire == "dxl2" else self._step_v1
        while True:
            frame = step()
            if frame is None:
                break
            if frame:
                out.append(frame)
        return out

    def _error(self, message: str) -> None:
        if len(self.errors) < MAX_ERRORS_KEPT:
            self.errors.append(CorruptReplyError(message))

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self.discarded += n

    def _step_v1(self) -> bytes | None:
        """One parse step: a frame, b"" (progress, try again) or None (need more bytes)."""
        buf = self._buf
        start = buf.find(HEADER_V1)
        if start < 0:
            # keep a trailing 0xFF: it may be the first half of a header
            keep = 1 if buf[-1:] == b"\xff" else 0
            self._drop(len(buf) - keep)
            return None
        if start:
            self._drop(start)
        if len(buf) < 4:
            return None
        if buf[2] == 0xFF:  # FF FF FF ...: the header is one byte later
            self._drop(1)
            return b""
        length = buf[3]
        if length < 2:
            self._error(f"length byte {length} is impossible (id {buf[2]})")
            self._drop(1)
            return b""
        total = length + 4
        if len(buf) < total:
            return None
        frame = bytes(buf[:total])
        if checksum(frame[2:-1]) != frame[-1]:
            self._error(f"bad checksum in {frame.hex(' ')}")
            self._drop(1)
            return b""
        self._drop(total)
        self.discarded -= total
        return frame

    def _step_v2(self) -> bytes | None:
        buf = self._buf
        start = buf.find(HEADER_V2)
        if start < 0:
            # keep a tail that may be the start of a header
            keep = 0
            for k in (3, 2, 1):
                if buf[-k:] == HEADER_V2[:k]:
                    keep = k
                    break
            self._drop(len(buf) - keep)
            return None
        if start:
            self._drop(start)
        if len(buf) < 7:
            return None
        length = buf[5] | (buf[6] << 8)
        total = length + 7
        if length < 3 or total > self._max_frame:
            self._error(f"length {length} is impossible (id {buf[4]})")
            self._drop(1)
            return b""
        if len(buf) < total:
            return None
        frame = bytes(buf[:total])
        if crc16(frame[:-2]) != (frame[-2] | (frame[-1] << 8)):
            self._error(f"bad CRC in {frame.hex(' ')}")
            self._drop(1)
            return b""
        self._drop(total)
        self.discarded -= total
        return frame
