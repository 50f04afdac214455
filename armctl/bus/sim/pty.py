"""Serve a SimWire on a pseudo-terminal, so any program (armctl with ``--port``, the vendors' own
SDK examples and tools) can talk to a virtual arm through a real tty path.

The server reads what the program writes to the tty, feeds it to the wire, and copies the wire's
replies back. It follows the speed the program sets on the tty (termios), so a program at the wrong
baud rate gets silence, as on a real bus. Replies are released in real time (``wire.realtime``):
return delays and byte times are honoured, give or take the scheduler. The server sleeps until
the next reply on its way is due (``SimWire.next_reply_in``) and writes it then: a 1 Mbps reply
of a few bytes takes under 0.1 ms on the wire, so a fixed poll (0.5 ms here before) would add
more than the reply itself to every exchange (``tests/bus/test_pty_timing.py``).
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import select
import sys
import termios
import threading
import tty
from types import TracebackType

from armctl.bus.sim.wire import SimWire

log = logging.getLogger(__name__)

_SPEEDS = {
    getattr(termios, f"B{rate}"): rate
    for rate in (
        9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
        1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000,
    )
    if hasattr(termios, f"B{rate}")
}  # fmt: skip
_IDLE_S = 0.01  # nothing on its way: how often the server looks whether it was stopped
_PR_SET_TIMERSLACK = 29  # linux/prctl.h


def _fine_timer_slack() -> None:
    """Linux lets a sleeping thread wake up to 50 us late (its timer slack) to save power; a
    1 Mbps reply of 8 bytes takes 80 us, so the server's thread asks for 1 us instead. Nothing
    breaks where this is not available: replies are then later by that slack."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):  # a libc without prctl
        ctypes.CDLL(None).prctl(_PR_SET_TIMERSLACK, 1000, 0, 0, 0)  # ns, this thread only


class PtyServer:
    """A pty bridged to a SimWire, served by a daemon thread. ``start()`` returns the tty path."""

    def __init__(self, wire: SimWire, *, realtime: bool = True) -> None:
        self.wire = wire
        wire.realtime = realtime
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self._master)
        self.path = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> str:
        self._thread = threading.Thread(target=self.serve_forever, name="sim-pty", daemon=True)
        self._thread.start()
        return self.path

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2)
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> PtyServer:
        self.start()
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def serve_forever(self) -> None:
        """Bridge until ``stop()`` (or Ctrl-C when called directly)."""
        log.info("sim bus serving on %s", self.path)
        _fine_timer_slack()
        wire = self.wire
        wait = _IDLE_S
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], wait)
            except (OSError, ValueError):
                break
            if ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:  # no program has the tty open right now
                    data = b""
                if data:
                    self._follow_speed()
                    wire.write(data)
            out = wire.read(wire.in_waiting) if wire.in_waiting else b""
            if out:
                with contextlib.suppress(OSError):
                    os.write(self._master, out)
            # wake when the next reply is due, or at once for more host bytes (on a virtual
            # clock a due time means nothing in wall time: then no longer than the idle poll)
            due = wire.next_reply_in()
            wait = _IDLE_S if due is None else min(due, _IDLE_S)

    def _follow_speed(self) -> None:
        try:
            speed = termios.tcgetattr(self._slave)[5]
        except termios.error:
            return
        rate = _SPEEDS.get(speed)
        if rate is not None and rate != self.wire.baudrate:
            log.info("sim bus: host speed now %d bps", rate)
            self.wire.baudrate = rate


def serve_pty(wire: SimWire) -> str:
    """Start serving ``wire`` on a new pty in the background; return its path. The server lives
    as long as the process (see ``PtyServer`` to stop it)."""
    server = PtyServer(wire)
    _SERVERS.append(server)
    return server.start()


def serve_forever(wire: SimWire, on_ready: object = None) -> None:
    """Serve ``wire`` on a new pty in this thread; ``on_ready(path)`` is called first (the CLI
    prints the path there)."""
    server = PtyServer(wire)
    try:
        if callable(on_ready):
            on_ready(server.path)
        server.serve_forever()
    finally:
        server.stop()


_SERVERS: list[PtyServer] = []
