"""``armctl find-port`` on real pseudo-terminals: the listing (with who holds a device), the
unplug-and-replug flow as a real process whose "arm" really disappears, its refusals, and the
"no serial port" errors that name the candidates."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from armctl.bus import discovery
from armctl.doctor.find_port import unplug
from armctl.errors import UsageError

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")


def _env(tmp_path: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), "ARMCTL_LOCK_DIR": str(tmp_path)}


@pytest.fixture
def two_ptys(tmp_path: Path):  # type: ignore[no-untyped-def]
    """Two pseudo-terminals behind udev-like names in a temporary /dev: ttyACM0 and ttyACM1."""
    fds: list[int] = []
    links = []
    for k in range(2):
        master, slave = os.openpty()
        fds += [master, slave]
        link = tmp_path / f"ttyACM{k}"
        link.symlink_to(os.ttyname(slave))
        links.append(link)
    yield links
    for fd in fds:
        os.close(fd)


def test_list_devices_sees_each_pty_and_who_holds_it(two_ptys: list[Path], tmp_path: Path
                                                     ) -> None:
    holder = subprocess.Popen([sys.executable, "-c", "import sys,time; f=open(sys.argv[1],'rb');"
                               "print('open', flush=True); time.sleep(60)", str(two_ptys[1])],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "open"
        found = discovery.list_devices([str(tmp_path / "ttyACM*")])
        assert [d.device for d in found] == [str(p) for p in two_ptys]
        assert found[0].holders == ()  # this test's own descriptors are not "another" holder
        assert [pid for pid, _ in found[1].holders] == [holder.pid]
        assert f"(pid {holder.pid})" in found[1].describe()
    finally:
        holder.kill()
        holder.wait()


def test_chip_names_from_usb_ids() -> None:
    d = discovery.SerialDevice("/dev/ttyACM0", vid="1a86", pid="55d3", product="USB Single Serial")
    assert d.chip == "CH343 (QinHeng)"
    assert "USB 1a86:55d3" in d.describe() and "CH343" in d.describe()
    assert discovery.SerialDevice("/dev/ttyUSB0", vid="0403", pid="6014").chip.startswith(
        "FT232H")
    assert discovery.SerialDevice("/dev/ttyS0").chip is None


def test_unplug_names_the_device_that_went(two_ptys: list[Path], tmp_path: Path) -> None:
    pattern = [str(tmp_path / "ttyACM*")]
    said: list[str] = []
    found = unplug(lambda: discovery.list_devices(pattern, with_holders=False), said.append,
                   lambda: two_ptys[1].unlink(), settle_s=5.0)
    assert found.device.device == str(two_ptys[1])
    assert any("Unplug" in s for s in said)


def test_unplug_refuses_when_nothing_or_two_went(two_ptys: list[Path], tmp_path: Path) -> None:
    pattern = [str(tmp_path / "ttyACM*")]

    def devices() -> list[discovery.SerialDevice]:
        return discovery.list_devices(pattern, with_holders=False)

    with pytest.raises(UsageError, match="no serial device disappeared"):
        unplug(devices, lambda s: None, lambda: None, settle_s=0.3)

    def pull_both() -> None:
        for p in two_ptys:
            p.unlink()

    with pytest.raises(UsageError, match="2 serial devices disappeared"):
        unplug(devices, lambda s: None, pull_both, settle_s=5.0)


def test_find_port_unplug_as_a_process(two_ptys: list[Path], tmp_path: Path) -> None:
    """The whole flow as a user meets it: the prompt on stderr, the cable pulled (the node
    goes), Enter, and the answer on stdout with the next command."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "find-port", "--unplug", "--pattern",
         str(tmp_path / "ttyACM*")], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=_env(tmp_path))
    assert proc.stdin is not None and proc.stderr is not None
    try:
        while "press Enter" not in (line := proc.stderr.readline()):
            assert line, "find-port ended before asking to unplug"
        two_ptys[0].unlink()  # the arm's cable is pulled...
        proc.stdin.write("\n")  # ...and Enter pressed
        proc.stdin.flush()
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert f"the arm's port is {two_ptys[0]}" in out
    assert f"--port {two_ptys[0]}" in out


def test_find_port_unplug_gives_up_without_enter(two_ptys: list[Path], tmp_path: Path) -> None:
    t0 = time.monotonic()
    res = subprocess.run(
        [sys.executable, "-m", "armctl", "find-port", "--unplug", "--timeout", "0.5",
         "--pattern", str(tmp_path / "ttyACM*")], stdin=subprocess.PIPE, capture_output=True,
        text=True, env=_env(tmp_path), timeout=60)
    assert res.returncode == 1
    assert "armctl: error: " in res.stderr and "Traceback" not in res.stderr
    # the stdin pipe is at end of input at once (subprocess closes it): not a 0.5 s wait
    assert "end of input" in res.stderr or "no Enter within" in res.stderr
    assert time.monotonic() - t0 < 60


def test_find_port_lists_as_json(two_ptys: list[Path], tmp_path: Path) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "armctl", "--json", "find-port", "--pattern",
         str(tmp_path / "ttyACM*")], capture_output=True, text=True, env=_env(tmp_path),
        timeout=60)
    assert res.returncode == 0, res.stderr
    devices = json.loads(res.stdout)["devices"]
    assert [d["device"] for d in devices] == [str(p) for p in two_ptys]


def test_no_port_errors_name_the_candidates(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every "no serial port" error goes through one helper, which lists this machine's
    serial devices (or says there are none and where to look)."""
    fake = [discovery.SerialDevice("/dev/ttyACM0", vid="1a86", pid="55d3")]
    monkeypatch.setattr(discovery, "list_devices", lambda *a, **k: fake)
    err = discovery.no_port_error("no serial port given")
    assert "serial devices here: /dev/ttyACM0 (CH343 (QinHeng))" in str(err)
    assert "armctl find-port" in str(err) and "pass --port DEVICE" in str(err)
    monkeypatch.setattr(discovery, "list_devices", lambda *a, **k: [])
    assert "no serial devices found" in str(discovery.no_port_error("x", option="--leader-port"))

    from armctl.arm.connect import make_bus
    from armctl.config import loader as config

    cfg = config.load(ROOT / "config" / "so101.toml")
    with pytest.raises(Exception, match="no serial devices found") as info:
        make_bus(cfg)
    assert info.value.exit_code == 6  # type: ignore[attr-defined]


def test_doctor_without_port_lists_candidates(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "armctl", "--config",
                          str(ROOT / "config" / "so101.toml"), "doctor"], capture_output=True,
                         text=True, env=_env(tmp_path), timeout=60)
    assert res.returncode == 2
    assert "no serial port configured" in res.stdout
    assert "armctl find-port" in res.stdout


def test_by_id_names_and_usb_facts_are_attached(two_ptys: list[Path], tmp_path: Path) -> None:
    """A by-id symlink (as udev makes them) and pyserial's USB facts land on the device they
    point at, matched through the real path."""
    by_id = tmp_path / "by-id"
    by_id.mkdir()
    link = by_id / "usb-1a86_USB_Single_Serial_5A68009871-if00"
    link.symlink_to(two_ptys[0])

    class Info:  # the fields of pyserial's ListPortInfo that find-port reads
        device = os.path.realpath(two_ptys[0])
        vid, pid = 0x1A86, 0x55D3
        manufacturer, product, serial_number = "QinHeng", "USB Single Serial", "5A68009871"

    found = discovery.list_devices([str(tmp_path / "ttyACM*")], by_id_dir=str(by_id),
                                   usb_facts=lambda: {Info.device: Info}, with_holders=False)
    first, second = found
    assert first.by_id == (str(link),) and second.by_id == ()
    assert (first.vid, first.pid, first.chip) == ("1a86", "55d3", "CH343 (QinHeng)")
    assert first.serial_number == "5A68009871" and second.vid is None
    assert f"by-id {link}" in first.describe()
