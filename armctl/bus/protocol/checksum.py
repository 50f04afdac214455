"""The two integrity checks on a servo bus: the one-byte checksum of Dynamixel 1.0 / Feetech and the
CRC-16 of Dynamixel 2.0 (polynomial 0x8005, initial value 0, not reflected, no final xor)."""

from __future__ import annotations


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/BUYPASS, the one Dynamixel 2.0 uses over every byte before the CRC."""
    table = _CRC_TABLE
    for byte in bytes(data):
        crc = ((crc << 8) ^ table[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def checksum(body: bytes | bytearray | memoryview) -> int:
    """``~(ID + LEN + INST + params) & 0xFF``: pass every byte after the two 0xFF headers."""
    return ~sum(bytes(body)) & 0xFF
