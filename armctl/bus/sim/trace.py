"""What went over the simulated wire, for tests to read: raw packets and decoded instructions."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from armctl.bus.models import ModelTable
from armctl.bus.protocol import Framer, Wire, decode, parse_instruction
from armctl.errors import CorruptReplyError


@dataclass(frozen=True)
class TraceEntry:
    direction: Literal["tx", "rx"]  # tx: host -> servo, rx: servo -> host
    data: bytes
    time: float


@dataclass(frozen=True)
class DecodedInstruction:
    """A host packet as the servos understood it. ``values`` holds, per id, the value written
    (decoded per the register's signedness when the write is one register, else the unsigned
    integer of the bytes); ``registers`` every whole register a write covers, by name."""

    instruction: str
    id: int
    ids: tuple[int, ...]
    address: int | None
    size: int | None
    values: Mapping[int, int]
    registers: Mapping[int, Mapping[str, int]]
    time: float
    raw: bytes = field(repr=False, default=b"")


def decode_trace(
    wire: Wire, trace: list[TraceEntry], models: Mapping[int, ModelTable]
) -> list[DecodedInstruction]:
    """Re-frame the host side of a trace and lay every instruction out, per the servos' models."""
    framer = Framer(wire)
    out: list[DecodedInstruction] = []
    for entry in trace:
        if entry.direction != "tx":
            continue
        for frame in framer.feed(entry.data):
            try:
                inst = parse_instruction(decode(wire, frame, status=False))
            except CorruptReplyError:
                continue
            values: dict[int, int] = {}
            registers: dict[int, dict[str, int]] = {}
            for servo_id, chunk in inst.data.items():
                model = models.get(servo_id)
                address = inst.address
                if inst.name == "bulk_write":
                    address = next(a for i, a, _ in inst.reads if i == servo_id)
                if model is None or address is None:
                    values[servo_id] = int.from_bytes(chunk, "little")
                    continue
                order: Literal["big", "little"] = "big" if model.big_endian else "little"
                regs: dict[str, int] = {}
                for reg in model.registers.values():
                    lo = reg.address - address
                    if lo >= 0 and lo + reg.size <= len(chunk):
                        regs[reg.name] = reg.decode(chunk[lo : lo + reg.size], model.big_endian)
                registers[servo_id] = regs
                single = model.register_at(address)
                if single is not None and single.size == len(chunk):
                    values[servo_id] = single.decode(chunk, model.big_endian)
                else:
                    values[servo_id] = int.from_bytes(chunk, order)
            out.append(
                DecodedInstruction(
                    instruction=inst.name,
                    id=inst.id,
                    ids=inst.ids,
                    address=inst.address,
                    size=inst.size,
                    values=values,
                    registers=registers,
                    time=entry.time,
                    raw=frame,
                )
            )
    return out
