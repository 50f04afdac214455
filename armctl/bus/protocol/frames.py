"""Encoding and decoding of single frames, for the three wire formats.

Pure functions: bytes in, ``Packet`` out. Anything malformed raises ``CorruptReplyError`` (never an
IndexError): the sim meets garbage from hosts and the backends meet it from cables.
"""

from __future__ import annotations

from armctl.bus.protocol.checksum import checksum, crc16
from armctl.bus.protocol.packets import STATUS, Packet, Wire
from armctl.errors import CorruptReplyError

HEADER_V1 = b"\xff\xff"
HEADER_V2 = b"\xff\xff\xfd\x00"


def stuff(body: bytes) -> bytes:
    """Protocol 2.0 byte stuffing: every ``FF FF FD`` in INST..params gets an extra ``FD``."""
    if b"\xff\xff\xfd" not in body:
        return body
    out = bytearray()
    run = 0  # how many of FF FF FD we have just seen
    for byte in body:
        out.append(byte)
        if run == 2 and byte == 0xFD:
            out.append(0xFD)
            run = 0
        elif byte == 0xFF:
            run = 2 if run >= 1 else 1
        else:
            run = 0
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Undo ``stuff``: ``FF FF FD FD`` -> ``FF FF FD``."""
    if b"\xff\xff\xfd\xfd" not in body:
        return body
    out = bytearray()
    i = 0
    n = len(body)
    while i < n:
        out.append(body[i])
        if body[i] == 0xFD and i + 1 < n and body[i + 1] == 0xFD and out[-3:-1] == b"\xff\xff":
            i += 2
            continue
        i += 1
    return bytes(out)


def encode_v1(servo_id: int, code: int, params: bytes = b"") -> bytes:
    """``FF FF ID LEN CODE PARAMS CHK`` (Dynamixel 1.0 and Feetech; CODE = instruction or error)."""
    _check_byte("id", servo_id)
    _check_byte("instruction/error", code)
    if len(params) > 253:
        raise CorruptReplyError(f"{len(params)} parameter bytes do not fit one frame (max 253)")
    body = bytes((servo_id, len(params) + 2, code)) + bytes(params)
    return HEADER_V1 + body + bytes((checksum(body),))


def encode_v2(servo_id: int, code: int, params: bytes = b"", *, error: int | None = None) -> bytes:
    """``FF FF FD 00 ID LEN_L LEN_H INST [ERR] PARAMS CRC_L CRC_H``, stuffed; status packets
    pass ``code=0x55`` and ``error``."""
    _check_byte("id", servo_id)
    _check_byte("instruction", code)
    inner = bytes((code,)) + (bytes((error & 0xFF,)) if error is not None else b"") + bytes(params)
    inner = stuff(inner)
    length = len(inner) + 2
    if length > 0xFFFF:
        raise CorruptReplyError("packet too long for protocol 2.0")
    head = HEADER_V2 + bytes((servo_id, length & 0xFF, length >> 8))
    frame = head + inner
    crc = crc16(frame)
    return frame + bytes((crc & 0xFF, crc >> 8))


def encode_instruction(wire: Wire, servo_id: int, code: int, params: bytes = b"") -> bytes:
    if wire == "dxl2":
        return encode_v2(servo_id, code, params)
    return encode_v1(servo_id, code, params)


def encode_status(wire: Wire, servo_id: int, error: int, params: bytes = b"") -> bytes:
    if wire == "dxl2":
        return encode_v2(servo_id, STATUS, params, error=error)
    return encode_v1(servo_id, error, params)


def decode_v1(frame: bytes, wire: Wire = "dxl1", *, status: bool = False) -> Packet:
    """Check and split one complete 1.0 / Feetech frame."""
    if len(frame) < 6:
        raise CorruptReplyError(f"frame of {len(frame)} bytes is too short (minimum 6)")
    if frame[:2] != HEADER_V1:
        raise CorruptReplyError(f"bad header {frame[:2].hex(' ')} (expected ff ff)")
    length = frame[3]
    if length < 2 or len(frame) != length + 4:
        raise CorruptReplyError(f"length byte {length} does not match a {len(frame)}-byte frame")
    if checksum(frame[2:-1]) != frame[-1]:
        raise CorruptReplyError(
            f"checksum {frame[-1]:#04x} != {checksum(frame[2:-1]):#04x} in {frame.hex(' ')}"
        )
    return Packet(wire, frame[2], frame[4], bytes(frame[5:-1]), is_status=status)


def decode_v2(frame: bytes, *, status: bool | None = None) -> Packet:
    """Check, unstuff and split one complete protocol 2.0 frame. ``status=None`` decides from the
    instruction byte (0x55 is a status packet)."""
    if len(frame) < 10:
        raise CorruptReplyError(f"frame of {len(frame)} bytes is too short (minimum 10)")
    if frame[:4] != HEADER_V2:
        raise CorruptReplyError(f"bad header {frame[:4].hex(' ')} (expected ff ff fd 00)")
    length = frame[5] | (frame[6] << 8)
    if length < 3 or len(frame) != length + 7:
        raise CorruptReplyError(f"length {length} does not match a {len(frame)}-byte frame")
    crc = frame[-2] | (frame[-1] << 8)
    if crc16(frame[:-2]) != crc:
        raise CorruptReplyError(f"CRC {crc:#06x} != {crc16(frame[:-2]):#06x} in {frame.hex(' ')}")
    body = unstuff(bytes(frame[7:-2]))
    is_status = body[0] == STATUS if status is None else status
    if is_status:
        if body[0] != STATUS:
            raise CorruptReplyError(f"expected a status packet (0x55), got {body[0]:#04x}")
        if len(body) < 2:
            raise CorruptReplyError("status packet without an error byte")
        return Packet("dxl2", frame[4], body[1], body[2:], is_status=True)
    return Packet("dxl2", frame[4], body[0], body[1:], is_status=False)


def decode(wire: Wire, frame: bytes, *, status: bool | None = None) -> Packet:
    """Decode one complete frame of ``wire``. For 1.0/Feetech the frame cannot say whether it is
    a status or an instruction: ``status`` says (default False)."""
    if wire == "dxl2":
        return decode_v2(frame, status=status)
    return decode_v1(frame, wire, status=bool(status))


def _check_byte(what: str, value: int) -> None:
    if not 0 <= value <= 0xFF:
        raise CorruptReplyError(f"{what} {value} does not fit a byte")
