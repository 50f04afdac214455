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


@pytest.mark.parametrize("family,protocol,model", [("feetech", None, "sts3215"),
                                                   ("dynamixel", 2.0, "xl430-w250")])
def test_armctl_on_a_real_tty_waits_for_replies_in_select_and_still_times_out_on_time(
    family: str, protocol: float | None, model: str,
) -> None:
    # on a port with a file descriptor armctl waits for reply bytes in select (bounded by the
    # reply timer) instead of spinning: values are still the servos' state, and a servo that
    # does not answer still times out after the reply timer, neither sooner nor much later
    import time

    from armctl.bus.sdk.dynamixel import DynamixelBus
    from armctl.bus.sdk.feetech import FeetechBus
    from armctl.bus.sim.pty import PtyServer
    from armctl.errors import BusTimeoutError

    ids = (1, 2, 3)
    wire = SimWire(family, protocol, dict.fromkeys(ids, model))
    for sid in ids:
        wire.servos[sid].set("return_delay", 0)
        wire.servos[sid].set_raw_position(900 + 100 * sid)
    with PtyServer(wire) as server:
        servos = dict.fromkeys(ids, model)
        bus = (FeetechBus(server.path, servos=servos, retries=0) if family == "feetech"
               else DynamixelBus(server.path, servos=servos, retries=0))
        with bus:
            assert bus._fd_of(bus._port.ser) is not None  # the select path, not the poll
            for _ in range(20):
                got = bus.read_positions(list(ids))
                assert got == {sid: wire.servos[sid].get("present_position") for sid in ids}
            bus.ask_positions(list(ids))
            assert bus.take_positions(list(ids)) == got
            wire.faults.mute(2)
            t0 = time.monotonic()
            with pytest.raises(BusTimeoutError) as err:
                bus.read_positions(list(ids))
            waited = time.monotonic() - t0
            assert err.value.servo_id == 2
            assert 0.009 <= waited < 0.5, waited  # the timer's 10 ms of slack at least
