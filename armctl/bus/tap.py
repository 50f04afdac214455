"""``--trace``: every packet on the wire, both ways, for real ports and the simulator alike.

The idea is pyserial's ``spy://``: a wrapper around the serial object the SDK uses, reporting the
bytes written and read. The SDKs read replies in arbitrary chunks, so the printer re-frames each
direction with the protocol's own framer and prints whole packets, with the host's instructions
named.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TextIO

from armctl.bus.protocol import Framer, Wire, decode, parse_instruction
from armctl.errors import ArmError

Tap = Callable[[str, bytes], None]


class TapSerial:
    """A pyserial-like object that passes everything to ``inner`` and reports the bytes."""

    _own = frozenset({"_inner", "_tap"})

    def __init__(self, inner: Any, tap: Tap) -> None:
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "_tap", tap)

    def write(self, data: Any) -> Any:
        self._tap("tx", bytes(data))
        return self._inner.write(data)

    def read(self, size: int = 1) -> Any:
        data = self._inner.read(size)
        if data:
            self._tap("rx", bytes(data))
        return data

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def __setattr__(self, name: str, value: Any) -> None:
        if name in self._own:
            object.__setattr__(self, name, value)
        else:
            setattr(self._inner, name, value)


class PacketPrinter:
    """A tap that prints one line per packet: direction, hex, and what it asks for."""

    def __init__(self, wire: Wire, out: TextIO) -> None:
        self.wire = wire
        self.out = out
        self._framers = {"tx": Framer(wire), "rx": Framer(wire)}

    def __call__(self, direction: str, data: bytes) -> None:
        for frame in self._framers[direction].feed(data):
            self.out.write(f"{'->' if direction == 'tx' else '<-'} {frame.hex(' ')}"
                           f"{self._describe(direction, frame)}\n")
        self.out.flush()

    def _describe(self, direction: str, frame: bytes) -> str:
        try:
            packet = decode(self.wire, frame, status=direction == "rx")
            if direction == "rx":
                return f"   status from {packet.id}"
            inst = parse_instruction(packet)
        except ArmError:
            return ""
        where = f" @{inst.address}" if inst.address is not None else ""
        ids = ",".join(str(i) for i in inst.ids) if inst.ids else str(inst.id)
        return f"   {inst.name} {ids}{where}"
