"""One bus, one owner: the advisory device lock, within one process and across processes."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from armctl.bus.sdk.dynamixel import DynamixelBus
from armctl.bus.sdk.feetech import FeetechBus
from armctl.bus.sdk.lock import ENV_DIR, PortLock, lock_path, read_holder
from armctl.errors import PortBusyError, PortUnavailableError


@pytest.fixture(autouse=True)
def lock_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "locks"
    monkeypatch.setenv(ENV_DIR, str(d))
    return d


@pytest.fixture
def pty_device() -> Iterator[str]:
    """A real serial device (a pseudo-terminal's slave end) that pyserial can open."""
    master, slave = os.openpty()
    try:
        yield os.ttyname(slave)
    finally:
        os.close(master)
        os.close(slave)


def test_second_lock_in_the_same_process_is_refused(tmp_path: Path) -> None:
    dev = str(tmp_path / "ttyFAKE")
    with PortLock(dev):
        with pytest.raises(PortBusyError) as info:
            PortLock(dev).acquire()
        assert f"pid {os.getpid()} (this process)" in str(info.value)
        holder = read_holder(dev)
        assert holder is not None and holder.pid == os.getpid()
    assert read_holder(dev) is None
    with PortLock(dev) as again:  # released: free to take
        assert again.held


def test_alias_shares_the_lock(tmp_path: Path) -> None:
    real = tmp_path / "ttyUSB7"
    real.write_text("")
    alias = tmp_path / "by-id-link"
    alias.symlink_to(real)
    assert lock_path(str(alias)) == lock_path(str(real))
    with PortLock(str(real)), pytest.raises(PortBusyError):
        PortLock(str(alias)).acquire()


def test_another_process_is_refused_with_its_pid_and_command(tmp_path: Path) -> None:
    dev = str(tmp_path / "ttyACM3")
    child = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from armctl.bus.sdk.lock import PortLock
            lock = PortLock({dev!r}); lock.acquire()
            print("locked", flush=True)
            sys.stdin.readline()
        """), "holder-marker"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=dict(os.environ),
    )
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "locked"
        with pytest.raises(PortBusyError) as info:
            PortLock(dev).acquire()
        msg = str(info.value)
        assert f"pid {child.pid}" in msg and "holder-marker" in msg and dev in msg
    finally:
        child.kill()  # dies without releasing: the kernel drops its flock
        child.wait()
    with PortLock(dev) as lock:  # no stale lock after a crash
        assert lock.held


def test_backend_takes_the_lock_on_a_real_device(pty_device: str) -> None:
    first = DynamixelBus(pty_device, 1_000_000)
    with first:
        assert read_holder(pty_device) is not None
        with pytest.raises(PortBusyError, match="in use by pid"):
            FeetechBus(pty_device, 1_000_000).open()
    assert read_holder(pty_device) is None
    with DynamixelBus(pty_device, 1_000_000) as second:  # released by close()
        assert second.is_open


def test_missing_device_is_port_unavailable_and_leaves_no_lock(tmp_path: Path) -> None:
    dev = str(tmp_path / "ttyNOPE")
    with pytest.raises(PortUnavailableError, match="no such port"):
        DynamixelBus(dev).open()
    assert read_holder(dev) is None
    with PortLock(dev):
        pass


def test_sim_wire_takes_no_lock() -> None:
    from armctl.bus.simbus import create_sim_bus

    a = create_sim_bus("dynamixel", servos={1: "xl430-w250"}, port="/dev/ttySIM0")
    b = create_sim_bus("dynamixel", servos={1: "xl430-w250"}, port="/dev/ttySIM0")
    with a, b:
        assert a.ping(1) == b.ping(1) == 1060


def test_the_port_is_also_locked_at_the_os_level(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """pyserial's exclusive=True: a process that ignores armctl's lock files (another lock
    directory, another program) still cannot share the device."""
    import fcntl
    import os
    import pty

    from armctl.bus import create_bus

    master, slave = pty.openpty()
    path = os.ttyname(slave)
    other = os.open(path, os.O_RDWR | os.O_NOCTTY)
    try:
        fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)  # what pyserial's exclusive does
        monkeypatch.setenv(ENV_DIR, str(tmp_path))  # armctl's own lock file: free
        bus = create_bus("feetech", port=path, servos={1: "sts3215"})
        with pytest.raises(PortBusyError, match="exclusively"):
            bus.open()
        assert not bus.is_open
    finally:
        os.close(other)
        os.close(slave)
        os.close(master)
