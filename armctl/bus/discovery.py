"""Which serial devices this machine has, and what is known of each: the device node, its
``/dev/serial/by-id`` names, the USB vendor and product, the adapter chip, and which processes
hold it open.

Two users: ``armctl find-port`` (the listing, and the unplug-and-replug way of telling which one
is the arm), and every "no serial port" error, which names the candidates instead of a generic
``/dev/ttyUSB0`` that an SO-101 board (a CDC-ACM device, ``/dev/ttyACM*``) never has. The one
helper for those errors is ``no_port_error``.

The USB facts come from pyserial's ``serial.tools.list_ports`` (which reads sysfs on Linux); the
device nodes also from a glob of the usual names, so a device that ``list_ports`` does not know
(a pseudo-terminal, a symlink a udev rule made) is still listed. Holders come from
``/proc/<pid>/fd``. Every root (``/dev`` patterns, ``/dev/serial/by-id``, ``/proc``) is a
parameter, so tests point them at a temporary tree and real pseudo-terminals.
"""

# lazy imports: pyserial's port lister (+4 ms CPU) only where ports are listed (find-port,
# a missing port's hint), not for every command that opens a bus
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import glob
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from armctl.errors import PortUnavailableError

#: where serial adapters appear: Linux USB-serial and CDC-ACM, a Raspberry Pi's UART, macOS
DEFAULT_PATTERNS: tuple[str, ...] = (
    "/dev/ttyACM*", "/dev/ttyUSB*", "/dev/ttyAMA*", "/dev/ttyTHS*", "/dev/tty.usb*",
    "/dev/cu.usb*",
)
BY_ID_DIR = "/dev/serial/by-id"

#: the USB-serial chips servo adapters are built on (vendor:product, lower-case hex). The SO-101's
#: bus servo board is a CH343 (a CDC-ACM device, hence /dev/ttyACM*); ROBOTIS's U2D2 is an FTDI
#: FT232H; the Koch kits use a U2D2 or a Waveshare board; cheap boards use a CH340 or a CP2102.
CHIPS: dict[str, str] = {
    "1a86:7523": "CH340 (QinHeng)",
    "1a86:5523": "CH341 (QinHeng)",
    "1a86:55d3": "CH343 (QinHeng)",
    "1a86:55d4": "CH9102 (QinHeng)",
    "0403:6001": "FT232R (FTDI)",
    "0403:6010": "FT2232 (FTDI)",
    "0403:6014": "FT232H (FTDI; the ROBOTIS U2D2)",
    "0403:6015": "FT230X (FTDI)",
    "10c4:ea60": "CP210x (Silicon Labs)",
}
_VENDORS = {"1a86": "QinHeng", "0403": "FTDI", "10c4": "Silicon Labs", "2341": "Arduino",
            "2e8a": "Raspberry Pi"}


@dataclass(frozen=True)
class SerialDevice:
    """One serial device node and what is known of it (``None``: not known)."""

    device: str
    by_id: tuple[str, ...] = ()
    vid: str | None = None
    pid: str | None = None
    manufacturer: str | None = None
    product: str | None = None
    serial_number: str | None = None
    holders: tuple[tuple[int, str], ...] = field(default=())

    @property
    def chip(self) -> str | None:
        if self.vid is None or self.pid is None:
            return None
        return CHIPS.get(f"{self.vid}:{self.pid}") or _VENDORS.get(self.vid)

    def describe(self) -> str:
        """One line: the node, then every fact known of it."""
        parts: list[str] = []
        if self.vid and self.pid:
            parts.append(f"USB {self.vid}:{self.pid}")
        if self.chip:
            parts.append(self.chip)
        what = " ".join(p for p in (self.manufacturer, self.product) if p)
        if what:
            parts.append(what)
        if self.serial_number:
            parts.append(f"serial {self.serial_number}")
        if self.by_id:
            parts.append("by-id " + ", ".join(self.by_id))
        if self.holders:
            parts.append("open in " + ", ".join(f"{n} (pid {p})" for p, n in self.holders))
        return f"{self.device}" + (f": {'; '.join(parts)}" if parts else "")

    def as_dict(self) -> dict[str, Any]:
        return {"device": self.device, "by_id": list(self.by_id), "vid": self.vid,
                "pid": self.pid, "chip": self.chip, "manufacturer": self.manufacturer,
                "product": self.product, "serial_number": self.serial_number,
                "holders": [{"pid": p, "name": n} for p, n in self.holders]}


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        return ""


def holders(device: str, proc: Path = Path("/proc"), *, skip_pid: int | None = None
            ) -> list[tuple[int, str]]:
    """Processes (pid, command name) with ``device`` open, from ``/proc/<pid>/fd``. Another
    user's processes cannot be looked into and are not listed."""
    real = os.path.realpath(device)
    skip = os.getpid() if skip_pid is None else skip_pid
    out: list[tuple[int, str]] = []
    try:
        entries = [e for e in proc.iterdir() if e.name.isdigit()]
    except OSError:
        return out
    for entry in entries:
        pid = int(entry.name)
        if pid == skip:
            continue
        try:
            fds = list((entry / "fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target in (real, device) or os.path.realpath(fd) == real:
                out.append((pid, _read_text(entry / "comm") or "?"))
                break
    return sorted(out)


def _by_id_names(by_id_dir: str) -> dict[str, list[str]]:
    """realpath -> the by-id symlinks pointing at it."""
    out: dict[str, list[str]] = {}
    try:
        names = sorted(os.listdir(by_id_dir))
    except OSError:
        return out
    for name in names:
        link = os.path.join(by_id_dir, name)
        out.setdefault(os.path.realpath(link), []).append(link)
    return out


def _usb_facts() -> dict[str, Any]:
    """realpath -> pyserial's ``ListPortInfo`` for every port it knows (USB facts from sysfs)."""
    from serial.tools import list_ports

    out: dict[str, Any] = {}
    for info in list_ports.comports():
        out[os.path.realpath(info.device)] = info
    return out


def _hex4(value: Any) -> str | None:
    return f"{value:04x}" if isinstance(value, int) else None


def list_devices(
    patterns: Sequence[str] = DEFAULT_PATTERNS,
    *,
    by_id_dir: str = BY_ID_DIR,
    proc: Path = Path("/proc"),
    usb_facts: Callable[[], dict[str, Any]] = _usb_facts,
    with_holders: bool = True,
) -> list[SerialDevice]:
    """Every serial device matching ``patterns`` (plus every USB one ``list_ports`` knows, when
    the patterns are the default ones), sorted by name, with what is known of it."""
    facts = usb_facts()
    found: set[str] = set()
    for pattern in patterns:
        found.update(glob.glob(pattern))
    if tuple(patterns) == DEFAULT_PATTERNS:
        found.update(i.device for i in facts.values() if getattr(i, "vid", None) is not None)
    by_id = _by_id_names(by_id_dir)
    out: list[SerialDevice] = []
    for device in sorted(found):
        real = os.path.realpath(device)
        info = facts.get(real)
        out.append(SerialDevice(
            device=device,
            by_id=tuple(by_id.get(real, ())),
            vid=_hex4(getattr(info, "vid", None)),
            pid=_hex4(getattr(info, "pid", None)),
            manufacturer=getattr(info, "manufacturer", None) or None,
            product=getattr(info, "product", None) or None,
            serial_number=getattr(info, "serial_number", None) or None,
            holders=tuple(holders(device, proc)) if with_holders else (),
        ))
    return out


def candidates_text(devices: Iterable[SerialDevice] | None = None, *, limit: int = 4) -> str:
    """The serial devices here, for the tail of a one-line message: ``serial devices here:
    /dev/ttyACM0 (CH343 (QinHeng)), /dev/ttyACM1 (...)``, or that there are none."""
    devs = list(list_devices(with_holders=False) if devices is None else devices)
    if not devs:
        return ("no serial devices found (plug the adapter in by USB and power the servos; "
                "`armctl find-port` lists them)")
    shown = []
    for d in devs[:limit]:
        shown.append(f"{d.device} ({d.chip})" if d.chip else d.device)
    more = f" and {len(devs) - limit} more" if len(devs) > limit else ""
    return (f"serial devices here: {', '.join(shown)}{more} (`armctl find-port` tells which "
            "one is the arm)")


def no_port_hint(option: str = "--port", extra: str = "") -> str:
    """The "what to do" of every "no serial port" error: which option to pass, what else
    works (``extra``), and the candidates on this machine."""
    first = "pass " + option + " DEVICE" + (f", {extra}" if extra else "")
    return f"{first}; {candidates_text()}"


def no_port_error(message: str, option: str = "--port", extra: str = ""
                  ) -> PortUnavailableError:
    """The one "no serial port" error: ``message`` (whose port is missing) and a hint that
    names this machine's serial devices. Returned, so callers ``raise`` it where they are."""
    return PortUnavailableError(message, hint=no_port_hint(option, extra))


__all__ = [
    "BY_ID_DIR",
    "CHIPS",
    "DEFAULT_PATTERNS",
    "SerialDevice",
    "candidates_text",
    "holders",
    "list_devices",
    "no_port_error",
    "no_port_hint",
]
