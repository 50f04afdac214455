"""Serve a SimWire on a pseudo-terminal, so any program (armctl with ``--port``, the vendors' own
SDK examples and tools) can talk to a virtual arm through a real tty path.

The server reads what the program writes to the tty, feeds it to the wire, and copies the wire's
replies back. It follows the speed the program sets on the tty (termios), so a program at the wrong
baud rate gets silence, as on a real bus. Replies are released in real time (``wire.realtime``):
return delays and byte times are honoured, give or take the scheduler.
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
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
_POLL_S = 0.0005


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
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], _POLL_S)
            except (OSError, ValueError):
                break
            if ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:  # no program has the tty open right now
                    data = b""
                if data:
                    self._follow_speed()
                    self.wire.write(data)
            out = self.wire.read(self.wire.in_waiting) if self.wire.in_waiting else b""
            if out:
                with contextlib.suppress(OSError):
                    os.write(self._master, out)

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
