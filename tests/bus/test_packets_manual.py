"""Packet bytes worked out from the vendors' manuals, written out literally (never produced by the
code under test), checked against the codecs both ways: encode gives these bytes, decode reads them.

Protocol 2.0 frames are the ROBOTIS e-manual's worked examples
(https://emanual.robotis.com/docs/en/dxl/protocol2/): ping, read, write, sync read, sync write,
broadcast ping, reboot, factory reset and their status packets. Protocol 1.0 frames are from the
protocol 1.0 e-manual (https://emanual.robotis.com/docs/en/dxl/protocol1/) or summed by hand in
the comment next to them (checksum = ~(sum of bytes after FF FF) & 0xFF). Feetech frames follow the
Feetech SCS/SMS/STS protocol manual's layout, checksums summed by hand.
"""

from __future__ import annotations

import pytest

from armctl.bus.protocol import (
    Framer,
    checksum,
    crc16,
    decode,
    encode_status,
    parse_instruction,
    stuff,
    unstuff,
)
from armctl.bus.protocol import instructions as inst
from armctl.errors import CorruptReplyError


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# --- Dynamixel protocol 2.0 (e-manual examples) --------------------------------------------------


def test_crc_examples() -> None:
    # e-manual: read of 4 bytes at 132 from ID 1 ends in CRC 1D 15; ping of ID 1 in 19 4E.
    assert crc16(h("FF FF FD 00 01 07 00 02 84 00 04 00")) == 0x151D
    assert crc16(h("FF FF FD 00 01 03 00 01")) == 0x4E19


@pytest.mark.parametrize(
    ("built", "manual"),
    [
        (lambda: inst.ping("dxl2", 1), "FF FF FD 00 01 03 00 01 19 4E"),
        (lambda: inst.ping("dxl2", 0xFE), "FF FF FD 00 FE 03 00 01 31 42"),
        (lambda: inst.read("dxl2", 1, 132, 4), "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"),
        (
            lambda: inst.write("dxl2", 1, 116, h("00 02 00 00")),
            "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89",
        ),
        (
            lambda: inst.sync_read("dxl2", 132, 4, [1, 2]),
            "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA",
        ),
        (
            lambda: inst.sync_write("dxl2", 116, 4, {1: h("96 00 00 00"), 2: h("AA 00 00 00")}),
            "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87",
        ),
    ],
)
def test_v2_instruction_bytes(built: object, manual: str) -> None:
    assert callable(built)
    assert built() == h(manual)


def test_v2_status_packets_decode() -> None:
    # ping reply of an XM430-W210: model 1030 (06 04), firmware 38 (26)
    ping = decode("dxl2", h("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"))
    assert (ping.is_status, ping.id, ping.error, ping.params) == (True, 1, 0, h("06 04 26"))
    # read reply: present position 166
    read = decode("dxl2", h("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"))
    assert int.from_bytes(read.params, "little") == 166
    # sync read, the second servo: 2079
    second = decode("dxl2", h("FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"))
    assert (second.id, int.from_bytes(second.params, "little")) == (2, 2079)
    # write acknowledged
    ack = decode("dxl2", h("FF FF FD 00 01 04 00 55 00 A1 0C"))
    assert (ack.id, ack.error, ack.params) == (1, 0, b"")


def test_v2_status_encode_matches_manual() -> None:
    assert encode_status("dxl2", 1, 0, h("A6 00 00 00")) == h(
        "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"
    )
    assert encode_status("dxl2", 1, 0) == h("FF FF FD 00 01 04 00 55 00 A1 0C")


def test_v2_reboot_and_factory_reset_parse() -> None:
    reboot = parse_instruction(decode("dxl2", h("FF FF FD 00 01 03 00 08 2F 4E"), status=False))
    assert (reboot.name, reboot.id) == ("reboot", 1)
    reset = parse_instruction(decode("dxl2", h("FF FF FD 00 01 04 00 06 01 A1 E6"), status=False))
    assert (reset.name, reset.option) == ("factory_reset", 1)


def test_v2_sync_write_parse() -> None:
    frame = h("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87")
    parsed = parse_instruction(decode("dxl2", frame, status=False))
    assert parsed.name == "sync_write"
    assert (parsed.address, parsed.size, parsed.ids) == (116, 4, (1, 2))
    assert parsed.data == {1: h("96 00 00 00"), 2: h("AA 00 00 00")}


def test_byte_stuffing() -> None:
    # e-manual: FF FF FD inside INST..params is sent as FF FF FD FD; LEN counts the stuffed bytes.
    assert stuff(h("03 74 00 FF FF FD 00")) == h("03 74 00 FF FF FD FD 00")
    assert unstuff(h("03 74 00 FF FF FD FD 00")) == h("03 74 00 FF FF FD 00")
    # write FF FF FD 00 at 116 to ID 1: stuffed by hand, LEN = 1 + 2 + 5 + 2 = 10;
    # CRC (21 E7) over the stuffed frame, from dynamixel_sdk's own updateCRC.
    manual = h("FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD 00 21 E7")
    assert inst.write("dxl2", 1, 116, h("FF FF FD 00")) == manual
    parsed = parse_instruction(decode("dxl2", manual, status=False))
    assert parsed.data[1] == h("FF FF FD 00")


def test_v2_bad_crc_is_a_typed_error() -> None:
    with pytest.raises(CorruptReplyError):
        decode("dxl2", h("FF FF FD 00 01 04 00 55 00 A1 0D"))


# --- Dynamixel protocol 1.0 -------------------------------------------------------------------


def test_v1_checksum_example() -> None:
    # e-manual 1.0: read the internal temperature (43, 1 byte) of ID 1: FF FF 01 04 02 2B 01 CC
    assert checksum(h("01 04 02 2B 01")) == 0xCC
    assert inst.read("dxl1", 1, 43, 1) == h("FF FF 01 04 02 2B 01 CC")
    # and the reply: 32 degrees, no error
    status = decode("dxl1", h("FF FF 01 03 00 20 DB"), status=True)
    assert (status.id, status.error, status.params) == (1, 0, h("20"))


def test_v1_frames() -> None:
    assert inst.ping("dxl1", 1) == h("FF FF 01 02 01 FB")  # 1 + 2 + 1 = 4 -> FB
    # e-manual 1.0: set every servo's ID to 1 by broadcast write
    assert inst.write("dxl1", 0xFE, 3, h("01")) == h("FF FF FE 04 03 03 01 F6")
    # goal position 512 (00 02) of ID 1 at 30: 01+05+03+1E+00+02 = 29 -> D6
    assert inst.write("dxl1", 1, 30, h("00 02")) == h("FF FF 01 05 03 1E 00 02 D6")
    # bulk read (MX): 2 bytes at 30 of ID 1, 2 bytes at 36 of ID 2; sum E2 -> 1D
    assert inst.bulk_read("dxl1", [(1, 30, 2), (2, 36, 2)]) == h(
        "FF FF FE 09 92 00 02 01 1E 02 02 24 1D"
    )


def test_v1_sync_write_manual_example() -> None:
    # e-manual 1.0 sync write: goal position and moving speed (4 bytes at 30) of IDs 0..3
    frame = h("FF FF FE 18 83 1E 04 00 10 00 50 01 01 20 02 60 03 02 30 00 70 01 03 20 02 80 03 12")
    parsed = parse_instruction(decode("dxl1", frame, status=False))
    assert (parsed.name, parsed.address, parsed.size, parsed.ids) == (
        "sync_write",
        30,
        4,
        (0, 1, 2, 3),
    )
    assert parsed.data[0] == h("10 00 50 01")
    assert parsed.data[3] == h("20 02 80 03")
    data = {i: parsed.data[i] for i in range(4)}
    assert inst.sync_write("dxl1", 30, 4, data) == frame


def test_v1_status_with_error_bits() -> None:
    # overheating (4) + overload (32) = 0x24: 01 + 02 + 24 = 27 -> D8
    assert encode_status("dxl1", 1, 0x24) == h("FF FF 01 02 24 D8")


# --- Feetech ----------------------------------------------------------------------------------


def test_feetech_frames() -> None:
    assert inst.ping("feetech", 1) == h("FF FF 01 02 01 FB")
    assert encode_status("feetech", 1, 0) == h("FF FF 01 02 00 FC")  # 01 + 02 = 03 -> FC
    # read present position (56 = 0x38, 2 bytes): 01+04+02+38+02 = 41 -> BE
    assert inst.read("feetech", 1, 56, 2) == h("FF FF 01 04 02 38 02 BE")
    # STS goal position 2048, little-endian 00 08 at 42 (0x2A): 01+05+03+2A+00+08 = 3B -> C4
    assert inst.write("feetech", 1, 42, h("00 08")) == h("FF FF 01 05 03 2A 00 08 C4")
    # SCS goal position 700, big-endian 02 BC: 01+05+03+2A+02+BC = F1 -> 0E
    assert inst.write("feetech", 1, 42, h("02 BC")) == h("FF FF 01 05 03 2A 02 BC 0E")
    # sync read of 2 bytes at 56 from IDs 1, 2: FE+06+82+38+02+01+02 = 1C3 -> 3C
    assert inst.sync_read("feetech", 56, 2, [1, 2]) == h("FF FF FE 06 82 38 02 01 02 3C")


def test_feetech_read_reply_decodes() -> None:
    # present position 2048 from ID 1: 01+04+00+00+08 = 0D -> F2
    status = decode("feetech", h("FF FF 01 04 00 00 08 F2"), status=True)
    assert int.from_bytes(status.params, "little") == 2048


def test_framer_finds_manual_frames_in_noise() -> None:
    framer = Framer("dxl2")
    noise = h("00 FF 13 FF FF FD")
    ping = h("FF FF FD 00 01 03 00 01 19 4E")
    read = h("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")
    stream = noise + ping + read
    frames = [f for i in range(0, len(stream), 3) for f in framer.feed(stream[i : i + 3])]
    assert frames == [ping, read]
    v1 = Framer("dxl1")
    assert v1.feed(h("FF FF FF 01 02 01 FB 42 FF FF 01 04 02 2B 01 CC")) == [
        h("FF FF 01 02 01 FB"),
        h("FF FF 01 04 02 2B 01 CC"),
    ]
