"""Pure packet codecs for Dynamixel 1.0, Dynamixel 2.0 and Feetech: bytes in, dataclasses out.

Shared by the simulated servos (which parse host packets and build status packets), tests, and
anything that pretty-prints a trace. No I/O, no SDK imports.
"""

from armctl.bus.protocol.checksum import checksum, crc16
from armctl.bus.protocol.framer import Framer
from armctl.bus.protocol.frames import (
    decode,
    decode_v1,
    decode_v2,
    encode_instruction,
    encode_status,
    encode_v1,
    encode_v2,
    stuff,
    unstuff,
)
from armctl.bus.protocol.instructions import parse_instruction
from armctl.bus.protocol.packets import (
    BROADCAST_ID,
    INSTRUCTION_NAMES,
    INSTRUCTIONS,
    STATUS,
    WIRES,
    Instruction,
    Packet,
    Wire,
    wire_for,
)

__all__ = [
    "BROADCAST_ID",
    "INSTRUCTIONS",
    "INSTRUCTION_NAMES",
    "STATUS",
    "WIRES",
    "Framer",
    "Instruction",
    "Packet",
    "Wire",
    "checksum",
    "crc16",
    "decode",
    "decode_v1",
    "decode_v2",
    "encode_instruction",
    "encode_status",
    "encode_v1",
    "encode_v2",
    "parse_instruction",
    "stuff",
    "unstuff",
    "wire_for",
]
