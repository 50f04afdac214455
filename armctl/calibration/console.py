"""The person at the keyboard, as the calibration flow sees them.

The flow never touches stdin itself: it asks an ``Operator`` to say something, to confirm
something, or to wait for Enter while it keeps sampling the servos. ``ConsoleOperator`` is the
real one, for a terminal and for a pipe alike:

* on a terminal, the live table is redrawn in place (ANSI cursor-up) until Enter;
* on a pipe or file, the servos are sampled repeatedly until a line arrives (``select`` on the
  descriptor), and the last table is printed once, so a log stays readable;
* a stream without a descriptor (a test harness's in-memory stdin) has every line ready at once:
  each wait then samples once before and once after its line.

Lines are read from the descriptor with ``os.read`` and split here, not through ``sys.stdin``'s
buffer: a buffered line would be invisible to ``select`` and the flow would wait forever.
``--yes`` answers confirmations without reading; the Enter prompts still read a line each, so a
scripted run is ``printf '\\n\\n...' | armctl calibrate --yes``. End of input before the flow is
done is an error, never a silent "yes".
"""

from __future__ import annotations

import io
import os
import select
from collections.abc import Callable
from typing import IO, Protocol

from armctl.errors import CalibrationError


class Operator(Protocol):
    def say(self, text: str) -> None: ...

    def confirm(self, question: str) -> bool: ...

    def wait_for_enter(self, prompt: str, sample: Callable[[], str]) -> None:
        """Show ``prompt``, call ``sample()`` (which reads the servos and returns the table to
        show) until the user presses Enter, then once more."""
        ...


class InputEnded(CalibrationError):
    """stdin closed before the calibration asked its last question."""


class LineReader:
    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self._buf = b""
        self._eof = False
        try:
            self._fd: int | None = stream.fileno()
        except (AttributeError, OSError, io.UnsupportedOperation, ValueError):
            self._fd = None

    def ready(self, timeout: float) -> bool:
        """Is a whole line available (waiting up to ``timeout`` s)?"""
        if self._fd is None:
            return True
        if b"\n" in self._buf:
            return True
        r, _, _ = select.select([self._fd], [], [], timeout)
        if not r:
            return False
        chunk = os.read(self._fd, 4096)
        if not chunk:
            self._buf += b"\n" if self._buf else b""
            self._eof = True
            return True
        self._buf += chunk
        return b"\n" in self._buf

    def readline(self) -> str:
        if self._fd is None:
            line = self.stream.readline()
            if not line:
                raise InputEnded("input ended before the calibration was finished",
                                 hint="nothing was saved")
            return line.rstrip("\r\n")
        while b"\n" not in self._buf:
            if self._eof:
                raise InputEnded("input ended before the calibration was finished",
                                 hint="nothing was saved")
            self.ready(3600.0)
        raw, _, self._buf = self._buf.partition(b"\n")
        return raw.decode("utf-8", "replace").rstrip("\r")


class ConsoleOperator:
    def __init__(
        self,
        stdin: IO[str],
        write: Callable[[str], None],
        *,
        tty: bool,
        assume_yes: bool = False,
        period: float = 0.05,
    ) -> None:
        self.lines = LineReader(stdin)
        self.write = write
        self.tty = tty
        self.assume_yes = assume_yes
        self.period = period

    def say(self, text: str) -> None:
        self.write(text)

    def confirm(self, question: str) -> bool:
        if self.assume_yes:
            self.write(f"{question} [y/N] yes (--yes)")
            return True
        while True:
            self.write(f"{question} [y/N] ")
            answer = self.lines.readline().strip().lower()
            if answer in ("y", "yes"):
                return True
            if answer in ("", "n", "no"):
                return False
            self.write("please answer y or n")

    def wait_for_enter(self, prompt: str, sample: Callable[[], str]) -> None:
        self.write(prompt)
        if self.tty:
            shown = 0
            while True:
                text = sample()
                if shown:
                    self.write(f"\x1b[{shown}F\x1b[J" + text)
                else:
                    self.write(text)
                shown = text.count("\n") + 1
                if self.lines.ready(self.period):
                    break
            self.lines.readline()
            sample()  # the positions at Enter are the ones that count
            return
        text = sample()
        while not self.lines.ready(self.period):
            text = sample()
        self.lines.readline()
        text = sample()
        self.write(text)


__all__ = ["ConsoleOperator", "InputEnded", "LineReader", "Operator"]
