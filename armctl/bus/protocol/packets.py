"""Packet dataclasses and instruction codes shared by the three wire formats.

A *wire* names the framing and parameter layout: ``"dxl1"`` (Dynamixel protocol 1.0), ``"dxl2"``
(Dynamixel protocol 2.0) and ``"feetech"`` (Feetech STS/SMS/SCS: framed like Dynamixel 1.0, with a
sync read of its own). Register endianness is not a packet matter: it belongs to the servo model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from armctl.bus.defaults import protocol_for
from armctl.errors import ConfigError

Wire = Literal["dxl1", "dxl2", "feetech"]
WIRES: tuple[Wire, ...] = ("dxl1", "dxl2", "feetech")

BROADCAST_ID = 0xFE
STATUS = 0x55  # protocol 2.0 status packets carry this in the instruction slot

# Instruction codes per wire (name -> code). Names are the ones traces and tests use.
INSTRUCTIONS: dict[Wire, dict[str, int]] = {
    "dxl1": {
        "ping": 0x01,
        "read": 0x02,
        "write": 0x03,
        "reg_write": 0x04,
        "action": 0x05,
        "factory_reset": 0x06,
        "reboot": 0x08,
        "sync_write": 0x83,
        "bulk_read": 0x92,
    },
    "dxl2": {
        "ping": 0x01,
        "read": 0x02,
        "write": 0x03,
        "reg_write": 0x04,
        "action": 0x05,
        "factory_reset": 0x06,
        "reboot": 0x08,
        "clear": 0x10,
        "backup": 0x20,
        "sync_read": 0x82,
        "sync_write": 0x83,
        "fast_sync_read": 0x8A,
        "bulk_read": 0x92,
        "bulk_write": 0x93,
        "fast_bulk_read": 0x9A,
    },
    "feetech": {
        "ping": 0x01,
        "read": 0x02,
        "write": 0x03,
        "reg_write": 0x04,
        "action": 0x05,
        "reset": 0x06,
        "sync_read": 0x82,
        "sync_write": 0x83,
    },
}
INSTRUCTION_NAMES: dict[Wire, dict[int, str]] = {
    wire: {code: name for name, code in table.items()} for wire, table in INSTRUCTIONS.items()
}


def wire_for(family: str, protocol: float | None = None) -> Wire:
    """The wire format of a bus: ``("dynamixel", 2.0) -> "dxl2"``, ``("feetech", ...)`` ->
    ``"feetech"``."""
    fam = family.strip().lower()
    if fam == "feetech":
        return "feetech"
    if fam == "dynamixel":
        resolved = protocol_for(fam, protocol)
        if resolved == 2.0:
            return "dxl2"
        if resolved == 1.0:
            return "dxl1"
        raise ConfigError(f"Dynamixel protocol {protocol} does not exist", hint="use 1.0 or 2.0")
    raise ConfigError(f"unknown servo family {family!r}", hint="use 'dynamixel' or 'feetech'")


@dataclass(frozen=True)
class Packet:
    """One frame, checked and (protocol 2.0) unstuffed. For a status packet ``code`` is the error
    byte (protocol 1.0 / Feetech put it where the instruction goes; 2.0 puts it after 0x55)."""

    wire: Wire
    id: int
    code: int
    params: bytes
    is_status: bool = False

    @property
    def error(self) -> int:
        return self.code if self.is_status else 0


@dataclass(frozen=True)
class Instruction:
    """A host packet with its parameters laid out (what the servos are asked to do).

    ``data`` maps servo id to the bytes written (write, reg_write, sync/bulk write); ``ids`` lists
    the servos addressed, in packet order; ``reads`` lists ``(id, address, size)`` for bulk reads.
    """

    wire: Wire
    id: int
    name: str
    code: int
    params: bytes
    address: int | None = None
    size: int | None = None
    ids: tuple[int, ...] = ()
    data: Mapping[int, bytes] = field(default_factory=dict)
    reads: tuple[tuple[int, int, int], ...] = ()
    option: int | None = None  # factory_reset / clear option byte
