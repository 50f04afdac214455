"""The sim served on a pseudo-terminal, opened the way real programs open a port."""

from __future__ import annotations

import sys

import pytest

from armctl.bus.protocol import decode
from armctl.bus.protocol import instructions as inst
from armctl.bus.sim import SimWire

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="no ptys on Windows")


def test_ping_through_pyserial() -> None:
    import serial

    from armctl.bus.sim.pty import PtyServer

    wire = SimWire("dynamixel", 2.0, {1: "xl430-w250"})
    wire.servos[1].set("return_delay", 0)
    with PtyServer(wire) as server, serial.Serial(server.path, 1_000_000, timeout=2) as port:
        port.write(bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E"))  # e-manual ping of ID 1
        reply = port.read(14)
        packet = decode("dxl2", reply, status=True)
        assert (packet.id, packet.error) == (1, 0)
        assert int.from_bytes(packet.params[:2], "little") == 1060


def test_wrong_speed_is_silence_then_right_speed_answers() -> None:
    import serial

    from armctl.bus.sim.pty import PtyServer

    wire = SimWire("feetech", None, {1: "sts3215"})
    with PtyServer(wire) as server, serial.Serial(server.path, 115200, timeout=0.2) as port:
        port.write(inst.ping("feetech", 1))
        assert port.read(6) == b""
        port.baudrate = 1_000_000
        port.timeout = 2
        port.write(inst.ping("feetech", 1))
        assert port.read(6) == bytes.fromhex("FF FF 01 02 00 FC")


def test_vendor_sdk_opens_the_pty_path() -> None:
    import dynamixel_sdk as dxl

    from armctl.bus.sim.pty import PtyServer

    wire = SimWire("dynamixel", 2.0, {3: "xm430-w350"})
    wire.servos[3].set("return_delay", 0)
    with PtyServer(wire) as server:
        port = dxl.PortHandler(server.path)
        assert port.openPort()
        assert port.setBaudRate(1_000_000)
        try:
            model, result, error = dxl.PacketHandler(2.0).ping(port, 3)
        finally:
            port.closePort()
    assert (model, result, error) == (1020, dxl.COMM_SUCCESS, 0)
