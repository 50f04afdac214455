"""The port is released after a fault: on a real tty (a pty served by the simulator), through the
real port code and the advisory lock, a second open succeeds; a second owner is refused."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from armctl.arm.core import Arm
from armctl.bus.sdk.lock import PortLock, read_holder
from armctl.cli.main import app
from armctl.errors import BusError, PortBusyError, PortUnavailableError

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="no ptys on Windows")

ROOT = Path(__file__).resolve().parents[2]
CFG = ROOT / "config" / "planar-2link.toml"
runner = CliRunner()


@pytest.fixture(autouse=True)
def lock_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    d = tmp_path / "locks"
    d.mkdir()
    monkeypatch.setenv("ARMCTL_LOCK_DIR", str(d))


@pytest.fixture
def pty() -> Iterator[tuple[str, Any, Any]]:
    from armctl.bus.sim import SimWire
    from armctl.bus.sim.pty import PtyServer

    wire = SimWire("dynamixel", 2.0, {1: "xl430-w250", 2: "xl430-w250"})
    for s in wire.servos.values():
        s.set("return_delay", 0)
        s.set_raw_position(2048)
    server = PtyServer(wire)
    server.start()
    try:
        yield server.path, wire, server
    finally:
        server.stop()


def assert_second_open_succeeds(path: str) -> None:
    assert read_holder(path) is None
    with Arm.from_config(CFG, port=path) as arm:  # the lock and the port, again
        assert set(arm.read_joints()) == {"shoulder", "elbow"}


def one_line(res: Any) -> str:
    assert "Traceback" not in res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error:")]
    assert len(lines) == 1, res.stderr
    return lines[0]


def test_cli_servo_not_answering_releases_the_port(pty: tuple[str, Any, Any]) -> None:
    path, wire, _ = pty
    wire.faults.mute(2)
    res = runner.invoke(app, ["--config", str(CFG), "--port", path, "home"])
    assert res.exit_code == 6
    assert "servo id 2" in one_line(res)
    wire.faults.clear()
    assert_second_open_succeeds(path)


def test_second_owner_is_refused_naming_the_holder(pty: tuple[str, Any, Any]) -> None:
    import os

    path, wire, _ = pty
    with PortLock(path):
        res = runner.invoke(app, ["--config", str(CFG), "--port", path, "jog", "elbow", "5"])
        assert res.exit_code == 6
        line = one_line(res)
        assert "in use" in line and f"pid {os.getpid()}" in line
        with pytest.raises(PortBusyError):
            Arm.from_config(CFG, port=path).open()
    assert not [t for t in wire.trace if t.direction == "tx"]  # not a byte was sent
    assert_second_open_succeeds(path)


def test_adapter_unplugged_mid_move_releases_the_lock(pty: tuple[str, Any, Any]) -> None:
    path, _, server = pty
    arm = Arm.from_config(CFG, port=path)

    def unplug(k: int, q: np.ndarray) -> None:
        if k == 3:
            server.stop()  # the tty's other end goes away, as when the adapter is pulled

    with pytest.raises(BusError) as info, arm:
        arm.on_step = unplug
        arm.jog("elbow", 0.2)
    assert isinstance(info.value, PortUnavailableError), repr(info.value)
    assert "stopped after 3" in str(info.value)
    assert not arm.bus.is_open
    assert read_holder(path) is None
    lock = PortLock(path)
    lock.acquire()  # nobody holds it any more
    lock.release()


def test_normal_exit_releases_the_port(pty: tuple[str, Any, Any]) -> None:
    path, wire, _ = pty
    res = runner.invoke(app, ["--config", str(CFG), "--port", path, "jog", "elbow", "3"])
    assert res.exit_code == 0, res.stderr
    goals = wire.goal_writes()
    assert goals and all(set(g) == {1, 2} for _, g in goals)
    assert_second_open_succeeds(path)


def test_cli_adapter_unplugged_mid_move_is_one_line(pty: tuple[str, Any, Any]) -> None:
    path, wire, server = pty
    real_write = wire.write
    count = [0]

    def write(data: bytes) -> int:  # runs in the pty server's thread
        count[0] += 1
        if count[0] == 15:  # the open, the plan's reads, a few steps: then the cable goes
            server.stop()
        return int(real_write(data))

    wire.write = write
    res = runner.invoke(app, ["--config", str(CFG), "--port", path, "jog", "elbow", "20"])
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert res.exit_code == 6
    line = one_line(res)
    assert "vanished" in line or "cannot" in line
    assert read_holder(path) is None
