"""Port checks: the device node, its permissions, other holders (armctl's lock, any process with
it open, brltty), and the USB adapter's latency timer; each with its one-line fix."""

# lazy imports: grp is POSIX-only; the other port checks run where it is missing

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from pathlib import Path

from armctl.bus.discovery import candidates_text, holders
from armctl.bus.sdk import lock as portlock
from armctl.doctor.checks import (
    BRLTTY_FIX,
    BRLTTY_VICTIMS,
    LATENCY_UDEV_RULE,
    Check,
    Host,
)

log = logging.getLogger(__name__)


def check_port_exists(device: str, host: Host) -> Check:
    if os.path.exists(device):
        real = os.path.realpath(device)
        shown = device if real == device else f"{device} -> {real}"
        return Check("port", "ok", f"{shown} exists")

    fix = (f"plug the adapter in and pass --port DEVICE (a /dev/serial/by-id/ name stays the "
           f"same after a re-plug); {candidates_text()}")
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
    """Processes (pid, name) with ``device`` open, found through ``/proc/<pid>/fd`` (the same
    look as ``armctl find-port``'s: ``armctl.bus.discovery.holders``)."""

    return holders(device, host.proc, skip_pid=host.pid)


def _is_pty(device: str) -> bool:
    return os.path.realpath(device).startswith("/dev/pts/")


def check_port_holders(device: str, host: Host) -> Check:
    if _is_pty(device):
        # the other end of a pseudo-terminal (armctl sim-bus, a test rig) holds it by design
        return Check("holders", "skip", f"{device} is a pseudo-terminal: the program serving "
                     "it (e.g. armctl sim-bus) is expected to hold it")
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
    if _is_pty(device):
        return Check("latency", "skip", f"{device} is a pseudo-terminal (no USB adapter)")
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


