"""``set-baud`` and ``set-id`` on emulated servos behind a real pty (the server follows the speed
set on the tty, as a real bus does): success is reported when the servo did switch, and every
EEPROM write is verified by reading it back where the servo now is.

On Feetech the EEPROM is unlocked (Lock = 0) for the write and locked again after it; the baud
rate takes effect at once, so the lock must be written at the new speed (it used to be tried at
the old one, timed out, and the command exited 6 although the servo had switched)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.bus import create_bus
from armctl.bus.models import model_by_name
from armctl.cli.main import app
from armctl.doctor.servo_setup import set_baudrate

runner = CliRunner()


@pytest.fixture
def served(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    """A factory: emulated servos on a pty; yields (path, wire)."""
    from armctl.bus.sim import SimWire
    from armctl.bus.sim.pty import PtyServer

    monkeypatch.setenv("ARMCTL_LOCK_DIR", str(tmp_path))
    servers: list[PtyServer] = []

    def serve(family: str, model: str, protocol: float | None = None) -> tuple[str, Any]:
        kw: dict[str, Any] = {"family": family, "servos": {1: model}}
        if protocol is not None:
            kw["protocol"] = protocol
        wire = SimWire(**kw)
        server = PtyServer(wire, realtime=False)  # no wall-clock delays: robust under load
        server.start()
        servers.append(server)
        return server.path, wire

    yield serve
    for s in servers:
        s.stop()


CASES = [("feetech", "sts3215", None, 500_000), ("feetech", "sts3215", None, 115_200),
         ("dynamixel", "xl430-w250", 2.0, 57_600)]


@pytest.mark.parametrize(("family", "model", "protocol", "bps"), CASES)
def test_set_baud_reports_success_when_the_servo_switched(
        served: Any, family: str, model: str, protocol: float | None, bps: int) -> None:
    port, wire = served(family, model, protocol)
    args = ["--trace", "set-baud", "1", str(bps), "--backend", family, "--port", port, "--yes"]
    if protocol is not None:
        args += ["--protocol", str(protocol)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert f"servo 1 now talks at {bps} bps" in res.stdout
    servo = wire.servos[1]
    table = model_by_name(model)
    assert table.baud_rates[servo.get("baud_rate")] == bps
    sent = [ln.split("   ")[-1] for ln in res.stderr.splitlines() if ln.startswith("->")]
    baud_at = table.register("baud_rate").address
    i = sent.index(f"write 1 @{baud_at}")
    after = sent[i + 1:]
    if family == "feetech":
        lock_at = table.register("lock").address
        assert servo.get("lock") == 1  # the EEPROM is locked again
        assert after[0] == f"write 1 @{lock_at}"  # once, answered: at the new speed
        assert after.count(f"write 1 @{lock_at}") == 1
    assert f"read 1 @{baud_at}" in after  # read back at the new speed
    # the value is in EEPROM: after a power cycle the servo still talks at the new speed
    servo.power_cycle()
    assert table.baud_rates[servo.get("baud_rate")] == bps
    res = runner.invoke(app, ["--json", "scan", "--backend", family, "--port", port, "--ids",
                              "1", "--baudrate", str(bps)]
                        + (["--protocol", str(protocol)] if protocol else []))
    assert res.exit_code == 0 and '"id": 1' in res.stdout, res.output


def test_set_baudrate_in_process_feetech_locks_at_the_new_speed() -> None:
    bus = create_bus("sim", family="feetech", servos={1: "sts3215"})
    with bus:
        set_baudrate(bus, 1, 500_000)
        assert bus.baudrate == 500_000
        assert bus.read(1, "lock") == 1 and bus.read(1, "baud_rate") == 1
        bus.set_baudrate(1_000_000)
        assert bus.scan([1]) == {}  # it really moved


def test_set_id_is_read_back_at_the_new_id(served: Any) -> None:
    port, wire = served("feetech", "sts3215")
    res = runner.invoke(app, ["--trace", "set-id", "1", "9", "--backend", "feetech", "--port",
                              port, "--yes"])
    assert res.exit_code == 0, res.output
    sent = [ln.split("   ")[-1] for ln in res.stderr.splitlines() if ln.startswith("->")]
    id_at = model_by_name("sts3215").register("id").address
    i = sent.index(f"write 1 @{id_at}")
    assert f"read 9 @{id_at}" in sent[i + 1:]  # the id register, read back from id 9
    assert sorted(wire.servos) == [9] and wire.servos[9].get("lock") == 1


def test_a_servo_that_did_not_switch_is_reported(served: Any) -> None:
    """The write is answered but the firmware does not take the value: silence at the new
    speed. Exit 6, the bus back at the old speed, and the hint says where the servo may be."""
    port, wire = served("dynamixel", "xl430-w250", 2.0)
    real = wire.servos[1].write
    baud_at = model_by_name("xl430-w250").register("baud_rate").address

    def write(address: int, data: bytes) -> None:
        if address != baud_at:
            real(address, data)

    wire.servos[1].write = write
    res = runner.invoke(app, ["set-baud", "1", "57600", "--backend", "dynamixel", "--port", port,
                              "--yes"])
    assert res.exit_code == 6, res.output
    assert "does not answer at 57600 bps after the change" in res.stderr
    assert "it may still be at 1000000 bps" in res.stderr
    assert "now talks" not in res.stdout
    res = runner.invoke(app, ["scan", "--backend", "dynamixel", "--port", port, "--ids", "1"])
    assert res.exit_code == 0 and "xl430-w250" in res.stdout  # still there, at 1 Mbps
