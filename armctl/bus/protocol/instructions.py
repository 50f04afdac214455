"""Instruction packets: build them (host side) and lay their parameters out (servo side, traces).

Parameter layouts, from the vendors' protocol manuals:

- read:        dxl2 ``ADDR_L ADDR_H LEN_L LEN_H``; dxl1/feetech ``ADDR LEN``
- write:       dxl2 ``ADDR_L ADDR_H DATA...``;     dxl1/feetech ``ADDR DATA...``
- sync_read:   dxl2 ``ADDR(2) LEN(2) ID...``;      feetech ``ADDR LEN ID...`` (dxl1 has none)
- sync_write:  dxl2 ``ADDR(2) LEN(2) (ID DATA*LEN)...``; dxl1/feetech ``ADDR LEN (ID DATA*LEN)...``
- bulk_read:   dxl2 ``(ID ADDR(2) LEN(2))...``;    dxl1 ``00 (LEN ID ADDR)...``
- bulk_write:  dxl2 ``(ID ADDR(2) LEN(2) DATA*LEN)...``
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from armctl.bus.protocol.frames import encode_instruction
from armctl.bus.protocol.packets import (
    BROADCAST_ID,
    INSTRUCTION_NAMES,
    INSTRUCTIONS,
    Instruction,
    Packet,
    Wire,
)
from armctl.errors import CorruptReplyError, UnsupportedError


def _code(wire: Wire, name: str) -> int:
    try:
        return INSTRUCTIONS[wire][name]
    except KeyError:
        raise UnsupportedError(f"{wire} has no {name} instruction") from None


def _addr(wire: Wire, address: int) -> bytes:
    if wire == "dxl2":
        if not 0 <= address <= 0xFFFF:
            raise CorruptReplyError(f"address {address} does not fit 2 bytes")
        return bytes((address & 0xFF, address >> 8))
    if not 0 <= address <= 0xFF:
        raise CorruptReplyError(f"address {address} does not fit a byte")
    return bytes((address,))


def _take_addr(wire: Wire, params: bytes, at: int) -> tuple[int, int]:
    if wire == "dxl2":
        return params[at] | (params[at + 1] << 8), at + 2
    return params[at], at + 1


def ping(wire: Wire, servo_id: int) -> bytes:
    return encode_instruction(wire, servo_id, _code(wire, "ping"))


def read(wire: Wire, servo_id: int, address: int, size: int) -> bytes:
    return encode_instruction(
        wire, servo_id, _code(wire, "read"), _addr(wire, address) + _addr(wire, size)
    )


def write(wire: Wire, servo_id: int, address: int, data: bytes, *, reg: bool = False) -> bytes:
    code = _code(wire, "reg_write" if reg else "write")
    return encode_instruction(wire, servo_id, code, _addr(wire, address) + bytes(data))


def action(wire: Wire, servo_id: int = BROADCAST_ID) -> bytes:
    return encode_instruction(wire, servo_id, _code(wire, "action"))


def sync_write(wire: Wire, address: int, size: int, data: Mapping[int, bytes]) -> bytes:
    params = bytearray(_addr(wire, address) + _addr(wire, size))
    for servo_id, chunk in data.items():
        if len(chunk) != size:
            raise CorruptReplyError(f"sync write data for id {servo_id} is not {size} bytes")
        params.append(servo_id)
        params += chunk
    return encode_instruction(wire, BROADCAST_ID, _code(wire, "sync_write"), bytes(params))


def sync_read(
    wire: Wire, address: int, size: int, ids: Iterable[int], *, fast: bool = False
) -> bytes:
    name = "fast_sync_read" if fast else "sync_read"
    params = _addr(wire, address) + _addr(wire, size) + bytes(ids)
    return encode_instruction(wire, BROADCAST_ID, _code(wire, name), params)


def bulk_read(wire: Wire, reads: Iterable[tuple[int, int, int]]) -> bytes:
    """``reads`` = ``(id, address, size)`` triples."""
    params = bytearray()
    if wire == "dxl1":
        params.append(0)
        for servo_id, address, size in reads:
            params += bytes((size, servo_id, address))
    else:
        for servo_id, address, size in reads:
            params += bytes((servo_id,)) + _addr(wire, address) + _addr(wire, size)
    return encode_instruction(wire, BROADCAST_ID, _code(wire, "bulk_read"), bytes(params))


def parse_instruction(packet: Packet) -> Instruction:
    """Lay out an instruction packet's parameters. Malformed parameters (a length that does not
    divide, a sync read on a wire without one) raise ``CorruptReplyError``."""
    wire = packet.wire
    name = INSTRUCTION_NAMES[wire].get(packet.code)
    if name is None:
        raise CorruptReplyError(f"unknown {wire} instruction {packet.code:#04x}")
    p = packet.params

    def mk(**kw: Any) -> Instruction:
        return Instruction(wire=wire, id=packet.id, name=name, code=packet.code, params=p, **kw)

    asize = 2 if wire == "dxl2" else 1
    try:
        if name in ("ping", "action", "reboot"):
            return mk(ids=(packet.id,))
        if name in ("factory_reset", "clear", "reset", "backup"):
            return mk(ids=(packet.id,), option=p[0] if p else None)
        if name == "read":
            if len(p) != 2 * asize:
                raise CorruptReplyError(f"read with {len(p)} parameter bytes")
            address, at = _take_addr(wire, p, 0)
            size, _ = _take_addr(wire, p, at)
            return mk(address=address, size=size, ids=(packet.id,))
        if name in ("write", "reg_write"):
            if len(p) < asize + 1:
                raise CorruptReplyError(f"{name} with no data")
            address, at = _take_addr(wire, p, 0)
            written = p[at:]
            return mk(
                address=address, size=len(written), ids=(packet.id,), data={packet.id: written}
            )
        if name in ("sync_read", "fast_sync_read"):
            address, at = _take_addr(wire, p, 0)
            size, at = _take_addr(wire, p, at)
            ids = tuple(p[at:])
            if not ids:
                raise CorruptReplyError(f"{name} lists no ids")
            return mk(address=address, size=size, ids=ids)
        if name == "sync_write":
            address, at = _take_addr(wire, p, 0)
            size, at = _take_addr(wire, p, at)
            rest = p[at:]
            if size == 0 or not rest or len(rest) % (size + 1):
                raise CorruptReplyError(f"sync write of {len(rest)} bytes for {size}-byte data")
            chunks = {rest[i]: rest[i + 1 : i + 1 + size] for i in range(0, len(rest), size + 1)}
            return mk(address=address, size=size, ids=tuple(chunks), data=chunks)
        if name in ("bulk_read", "fast_bulk_read"):
            reads = []
            if wire == "dxl1":
                body = p[1:]
                if not body or len(body) % 3:
                    raise CorruptReplyError(f"bulk read of {len(p)} parameter bytes")
                reads = [(body[i + 1], body[i + 2], body[i]) for i in range(0, len(body), 3)]
            else:
                if not p or len(p) % 5:
                    raise CorruptReplyError(f"bulk read of {len(p)} parameter bytes")
                reads = [
                    (p[i], p[i + 1] | (p[i + 2] << 8), p[i + 3] | (p[i + 4] << 8))
                    for i in range(0, len(p), 5)
                ]
            return mk(ids=tuple(r[0] for r in reads), reads=tuple(reads))
        if name == "bulk_write":
            chunks_by_id: dict[int, bytes] = {}
            writes = []
            at = 0
            while at < len(p):
                servo_id = p[at]
                address = p[at + 1] | (p[at + 2] << 8)
                size = p[at + 3] | (p[at + 4] << 8)
                chunk = p[at + 5 : at + 5 + size]
                if len(chunk) != size:
                    raise CorruptReplyError("bulk write runs past the packet")
                chunks_by_id[servo_id] = chunk
                writes.append((servo_id, address, size))
                at += 5 + size
            return mk(ids=tuple(chunks_by_id), data=chunks_by_id, reads=tuple(writes))
    except IndexError:
        raise CorruptReplyError(f"{name} packet too short: {p.hex(' ')}") from None
    raise CorruptReplyError(f"cannot lay out {wire} instruction {name}")  # pragma: no cover
