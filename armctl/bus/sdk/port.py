"""The serial port under both SDK backends: opening it (exclusive where the OS allows), the reply
timer from the physics of the wire, the adapter's latency timer, and what a port that would not
open means in words a user can act on. ``armctl.bus.sdk.base`` runs transactions on it.
"""

from __future__ import annotations

import errno
import os
from typing import Any

import serial

from armctl.bus.discovery import candidates_text
from armctl.errors import PortBusyError, PortUnavailableError

try:  # a tty whose other end vanished raises termios.error, which is not an OSError
    import termios

    PORT_ERRORS: tuple[type[BaseException], ...] = (
        serial.SerialException, OSError, termios.error
    )
except ImportError:  # pragma: no cover - Windows
    PORT_ERRORS = (serial.SerialException, OSError)


#: the least time (ms) a reply timer allows beyond the physics of the wire (see ``expect``)
HOST_SLACK_MS = 10.0


class PortExtras:
    """Mixed into each SDK's ``PortHandler``: a per-port latency (the SDKs hard-code 16 ms in
    their reply timeout), attaching a stand-in serial object, and changing speed in place."""

    latency_ms: float
    ser: Any
    baudrate: int
    is_open: bool
    tx_time_per_byte: float
    packet_start_time: float
    packet_timeout: float

    getCurrentTime: Any  # provided by the SDK's PortHandler (mixed in after this class)

    def setPacketTimeout(self, packet_length: int) -> None:
        # The SDKs' formula, with their LATENCY_TIMER constant made per-port. armctl's own
        # transactions replace it right after sending with ``expect`` (which counts the servos'
        # return delays); this stays for SDK calls armctl leaves to the SDK (broadcast ping).
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + 2.0

    def expect(self, wire_bytes: int, replies: int, return_delay_s: float) -> None:
        """Start the reply timer for ``replies`` status packets, ``wire_bytes`` in all with the
        request, from the physics of the bus: every byte at 10 bits, each servo's return delay
        (the longest its register can hold, so any setting is covered; the replies of a sync
        read come one after another), then the adapter's latency timer twice (the request's
        last USB frame and the reply's) plus 2 ms, but never less than 10 ms of slack: a busy
        host that runs the waiting thread late must not turn a reply into a timeout (measured
        with two loaded cores: 2 ms of slack failed one sync read in three). Six XL430 at their
        factory 500 us return delay need 3 ms of delays alone: a timeout that leaves them out
        expires before the last reply, and the retry then meets the first attempt's answers
        (issue 9). A servo that is not there costs the slack, 10 ms at a 1 ms latency timer,
        34 ms at FTDI's default 16 ms (the SDKs' own figure)."""
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (self.tx_time_per_byte * wire_bytes
                               + replies * return_delay_s * 1000.0
                               + max(2.0 * self.latency_ms + 2.0, HOST_SLACK_MS))

    port_name: str
    closePort: Any  # provided by the SDK's PortHandler

    def setupPort(self, cflag_baud: Any) -> bool:
        # The SDKs' own setupPort, plus ``exclusive=True`` where the OS has it (POSIX flock):
        # a second process cannot open the same device even if it ignores armctl's lock file
        # (another lock directory, another program). Windows opens COM ports exclusively.
        if self.is_open:
            self.closePort()
        extra = {"exclusive": True} if os.name == "posix" else {}
        self.ser = serial.Serial(port=self.port_name, baudrate=self.baudrate,
                                 bytesize=serial.EIGHTBITS, timeout=0, **extra)
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def attach(self, ser: Any, baudrate: int) -> None:
        """Use ``ser`` (e.g. a ``SimWire``) as the serial port instead of opening a device."""
        self.ser = ser
        self.is_open = True
        self.set_speed(baudrate)
        ser.reset_input_buffer()

    def set_speed(self, baudrate: int) -> None:
        self.ser.baudrate = baudrate
        self.baudrate = baudrate
        self.tx_time_per_byte = (1000.0 / baudrate) * 10.0


def adapter_latency_ms(device: str, sysfs: str = "/sys") -> float | None:
    """The USB-serial adapter's latency timer (ms) as the kernel reports it, or None where there
    is none to read (a pty, a CDC-ACM device, another OS). ``armctl doctor`` reads the same file
    to advise 1 ms; the bus reads it so that its timeouts are never shorter than the adapter."""
    tty = os.path.basename(os.path.realpath(device))
    path = os.path.join(sysfs, "bus", "usb-serial", "devices", tty, "latency_timer")
    try:
        with open(path, encoding="ascii") as fh:
            ms = float(fh.read(16).strip())
    except (OSError, ValueError):
        return None
    return ms if 0.0 <= ms <= 255.0 else None


def open_error(port: str, exc: BaseException) -> PortUnavailableError:
    """Why a port would not open, in words a user can act on (pyserial repeats itself)."""

    code = getattr(exc, "errno", None)
    if code == errno.ENOENT:
        return PortUnavailableError(
            f"no such port: {port}",
            hint=f"is the adapter plugged in? {candidates_text()}; then pass --port DEVICE",
        )
    if code in (errno.EACCES, errno.EPERM):
        return PortUnavailableError(
            f"permission denied opening {port}",
            hint="add yourself to the port's group: sudo usermod -aG dialout $USER, then log in "
            "again (armctl doctor checks this)",
        )
    if code in (errno.EAGAIN, errno.EWOULDBLOCK):  # pyserial's exclusive=True lost the flock
        return PortBusyError(
            f"{port} is held exclusively by another program",
            hint="close the other program using it (another armctl, a vendor tool, LeRobot)",
        )
    if code == errno.EBUSY:
        return PortUnavailableError(
            f"{port} is busy: another program has it open",
            hint="close it (brltty is known to grab CH340 adapters; armctl doctor finds it)",
        )
    return PortUnavailableError(f"cannot open {port}: {exc}")
