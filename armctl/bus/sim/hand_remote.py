"""The scripted hand of ``armctl sim-bus --hand``, told from another process what to do next.

A calibration has to show the hand which question is on the screen (the zero pose, which
joint's positive direction, the range), and the question is in the calibrating process, not in
``sim-bus``'s. So ``sim-bus --hand`` also listens on a Unix socket (its path printed on stderr),
and ``calibrate --hand-at SOCKET`` sends one line per action: ``home``, ``nudge ID TICKS``,
``place ID TICKS [ID TICKS ...]``; each is answered ``ok`` once done, or ``refused: ...``. The
range sweep is the client's: a pose, a reading over the pty, the next pose, in lockstep.
While a client is connected the leader motion is paused: the hand does one thing at a time.

Only the hand's own actions travel on the socket; every reading the calibration records comes
over the pty, through the real SDK, as from a real arm.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Sequence

from armctl.bus.sim.hand import Hand, Span, sweep_steps
from armctl.errors import ArmError, BusError

#: the longest a line may be (a client cannot make the server buffer without end)
MAX_LINE = 200


class HandServer:
    """Serves ``hand`` on a Unix socket in a daemon thread; ``pause`` (an Event) is set while a
    client is connected, for the leader motion to hold still."""

    def __init__(self, hand: Hand, path: str | None = None) -> None:
        self.hand = hand
        self.path = path or os.path.join(tempfile.mkdtemp(prefix="armctl-hand-"), "hand.sock")
        self.pause = threading.Event()
        self._stop = threading.Event()
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._thread = threading.Thread(target=self._serve, name="sim-hand-socket",
                                        daemon=True)

    def start(self) -> str:
        self._sock.bind(self.path)
        self._sock.listen(1)
        self._thread.start()
        return self.path

    def stop(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._sock.close()
        self._thread.join(timeout=2)
        with contextlib.suppress(OSError):
            os.unlink(self.path)
            os.rmdir(os.path.dirname(self.path))

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._sock], [], [], 0.2)
                if not ready:
                    continue
                conn, _ = self._sock.accept()
            except OSError:
                return
            self.pause.set()
            try:
                self._talk(conn)
            finally:
                self.pause.clear()
                with contextlib.suppress(OSError):
                    conn.close()

    def _talk(self, conn: socket.socket) -> None:
        buf = b""
        while not self._stop.is_set():
            ready, _, _ = select.select([conn], [], [], 0.2)
            if not ready:
                continue
            chunk = conn.recv(4096)
            if not chunk:
                return
            buf += chunk
            while b"\n" in buf:
                line, _, buf = buf.partition(b"\n")
                conn.sendall((self._do(line.decode("ascii", "replace").split()) + "\n").encode())
            if len(buf) > MAX_LINE:
                conn.sendall(b"refused: line too long\n")
                return

    def _do(self, words: list[str]) -> str:
        hand = self.hand
        hand.skipped.clear()
        known = {s.servo_id for s in hand.spans}
        try:
            if words == ["home"]:
                hand.home()
            elif len(words) == 3 and words[0] == "nudge":
                sid, ticks = int(words[1]), int(words[2])
                if sid not in known:
                    return f"refused: no servo {sid} in the hand's spans"
                hand.nudge(sid, ticks)
            elif len(words) >= 3 and words[0] == "place" and len(words) % 2 == 1:
                targets = {int(a): float(b) for a, b in zip(words[1::2], words[2::2], strict=True)}
                if set(targets) - known:
                    return f"refused: no servo {sorted(set(targets) - known)} in the hand's spans"
                hand.place(targets)
            else:
                return f"refused: unknown action {' '.join(words)!r}"
        except (ValueError, ArmError) as exc:
            return f"refused: {exc}"
        if hand.skipped:
            return f"refused: torque is on at servo(s) {sorted(hand.skipped)}"
        return "ok"


class RemoteHand:
    """The client side: the same actions as ``Hand`` (what ``calibration.hand.HandOperator``
    uses), sent to a ``HandServer``. ``sweep(sample)`` keeps calling ``sample()`` (the
    calibration reading the servos over the pty) until the hand says it is done."""

    def __init__(self, path: str, spans: Sequence[Span], *, timeout_s: float = 120.0) -> None:
        self.spans = list(spans)
        self.skipped: set[int] = set()
        self.timeout_s = timeout_s
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self._sock.connect(path)
        except OSError as exc:
            self._sock.close()
            raise BusError(f"cannot reach the scripted hand at {path}: {exc.strerror or exc}",
                           hint="start `armctl sim-bus --hand` and pass the hand socket it "
                           "prints") from None
        self._buf = b""

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()

    def _ask(self, line: str) -> None:
        self._sock.sendall((line + "\n").encode())
        deadline = time.monotonic() + self.timeout_s
        while b"\n" not in self._buf:
            if time.monotonic() > deadline:
                raise BusError(f"the scripted hand did not finish {line!r} within "
                               f"{self.timeout_s:g} s", hint="is sim-bus --hand still running?")
            ready, _, _ = select.select([self._sock], [], [], 0.5)
            if ready:
                chunk = self._sock.recv(4096)
                if not chunk:
                    raise BusError("the scripted hand went away (sim-bus stopped?)")
                self._buf += chunk
        answer, _, self._buf = self._buf.partition(b"\n")
        text = answer.decode("ascii", "replace")
        if text != "ok":
            raise BusError(f"the scripted hand {text} (asked: {line})")

    def home(self) -> None:
        self._ask("home")

    def nudge(self, servo_id: int, ticks: int) -> None:
        self._ask(f"nudge {servo_id} {int(ticks)}")

    def place(self, targets: dict[int, float]) -> None:
        self._ask("place " + " ".join(f"{sid} {round(t)}" for sid, t in targets.items()))

    def sweep(self, sample: Callable[[], object]) -> None:
        """The range step in lockstep: one pose, then one reading over the pty, and so on
        (``sweep_steps``), so no step can outrun the calibration however busy the machine."""
        for pose in sweep_steps(self.spans):
            self.place(pose)
            sample()


__all__ = ["HandServer", "RemoteHand"]
