"""The unplug-and-replug way of telling which serial device is the arm's.

LeRobot's ``lerobot-find-port`` (huggingface/lerobot, ``src/lerobot/scripts/lerobot_find_port.py``)
lists the ports, asks the user to unplug the arm's USB cable and press Enter, lists them again,
and names the one that disappeared. The same here, with what a person at a desk needs as well:
a bounded wait for the Enter (the command never hangs in a script), a bounded wait for the
device to go (the kernel takes a moment to remove the node after the cable is pulled), and a
clear message for each way it can go wrong (nothing disappeared, several did, no input).

Only ``list_devices`` and the waits touch the machine; both are parameters, so the tests run
the whole flow on pseudo-terminals that are really closed.
"""

from __future__ import annotations

import select
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO

from armctl.bus.discovery import SerialDevice
from armctl.errors import ArmError, PortUnavailableError, UsageError

#: how often the device list is read again while waiting for the node to vanish
POLL_S = 0.1


class NoInput(ArmError):
    """Enter never came (end of input, or the wait ran out)."""

    exit_code = 1


@dataclass(frozen=True)
class Found:
    device: SerialDevice
    before: list[SerialDevice]


def wait_for_enter(stream: IO[str], timeout_s: float) -> None:
    """Block until a line arrives on ``stream`` or ``timeout_s`` passes (then ``NoInput``).
    ``select`` on the descriptor where there is one, so a closed or silent stdin cannot hang."""
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None
    if fd is not None:
        ready, _, _ = select.select([fd], [], [], timeout_s)
        if not ready:
            raise NoInput(f"no Enter within {timeout_s:g} s",
                          hint="run armctl find-port --unplug again (or --timeout SECONDS)")
    line = stream.readline()
    if line == "":
        raise NoInput("end of input before Enter was pressed",
                      hint="run armctl find-port --unplug in a terminal, or plain "
                      "armctl find-port for the list")


def unplug(
    list_devices: Callable[[], list[SerialDevice]],
    say: Callable[[str], None],
    enter: Callable[[], None],
    *,
    settle_s: float = 3.0,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> Found:
    """Ask for the arm to be unplugged, and name the device that went.

    After Enter, the list is read again every ``POLL_S`` until something vanished or
    ``settle_s`` passed; then once more after ``POLL_S`` so two devices going together (a
    hub unplugged) are seen as two, not as the first one.
    """
    before = list_devices()
    if not before:
        raise PortUnavailableError(
            "no serial devices found to start from",
            hint="plug the arm's USB cable in (and power the servos), then run armctl "
            "find-port --unplug again")
    say(f"{len(before)} serial device(s) now: " + ", ".join(d.device for d in before))
    say("Unplug the arm's USB cable (leave its power on or off), then press Enter.")
    enter()
    names = {d.device for d in before}
    deadline = clock() + settle_s
    gone: set[str] = set()
    while True:
        now = {d.device for d in list_devices()}
        gone = names - now
        if gone or clock() >= deadline:
            break
        sleep(POLL_S)
    if gone:
        sleep(POLL_S)
        gone = names - {d.device for d in list_devices()}
    if not gone:
        raise UsageError(
            f"no serial device disappeared within {settle_s:g} s of Enter",
            hint="was the arm's USB cable plugged in when you started? plug it in, wait two "
            "seconds and run armctl find-port --unplug again")
    if len(gone) > 1:
        raise UsageError(
            f"{len(gone)} serial devices disappeared ({', '.join(sorted(gone))}): cannot tell "
            "which is the arm", hint="unplug only the arm's cable (not a hub) and try again")
    (name,) = gone
    device = next(d for d in before if d.device == name)
    return Found(device, before)


def stdin_enter(timeout_s: float) -> Callable[[], None]:
    return lambda: wait_for_enter(sys.stdin, timeout_s)
