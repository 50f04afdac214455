"""``armctl doctor``: port checks against a fake /sys and /proc tree, servo checks against the
emulated servos (and a real pty), the CLI's exit code and output. Doctor must only read."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl import doctor
from armctl.arm.connect import make_bus
from armctl.cli.main import app
from armctl.config import loader as config
from tests.support.wirecheck import writes_since

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


# ----------------------------------------------------------------------------- a fake host


def fake_host(tmp_path: Path, *, tty: str = "ttyUSB0", latency: int | None = 16,
              vendor: str = "0403", procs: dict[int, tuple[str, bool]] | None = None,
              access: bool = True, user: str = "alice", groups: tuple[int, ...] = ()
              ) -> tuple[str, doctor.Host]:
    """A device node, a sysfs tree for its USB adapter and a /proc with ``procs``
    (pid -> (command name, has the device open))."""
    dev = tmp_path / "dev" / tty
    dev.parent.mkdir(parents=True, exist_ok=True)
    dev.write_bytes(b"")
    sysfs = tmp_path / "sys"
    usb = sysfs / "devices" / "pci0000:00" / "usb1" / "1-1"
    iface = usb / "1-1:1.0" / tty
    iface.mkdir(parents=True)
    (usb / "idVendor").write_text(vendor + "\n")
    cls = sysfs / "class" / "tty" / tty
    cls.mkdir(parents=True)
    (cls / "device").symlink_to(iface)
    if latency is not None:
        lt = sysfs / "bus" / "usb-serial" / "devices" / tty
        lt.mkdir(parents=True)
        (lt / "latency_timer").write_text(f"{latency}\n")
    proc = tmp_path / "proc"
    proc.mkdir()
    (proc / "self").mkdir()  # not a pid: ignored
    for pid, (name, holds) in (procs or {}).items():
        d = proc / str(pid)
        (d / "fd").mkdir(parents=True)
        (d / "comm").write_text(name + "\n")
        (d / "fd" / "0").symlink_to("/dev/null")
        if holds:
            (d / "fd" / "7").symlink_to(dev)
    host = doctor.Host(sysfs=sysfs, proc=proc, access=lambda p, m: access, user=user,
                       groups=groups, pid=1)
    return str(dev), host


@pytest.fixture(autouse=True)
def lock_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "locks"
    d.mkdir()
    monkeypatch.setenv("ARMCTL_LOCK_DIR", str(d))
    return d


def by_name(checks: list[doctor.Check]) -> dict[str, doctor.Check]:
    return {c.name: c for c in checks}


def test_healthy_port(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, latency=1, procs={300: ("bash", False)})
    checks = by_name(doctor.port_checks(dev, host))
    assert {c.status for c in checks.values()} == {"ok"}, checks
    assert set(checks) == {"port", "permissions", "lock", "holders", "brltty", "latency"}


def test_latency_timer_16ms_says_how_to_set_1ms(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, latency=16)
    c = doctor.check_latency(dev, host)
    assert c.status == "warn" and "16 ms" in c.message
    assert c.fix == "echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer"
    assert 'ATTR{latency_timer}="1"' in c.message  # the udev rule that makes it stick


def test_cdc_acm_device_has_no_latency_timer(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, tty="ttyACM0", latency=None)
    c = doctor.check_latency(dev, host)
    assert c.status == "skip" and "ACM" in c.message


def test_missing_device(tmp_path: Path) -> None:
    _, host = fake_host(tmp_path)
    checks = doctor.port_checks(str(tmp_path / "dev" / "ttyUSB7"), host)
    assert [c.status for c in checks] == ["fail"]
    assert "does not exist" in checks[0].message and "by-id" in checks[0].fix


def test_missing_device_while_brltty_runs_blames_brltty(tmp_path: Path) -> None:
    _, host = fake_host(tmp_path, procs={812: ("brltty", False)})
    c = doctor.check_port_exists(str(tmp_path / "dev" / "ttyUSB7"), host)
    assert c.status == "fail" and "brltty" in c.fix and "systemctl" in c.fix


def test_no_permission_gives_the_usermod_fix(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, access=False)
    c = doctor.check_port_access(dev, host)
    assert c.status == "fail" and "alice" in c.message
    assert "sudo usermod -aG" in c.fix and "$USER" in c.fix and "log out" in c.fix


def test_in_the_group_but_still_no_access(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, access=False)
    host.groups = (os.stat(dev).st_gid,)
    c = doctor.check_port_access(dev, host)
    assert c.status == "fail" and "chmod" in c.fix


def test_other_process_holding_the_port(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, procs={300: ("bash", False), 4242: ("minicom", True)})
    c = doctor.check_port_holders(dev, host)
    assert c.status == "fail" and "minicom (pid 4242)" in c.message and "4242" in c.fix
    assert doctor.port_holders(dev, host) == [(4242, "minicom")]


def test_own_process_is_not_another_holder(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, procs={1: ("armctl", True)})
    assert doctor.check_port_holders(dev, host).status == "ok"


def test_brltty_holding_a_ch340(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, vendor="1a86", procs={812: ("brltty", True)})
    checks = by_name(doctor.port_checks(dev, host))
    assert checks["brltty"].status == "fail" and "CH340" in checks["brltty"].message
    assert "brltty" in checks["holders"].message
    for c in (checks["brltty"], checks["holders"]):
        assert "systemctl mask brltty-udev.service" in c.fix or "mask brltty" in c.fix


def test_brltty_running_next_to_an_ftdi_is_a_warning(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, vendor="0403", procs={812: ("brltty", False)})
    assert doctor.check_brltty(dev, host).status == "warn"


def test_armctl_lock_held_names_the_holder(tmp_path: Path) -> None:
    from armctl.bus.sdk.lock import PortLock

    dev, _ = fake_host(tmp_path)
    with PortLock(dev):
        c = doctor.check_port_lock(dev)
        assert c.status == "fail" and f"pid {os.getpid()}" in c.message
    assert doctor.check_port_lock(dev).status == "ok"


# ----------------------------------------------------------------------------- servo checks


def sim_run(which: str, poke: Any = None) -> tuple[doctor.Report, Any]:
    cfg = config.load(ROOT / "config" / f"{which}.toml")
    bus = make_bus(cfg, simulate=True)
    if poke is not None:
        poke(bus.sim)
    report = doctor.run(cfg, simulate=True, bus=bus)
    assert not bus.is_open
    assert not writes_since(bus.sim, 0), "doctor must only read"
    return report, bus.sim


@pytest.mark.parametrize("which", ["planar-2link", "planar-3link"])
def test_healthy_simulated_arm_passes(which: str) -> None:
    # healthy: set up as doctor advises, return delays at 0 (the XL430's factory 500 us warns)
    report, _ = sim_run(which, poke=_fast_replies)
    assert report.ok and report.exit_code == 0
    assert report.checks[0].status == "skip" and "simulated" in report.checks[0].message
    joints = {"planar-2link": 2, "planar-3link": 3}[which]
    assert sum(c.status == "ok" for c in report.checks) == 5 * joints


def _fast_replies(wire: Any) -> None:
    for servo in wire.servos.values():
        servo.set("return_delay", 0)


def _factory_replies(wire: Any) -> None:
    for servo in wire.servos.values():
        servo.set("return_delay", servo.model.registers["return_delay"].default)


def test_factory_return_delay_warns_with_the_fix() -> None:
    report, _ = sim_run("planar-2link", poke=_factory_replies)  # XL430 at their factory 500 us
    slow = [c for c in report.checks if c.name.endswith("return delay")]
    assert len(slow) == 2 and all(c.status == "warn" for c in slow)
    assert "500 us" in slow[0].message and "--fix-return-delay" in (slow[0].fix or "")
    assert report.exit_code == 1


@pytest.mark.parametrize("answer", [True, False])
def test_fix_return_delay_asks_then_writes_and_verifies(answer: bool) -> None:
    cfg = config.load(ROOT / "config" / "planar-2link.toml")
    bus = make_bus(cfg, simulate=True)
    _factory_replies(bus.sim)
    asked: list[str] = []

    def confirm(prompt: str) -> bool:
        asked.append(prompt)
        return answer

    report = doctor.run(cfg, simulate=True, bus=bus, fix_return_delay=confirm)
    assert len(asked) == 1 and "EEPROM" in asked[0]
    delays = [s.get("return_delay") for s in bus.sim.servos.values()]
    if answer:
        assert delays == [0, 0]
        assert report.exit_code == 0, [c for c in report.checks if not c.passed]
        assert sum(c.name.endswith("return delay fix") and c.status == "ok"
                   for c in report.checks) == 2
    else:
        assert delays == [250, 250]
        assert not writes_since(bus.sim, 0)


@pytest.mark.parametrize("which", ["planar-2link", "planar-3link"])
@pytest.mark.parametrize("flag", ["overload", "overheating", "input_voltage"])
def test_hardware_error_flag_fails_with_its_name(which: str, flag: str) -> None:
    report, _ = sim_run(which, lambda w: w.faults.set_hardware_error(2, flag))
    c = by_name(report.checks)["servo elbow errors"]
    assert c.status == "fail" and flag in c.message and "power-cycle" in c.fix
    assert report.exit_code == 2


@pytest.mark.parametrize(("which", "raw", "status", "words"), [
    ("planar-2link", 150, "fail", "above"),  # 15.0 V on a 6.5..12 V servo
    ("planar-2link", 50, "fail", "below"),
    ("planar-2link", 111, "ok", "11.1 V"),
    ("planar-3link", 150, "fail", "above"),
])
def test_voltage_outside_the_models_range(which: str, raw: int, status: str, words: str) -> None:
    report, _ = sim_run(which, lambda w: w.servos[1].set("present_voltage", raw))
    c = by_name(report.checks)["servo shoulder voltage"]
    assert c.status == status and words in c.message, c
    if status == "fail":
        assert "supply" in c.fix


@pytest.mark.parametrize(("temp", "status"), [(30, "ok"), (66, "warn"), (80, "fail")])
def test_temperature_against_the_models_limit(temp: int, status: str) -> None:
    report, _ = sim_run("planar-2link", lambda w: w.servos[2].set("present_temperature", temp))
    c = by_name(report.checks)["servo elbow temperature"]
    assert c.status == status, c


@pytest.mark.parametrize(("which", "value", "bps"), [
    ("planar-2link", 1, 57600),
    ("planar-2link", 2, 115200),
    ("planar-3link", 4, 115200),
])
def test_servo_at_another_baud_rate_is_found(which: str, value: int, bps: int) -> None:
    report, _ = sim_run(which, lambda w: w.servos[2].set("baud_rate", value))
    c = by_name(report.checks)["servo elbow"]
    assert c.status == "fail" and f"answers at {bps} bps" in c.message
    assert f"bus.baudrate = {bps}" in c.fix
    # the other servos were still checked at the configured rate afterwards
    assert by_name(report.checks)["servo shoulder"].status == "ok"


def test_servo_missing_at_every_baud_rate() -> None:
    report, _ = sim_run("planar-3link", lambda w: w.faults.mute(3))
    c = by_name(report.checks)["servo wrist"]
    assert c.status == "fail" and "any other baud rate" in c.message and "scan" in c.fix


def test_wrong_model_at_an_id() -> None:
    from armctl.bus.sdk.dynamixel import DynamixelBus
    from armctl.bus.sim import SimWire
    from armctl.clock import VirtualClock

    cfg = config.load(ROOT / "config" / "planar-2link.toml")
    wire = SimWire("dynamixel", 2.0, {1: "xl430-w250", 2: "xm430-w350"}, clock=VirtualClock())
    bus = DynamixelBus("sim", servos=cfg.servo_map(), serial=wire, latency_ms=0.0)
    bus.sim = wire
    report = doctor.run(cfg, simulate=True, bus=bus)
    c = by_name(report.checks)["servo elbow"]
    assert c.status == "fail" and "xm430-w350" in c.message and "xl430-w250" in c.message


def test_real_config_without_a_port() -> None:
    cfg = config.load(ROOT / "config" / "planar-2link.toml")
    report = doctor.run(cfg)
    assert [c.status for c in report.checks] == ["fail"]
    assert "--port" in report.checks[0].fix and report.exit_code == 2


# ----------------------------------------------------------------------------- a real pty


@pytest.fixture
def pty_arm() -> Iterator[tuple[str, Any]]:
    if sys.platform == "win32":
        pytest.skip("no ptys on Windows")
    from armctl.bus.sim import SimWire
    from armctl.bus.sim.pty import PtyServer

    wire = SimWire("dynamixel", 2.0, {1: "xl430-w250", 2: "xl430-w250"})
    for s in wire.servos.values():
        s.set("return_delay", 0)
    with PtyServer(wire) as server:
        yield server.path, wire


def test_doctor_on_a_pty_through_the_real_port_code(pty_arm: tuple[str, Any]) -> None:
    path, wire = pty_arm
    wire.servos[2].set("baud_rate", 1)  # 57600
    cfg = config.load(ROOT / "config" / "planar-2link.toml")
    report = doctor.run(cfg, port=path)
    checks = by_name(report.checks)
    assert checks["port"].status == "ok" and checks["lock"].status == "ok"
    assert checks["holders"].status == "skip"  # a pty is held by its server by design
    assert checks["servo shoulder"].status == "ok"
    assert "answers at 57600 bps" in checks["servo elbow"].message
    assert report.exit_code == 2
    from armctl.bus.sdk.lock import read_holder

    assert read_holder(path) is None  # doctor released the port


def test_doctor_reports_another_armctl_holding_the_pty(pty_arm: tuple[str, Any]) -> None:
    from armctl.bus.sdk.lock import PortLock

    path, _ = pty_arm
    cfg = config.load(ROOT / "config" / "planar-2link.toml")
    with PortLock(path):
        report = doctor.run(cfg, port=path)
    checks = by_name(report.checks)
    assert checks["lock"].status == "fail" and str(os.getpid()) in checks["lock"].message
    assert checks["servos"].status == "skip"
    assert report.exit_code == 2


# ----------------------------------------------------------------------------- the command


def test_cli_doctor_on_the_demo_arm() -> None:
    res = runner.invoke(app, ["doctor"])
    assert res.exit_code == 0, res.output
    assert "SIMULATED" in res.stdout and "all checks passed" in res.stdout


def test_cli_doctor_json_and_failure_exit_code(monkeypatch: pytest.MonkeyPatch) -> None:
    import armctl.arm.connect as connect

    real = connect.make_bus

    def make_bus(*args: Any, **kwargs: Any) -> Any:
        bus = real(*args, **kwargs)
        bus.sim.faults.set_hardware_error(1, "overload")
        return bus

    monkeypatch.setattr(connect, "make_bus", make_bus)
    res = runner.invoke(app, ["--json", "doctor"])
    assert res.exit_code == 2
    data = json.loads(res.stdout)
    assert data["ok"] is False and data["simulated"] is True
    bad = [c for c in data["checks"] if c["status"] == "fail"]
    assert len(bad) == 1 and "overload" in bad[0]["message"] and bad[0]["fix"]
    res = runner.invoke(app, ["doctor"])
    assert res.exit_code == 2
    assert "[FAIL] servo shoulder errors" in res.stdout and "fix:" in res.stdout
    assert "Traceback" not in res.output


def test_cli_doctor_missing_port_is_a_failed_check_not_a_crash() -> None:
    res = runner.invoke(app, ["--config", str(ROOT / "config" / "planar-3link.toml"), "doctor"])
    assert res.exit_code == 2
    assert "[FAIL] port" in res.stdout and "--port" in res.stdout


def test_cli_doctor_bad_config_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 3\n")
    res = runner.invoke(app, ["--config", str(bad), "doctor"])
    assert res.exit_code == 3
    assert "Traceback" not in res.output
    assert [ln for ln in res.stderr.splitlines() if "error" in ln] == [
        ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error:")]


def test_config_latency_shorter_than_the_adapters_fails(tmp_path: Path) -> None:
    dev, host = fake_host(tmp_path, latency=16)
    c = doctor.check_latency(dev, host, configured_ms=1.0)
    assert c.status == "fail" and "bus.latency_ms" in c.message
    assert "echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer" in c.fix
    assert doctor.check_latency(dev, host, configured_ms=16.0).status == "warn"
    dev1, host1 = fake_host(tmp_path / "b", latency=1)
    assert doctor.check_latency(dev1, host1, configured_ms=1.0).status == "ok"
