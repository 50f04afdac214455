"""``armctl doctor``: the things that usually go wrong with a servo arm, checked one by one.

Each check is data (a ``Check``: name, status, message, a one-line fix) so the CLI can print it or
emit it as JSON, and tests can assert on it. The checks follow the order a user meets the problems
in: the device node, its permissions, other programs holding it (armctl's own advisory lock, any
process with the device open, brltty), the USB adapter's latency timer, then the servos themselves
(answering at the configured baud rate with the configured model, supply voltage, temperature and
hardware error flags).

Doctor only reads: it pings and reads registers, never writes a goal, torque or EEPROM value, so it
is safe to run on an arm in any state.

Where the host is looked at (``/sys``, ``/proc``, the permission check) is injectable through
``Host`` so tests can build a fake tree in a temporary directory; on the simulated bus the port
checks are skipped (with a note saying so) and the servo checks run against the emulated servos.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from armctl.errors import (
    ArmError,
    BusError,
    BusTimeoutError,
    ConfigError,
    CorruptReplyError,
    PortBusyError,
    UnknownModelError,
)

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.bus.models import ModelTable
    from armctl.config import ArmConfig, JointConfig

log = logging.getLogger(__name__)

Status = Literal["ok", "warn", "fail", "skip"]

#: USB-serial chips known to be grabbed by brltty (it claims them as braille displays)
BRLTTY_VICTIMS = {"1a86": "CH340/CH341 (QinHeng)", "10c4": "CP210x (Silicon Labs)"}
FTDI_VENDOR = "0403"
BRLTTY_FIX = (
    "sudo systemctl stop brltty-udev.service brltty.service && "
    "sudo systemctl mask brltty-udev.service brltty.service (or: sudo apt remove brltty), "
    "then re-plug the adapter"
)
LATENCY_UDEV_RULE = (
    'ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", ATTR{latency_timer}="1"'
)
#: how close (deg C) to the model's limit a temperature is worth a warning
TEMPERATURE_MARGIN = 10.0

# what to do about each hardware error flag, in one line
_FLAG_FIX = {
    "input_voltage": "use a supply within the servo's rated voltage",
    "overheating": "let the servo cool down and reduce its load",
    "overload": "remove the obstruction or the load",
    "electrical_shock": "check the wiring and the power supply",
    "encoder": "the position sensor failed; if power-cycling does not clear it, replace the servo",
    "angle_sensor": "the position sensor failed; if power-cycling does not clear it, replace the "
    "servo",
    "overcurrent": "remove the obstruction or the load",
}


@dataclass(frozen=True)
class Check:
    """One finding. ``fix`` is one line a user can act on (empty when nothing needs doing)."""

    name: str
    status: Status
    message: str
    fix: str = ""

    @property
    def passed(self) -> bool:
        return self.status in ("ok", "skip")

    def as_dict(self) -> dict[str, str]:
        return {"name": self.name, "status": self.status, "message": self.message,
                "fix": self.fix}


@dataclass
class Report:
    checks: list[Check]
    arm: str
    port: str | None
    simulated: bool

    @property
    def ok(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def exit_code(self) -> int:
        """0 when every check passes, 1 when the worst is a warning, 2 on any failure."""
        if any(c.status == "fail" for c in self.checks):
            return 2
        if any(c.status == "warn" for c in self.checks):
            return 1
        return 0

    def as_dict(self) -> dict[str, Any]:
        return {"arm": self.arm, "port": self.port, "simulated": self.simulated,
                "ok": self.ok, "checks": [c.as_dict() for c in self.checks]}


def _default_user() -> str:
    try:
        import pwd

        return pwd.getpwuid(os.getuid()).pw_name
    except (KeyError, ImportError):
        return os.environ.get("USER", "")


@dataclass
class Host:
    """Where doctor looks. Defaults are this machine; tests point the roots at a fake tree."""

    sysfs: Path = Path("/sys")
    proc: Path = Path("/proc")
    access: Callable[[str, int], bool] = os.access
    user: str = field(default_factory=_default_user)
    groups: Sequence[int] = field(default_factory=os.getgroups)
    pid: int = field(default_factory=os.getpid)


# ------------------------------------------------------------------------------- port checks


def check_port_exists(device: str, host: Host) -> Check:
    if os.path.exists(device):
        real = os.path.realpath(device)
        shown = device if real == device else f"{device} -> {real}"
        return Check("port", "ok", f"{shown} exists")
    fix = "plug the adapter in, find its name with `ls /dev/serial/by-id/`, pass --port DEVICE"
    if _brltty_pids(host):
        fix = "brltty is running and may have claimed the adapter: " + BRLTTY_FIX
    return Check("port", "fail", f"{device} does not exist", fix)


def _group_name(gid: int) -> str | None:
    try:
        import grp

        return grp.getgrgid(gid).gr_name
    except (KeyError, ImportError):
        return None


def _group_members(gid: int) -> list[str]:
    try:
        import grp

        return list(grp.getgrgid(gid).gr_mem)
    except (KeyError, ImportError):
        return []


def check_port_access(device: str, host: Host) -> Check:
    if host.access(device, os.R_OK | os.W_OK):
        return Check("permissions", "ok", f"{host.user or 'this user'} can read and write "
                     f"{device}")
    try:
        st = os.stat(device)
    except OSError as exc:
        return Check("permissions", "fail", f"cannot stat {device}: {exc.strerror}",
                     "check the device name")
    group = _group_name(st.st_gid)
    if group in (None, "root"):
        group = "dialout"  # what the serial devices belong to on Debian/Ubuntu/Fedora
    who = host.user or "this user"
    if st.st_gid in host.groups:
        return Check("permissions", "fail",
                     f"{who} is in group {group} but cannot read and write {device} "
                     f"(mode {st.st_mode & 0o777:o})",
                     f"sudo chmod g+rw {device} (or add a udev rule with MODE=\"0660\")")
    if host.user and host.user in _group_members(st.st_gid):
        return Check("permissions", "fail",
                     f"{who} was added to group {group}, but this login session predates it",
                     f"log out and back in (or run `newgrp {group}`)")
    return Check("permissions", "fail",
                 f"{who} cannot read and write {device} (owned by group {group})",
                 f"sudo usermod -aG {group} $USER, then log out and back in")


def check_port_lock(device: str) -> Check:
    from armctl.bus import portlock

    holder = portlock.read_holder(device)
    if holder is None:
        return Check("lock", "ok", "no other armctl process holds the port")
    return Check("lock", "fail", f"{device} is held by another armctl: {holder.describe()}",
                 f"stop that program first (kill {holder.pid})" if holder.pid
                 else "stop the other armctl first")


def _pids(host: Host) -> Iterator[Path]:
    try:
        entries = list(host.proc.iterdir())
    except OSError:
        return
    for entry in entries:
        if entry.name.isdigit():
            yield entry


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        return ""


def _brltty_pids(host: Host) -> list[int]:
    return [int(p.name) for p in _pids(host) if _read_text(p / "comm") == "brltty"]


def port_holders(device: str, host: Host) -> list[tuple[int, str]]:
    """Processes (pid, name) with ``device`` open, found through ``/proc/<pid>/fd``."""
    real = os.path.realpath(device)
    out: list[tuple[int, str]] = []
    for p in _pids(host):
        pid = int(p.name)
        if pid == host.pid:
            continue
        try:
            fds = list((p / "fd").iterdir())
        except OSError:
            continue  # another user's process, or gone
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target in (real, device) or os.path.realpath(fd) == real:
                out.append((pid, _read_text(p / "comm") or "?"))
                break
    return out


def check_port_holders(device: str, host: Host) -> Check:
    holders = port_holders(device, host)
    if not holders:
        return Check("holders", "ok", "no other process has the port open")
    shown = ", ".join(f"{name} (pid {pid})" for pid, name in holders[:5])
    if len(holders) > 5:
        shown += f" and {len(holders) - 5} more"
    if any(name == "brltty" for _, name in holders):
        return Check("holders", "fail", f"{device} is open in {shown}", BRLTTY_FIX)
    return Check("holders", "fail", f"{device} is open in {shown}",
                 f"stop that program first (kill {holders[0][0]})")


def _usb_vendor(tty: str, host: Host) -> str | None:
    """The USB vendor id of a tty's adapter, from sysfs (walking up from the interface)."""
    dev = host.sysfs / "class" / "tty" / tty / "device"
    try:
        here = dev.resolve(strict=True)
    except OSError:
        return None
    for _ in range(4):
        vid = _read_text(here / "idVendor")
        if vid:
            return vid.lower()
        here = here.parent
    return None


def check_brltty(device: str, host: Host) -> Check:
    pids = _brltty_pids(host)
    if not pids:
        return Check("brltty", "ok", "brltty is not running")
    tty = os.path.basename(os.path.realpath(device))
    vendor = _usb_vendor(tty, host)
    if vendor in BRLTTY_VICTIMS:
        return Check("brltty", "fail",
                     f"brltty (pid {pids[0]}) is running and grabs {BRLTTY_VICTIMS[vendor]} "
                     "adapters like this one", BRLTTY_FIX)
    return Check("brltty", "warn",
                 f"brltty (pid {pids[0]}) is running; it grabs CH340 and CP210x adapters",
                 BRLTTY_FIX)


def check_latency(device: str, host: Host, configured_ms: float | None = None) -> Check:
    """The adapter's latency timer; with ``configured_ms`` (the config's ``bus.latency_ms``, which
    sizes armctl's reply timeouts), also that the timeouts are not shorter than the adapter."""
    tty = os.path.basename(os.path.realpath(device))
    path = host.sysfs / "bus" / "usb-serial" / "devices" / tty / "latency_timer"
    if not path.exists():
        if tty.startswith("ttyACM"):
            why = "a USB CDC-ACM device (no latency timer to tune)"
        else:
            why = "not a USB-serial adapter with a latency timer"
        return Check("latency", "skip", f"{tty} is {why}")
    raw = _read_text(path)
    try:
        ms = int(raw)
    except ValueError:
        return Check("latency", "warn", f"cannot read the latency timer at {path} ({raw!r})",
                     "check the adapter's driver")
    if configured_ms is not None and configured_ms < ms:
        return Check(
            "latency", "fail",
            f"the config's bus.latency_ms is {configured_ms:g} but {tty}'s latency timer is "
            f"{ms} ms: replies can arrive after armctl stops waiting for them",
            f"echo {max(1, int(configured_ms))} | sudo tee "
            f"/sys/bus/usb-serial/devices/{tty}/latency_timer (or set bus.latency_ms = {ms})",
        )
    if ms <= 1:
        return Check("latency", "ok", f"{tty} latency timer is {ms} ms")
    cap = 1000.0 / (2 * ms)
    return Check(
        "latency", "warn",
        f"{tty} latency timer is {ms} ms (caps a request-reply loop near {cap:.0f} Hz; "
        f"servo control wants 1 ms; to make it permanent add the udev rule "
        f"{LATENCY_UDEV_RULE} to /etc/udev/rules.d/99-armctl.rules)",
        f"echo 1 | sudo tee /sys/bus/usb-serial/devices/{tty}/latency_timer",
    )


def port_checks(device: str, host: Host, configured_ms: float | None = None) -> list[Check]:
    checks = [check_port_exists(device, host)]
    if checks[0].status != "ok":
        return checks
    checks.append(check_port_access(device, host))
    checks.append(check_port_lock(device))
    checks.append(check_port_holders(device, host))
    checks.append(check_brltty(device, host))
    checks.append(check_latency(device, host, configured_ms))
    return checks


# ------------------------------------------------------------------------------ servo checks


def _joint_label(j: JointConfig) -> str:
    return f"joint {j.name!r} (id {j.servo_id})"


def find_baudrate(bus: Bus, servo_id: int, model: ModelTable, configured: int) -> int | None:
    """The baud rate (other than ``configured``) at which ``servo_id`` answers, if any.

    Leaves the bus at ``configured``.
    """
    rates = [b for b in (bus.BAUDRATES or ()) if b != configured]
    supported = set(model.baud_rates.values())
    if supported:
        rates = [b for b in rates if b in supported]
    found: int | None = None
    try:
        for rate in rates:
            try:
                bus.set_baudrate(rate)
            except ConfigError:
                continue
            if bus.scan([servo_id]):
                found = rate
                break
    finally:
        bus.set_baudrate(configured)
    return found


def check_servo(bus: Bus, cfg: ArmConfig, j: JointConfig) -> list[Check]:
    """Answers with the right model; then voltage, temperature and error flags."""
    from armctl.bus.models import model_by_name, model_by_number

    name = f"servo {j.name}"
    label = _joint_label(j)
    expected = model_by_name(j.model)
    baud = cfg.bus.baudrate
    try:
        number = bus.ping(j.servo_id)
    except BusTimeoutError:
        try:
            elsewhere = find_baudrate(bus, j.servo_id, expected, baud)
        except BusError as exc:
            return [Check(name, "fail", f"{label} does not answer at {baud} bps; scanning other "
                          f"baud rates failed: {exc.message}", "check the cable and the port")]
        if elsewhere is not None:
            return [Check(name, "fail", f"{label} does not answer at {baud} bps but answers at "
                          f"{elsewhere} bps",
                          f"set bus.baudrate = {elsewhere} in the config, or set the servo's "
                          f"baud rate to {baud} with the vendor's tool")]
        return [Check(name, "fail", f"{label} does not answer at {baud} bps or at any other baud "
                      f"rate {expected.name} supports",
                      "check its power, cable and id (armctl scan --all-baudrates)")]
    except CorruptReplyError as exc:
        return [Check(name, "fail", f"{label}: replies are corrupt: {exc.message}",
                      "check the cable, the adapter and its ground; lower the baud rate")]
    except BusError as exc:
        return [Check(name, "fail", f"{label}: {exc.message}", exc.hint or "check the bus")]
    if number != expected.model_number:
        try:
            actual = model_by_number(number, cfg.bus.family).name
        except UnknownModelError:
            actual = "an unknown model"
        return [Check(name, "fail", f"{label} is model number {number} ({actual}), the config "
                      f"says {expected.name} ({expected.model_number})",
                      "fix the joint's model in the config, or give this servo another id")]
    checks = [Check(name, "ok", f"{label} answers at {baud} bps: {expected.name}")]
    try:
        status = bus.read_status(j.servo_id)
    except BusError as exc:
        checks.append(Check(f"{name} status", "fail", f"{label}: cannot read its status: "
                            f"{exc.message}", exc.hint or "check the cable"))
        return checks
    checks.append(_voltage_check(name, label, expected, status.voltage))
    checks.append(_temperature_check(name, label, expected, status.temperature))
    checks.append(_flags_check(name, label, expected, status.error_flags))
    return checks


def _voltage_check(name: str, label: str, model: ModelTable, volts: float | None) -> Check:
    lo, hi = model.voltage_min, model.voltage_max
    if volts is None:
        return Check(f"{name} voltage", "skip", f"{model.name} does not report its voltage")
    if lo is None or hi is None:
        return Check(f"{name} voltage", "skip", f"{label}: {volts:.1f} V (no rated range in the "
                     f"{model.name} table)")
    if lo <= volts <= hi:
        return Check(f"{name} voltage", "ok", f"{label}: {volts:.1f} V (rated {lo:g}..{hi:g} V)")
    side = "below" if volts < lo else "above"
    return Check(f"{name} voltage", "fail",
                 f"{label}: input voltage {volts:.1f} V is {side} the {model.name}'s rated "
                 f"{lo:g}..{hi:g} V",
                 f"use a {lo:g}..{hi:g} V supply for this servo")


def _temperature_check(name: str, label: str, model: ModelTable, temp: float | None) -> Check:
    limit = model.temperature_max
    if temp is None:
        return Check(f"{name} temperature", "skip",
                     f"{model.name} does not report its temperature")
    if limit is None:
        return Check(f"{name} temperature", "skip", f"{label}: {temp:.0f} C (no limit in the "
                     f"{model.name} table)")
    if temp > limit:
        return Check(f"{name} temperature", "fail",
                     f"{label}: {temp:.0f} C is above the {model.name}'s limit of {limit:g} C",
                     "switch torque off and let it cool; reduce the load or the duty cycle")
    if temp > limit - TEMPERATURE_MARGIN:
        return Check(f"{name} temperature", "warn",
                     f"{label}: {temp:.0f} C is close to the {model.name}'s limit of {limit:g} C",
                     "let it cool; reduce the load or the duty cycle")
    return Check(f"{name} temperature", "ok", f"{label}: {temp:.0f} C (limit {limit:g} C)")


def _flags_check(name: str, label: str, model: ModelTable, flags: Sequence[str]) -> Check:
    if not flags:
        return Check(f"{name} errors", "ok", f"{label}: no hardware error flags")
    fixes = [_FLAG_FIX[f] for f in flags if f in _FLAG_FIX]
    fix = "; ".join(dict.fromkeys(fixes)) or "remove the cause"
    return Check(f"{name} errors", "fail",
                 f"{label} reports hardware error: {', '.join(flags)}",
                 f"{fix}, then power-cycle the servo (the flag stays set until then)")


def servo_checks(bus: Bus, cfg: ArmConfig) -> list[Check]:
    out: list[Check] = []
    for j in cfg.joints:
        out.extend(check_servo(bus, cfg, j))
    return out


# ------------------------------------------------------------------------------ everything


def run(
    cfg: ArmConfig,
    *,
    port: str | None = None,
    simulate: bool = False,
    host: Host | None = None,
    bus: Bus | None = None,
) -> Report:
    """Every check for the arm ``cfg`` describes. ``bus`` (unopened) replaces the one the config
    would build, e.g. a simulated bus a test has injected faults into; doctor opens and closes it.
    """
    from armctl.connect import is_simulated, make_bus

    host = host or Host()
    if bus is None:
        simulated = is_simulated(cfg, simulate)
    else:
        simulated = getattr(bus, "sim", None) is not None
    device = port or cfg.bus.port
    checks: list[Check] = []
    if simulated:
        why = "--dry-run" if simulate else "backend = sim"
        checks.append(Check("port", "skip", f"simulated bus ({why}): no serial port to check; "
                            "the servo checks run against the emulated servos"))
    elif not device:
        checks.append(Check("port", "fail", f"no serial port configured for arm {cfg.name!r}",
                            "pass --port DEVICE (e.g. /dev/ttyUSB0) or set bus.port in the "
                            "config"))
        return Report(checks, cfg.name, None, simulated)
    else:
        checks.extend(port_checks(device, host, getattr(cfg.bus, "latency_ms", None)))
        if not all(c.passed or c.name in ("latency", "brltty") for c in checks):
            # a slow latency timer or a brltty next to another adapter still lets servos answer
            checks.append(Check("servos", "skip", "servos not checked: fix the port first"))
            return Report(checks, cfg.name, device, simulated)
    try:
        the_bus = bus if bus is not None else make_bus(cfg, port=port, simulate=simulate)
    except ArmError as exc:
        checks.append(Check("bus", "fail", f"cannot set up the bus: {exc.message}",
                            exc.hint or "check the config's [bus] table"))
        return Report(checks, cfg.name, device, simulated)
    try:
        the_bus.open()
    except PortBusyError as exc:
        checks.append(Check("bus", "fail", exc.message, exc.hint))
        return Report(checks, cfg.name, device, simulated)
    except BusError as exc:
        checks.append(Check("bus", "fail", f"cannot open the bus: {exc.message}",
                            exc.hint or "check the port"))
        return Report(checks, cfg.name, device, simulated)
    try:
        checks.extend(servo_checks(the_bus, cfg))
    except BusError as exc:  # the port vanished part-way
        checks.append(Check("bus", "fail", exc.message, exc.hint or "check the cable"))
    finally:
        the_bus.close()
    return Report(checks, cfg.name, None if simulated else device, simulated)


__all__ = [
    "Check",
    "Host",
    "Report",
    "check_brltty",
    "check_latency",
    "check_port_access",
    "check_port_exists",
    "check_port_holders",
    "check_port_lock",
    "check_servo",
    "find_baudrate",
    "port_checks",
    "port_holders",
    "run",
    "servo_checks",
]
