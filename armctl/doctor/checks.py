"""The data a doctor check returns, the constants the checks share, and where they look at the
host (``Host``: injectable, so tests can build a fake /sys and /proc tree)."""

# lazy imports: pwd is POSIX-only; the other checks run where it is missing

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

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
FLAG_FIX = {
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


