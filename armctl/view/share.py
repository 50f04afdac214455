"""``armctl view --share``: let other armctl commands move the arm the view is drawing.

A serial port has one owner; while ``armctl view`` runs it owns the arm's bus, so another
``armctl jog`` cannot open it. The view therefore owns the bus *and* offers a second way onto it:
a pseudo-terminal (the same server as ``armctl sim-bus``) bridged to a second host-side wire on
the very same emulated servos. Another command run with ``--port THAT_TTY`` talks to those
servos through real SDK packets, exactly as to hardware; the view, polling the same servos,
follows its moves live, without ever giving up its own port.

Both wires share one lock, so a packet from either host is executed whole before the next: the
servos see one packet at a time, as on a real bus with one master at a time.

This works for the simulated bus only (``--dry-run`` or ``backend = "sim"``): bridging a real
serial port would mean forwarding packets to hardware and reading replies of unknown length
through the view's process, which is not built. On a real arm, stop the view to run another
command, or drive the arm from the page.
"""

from __future__ import annotations

import sys
import time
from typing import TYPE_CHECKING

from armctl.bus.sim.pty import PtyServer
from armctl.bus.sim.wire import SimWire
from armctl.errors import UnsupportedError

if TYPE_CHECKING:
    from armctl.bus.base import Bus

ACTIVE_S = 1.0  # another host that wrote within this long is "moving the arm"


class SharedBus:
    """The view's simulated servos, also served on a pty for other processes."""

    def __init__(self, bus: Bus) -> None:
        wire = bus.sim
        if wire is None:
            raise UnsupportedError(
                "share works on the simulated bus only: a real port has one owner",
                hint="add dry_run=True (or use a backend = \"sim\" config); on a real arm start "
                "the other command first: the view then follows it, read-only",
                param=("share", "dry_run"),
            )
        if sys.platform == "win32":
            raise UnsupportedError("share needs pseudo-terminals, which Windows does not have",
                                   hint="leave out share", param="share")

        shared = self

        class _OtherHost(SimWire):
            """The wire of the other host: notes when it last sent a packet."""

            def write(self, data: bytes | bytearray | list[int]) -> int:
                shared.last_packet = time.monotonic()
                return super().write(data)

        self.last_packet = -1e9
        twin = _OtherHost(family=wire.family,
                          protocol=wire.protocol if wire.family == "dynamixel" else None,
                          clock=wire.clock, baudrate=wire.baudrate, port="armctl-view-share")
        wire.attach_host(twin)  # one set of servos, one packet at a time
        twin.record_trace = False  # a long session must not grow a trace nobody reads
        self.wire = twin
        self._server: PtyServer = PtyServer(twin)
        self.path = self._server.start()

    def busy(self) -> str | None:
        """Why the view should not start a move now (another host is using the bus), or None."""
        ago = time.monotonic() - self.last_packet
        if ago < ACTIVE_S:
            return (f"another program is using the arm through {self.path} "
                    f"({ago:.1f} s ago); wait for it to finish")
        return None

    def close(self) -> None:
        self._server.stop()
