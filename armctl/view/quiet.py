"""Bounded, rate-limited log lines for what strangers send the view.

The websocket port is open to whatever can reach it: a client sending junk frames (not viser's
msgpack, a text frame, 40 MB of noise) makes viser's message loop raise, and the ``websockets``
library then logs ``connection handler failed`` with a full traceback on stderr, once per
connection, as many as the stranger cares to open. That is noise on the terminal of the person
running the arm, and unbounded. ``QuietConnections`` is a ``logging.Filter`` on the
``websockets`` loggers (the library's own extension point: it logs through
``logging.getLogger("websockets.server")``) that turns each such record into one line of at most
``MAX_LINE`` characters, without the traceback, and lets at most one through every
``PERIOD_S``, saying how many were held back. A well-formed message with junk in it (a GUI
update naming a property that does not exist) fails in a task of viser's event loop instead,
which asyncio reports as ``Task exception was never retrieved`` with a traceback: the same filter
on the ``asyncio`` logger (in the view's process the only event loop is viser's) makes that one
line too. ``RateLimited`` does the same for the view's own warnings (refused origins, wrong
tokens).
"""

from __future__ import annotations

import logging
import threading
import time

from armctl.telemetry import plain_text

PERIOD_S = 10.0
MAX_LINE = 200
LOGGERS = ("websockets.server", "websockets.asyncio.server", "asyncio")


def one_line(text: str, limit: int = MAX_LINE) -> str:
    """``text`` without control characters or terminal escapes, cut to ``limit``."""
    return plain_text(text, limit)


class RateLimited:
    """At most one log line every ``period`` s per key; the next says how many were held."""

    def __init__(self, logger: logging.Logger, period: float = PERIOD_S) -> None:
        self.logger = logger
        self.period = period
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def allow(self, key: str) -> int | None:
        """None: hold this one back; else the number held back since the last one let out."""
        now = time.monotonic()
        with self._lock:
            if now - self._last.get(key, -1e9) < self.period:
                self._held[key] = self._held.get(key, 0) + 1
                return None
            self._last[key] = now
            return self._held.pop(key, 0)

    def warning(self, key: str, text: str) -> bool:
        held = self.allow(key)
        if held is None:
            return False
        more = f" ({held} more like it in the last {self.period:.0f} s)" if held else ""
        self.logger.warning("%s%s", one_line(text), more)
        return True


class QuietConnections(logging.Filter):
    """One short line, rate-limited, for a connection the websocket library gave up on."""

    def __init__(self, period: float = PERIOD_S) -> None:
        super().__init__()
        self.limit = RateLimited(logging.getLogger(__name__), period)

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING:
            return True
        loop = record.name == "asyncio"
        held = self.limit.allow(record.name)
        if held is None:
            return False
        why = record.getMessage().split("\n", 1)[0]
        if record.exc_info and record.exc_info[1] is not None:
            exc = record.exc_info[1]
            why = f"{why}: {type(exc).__name__}: {exc}"
        more = f" ({held} more in the last {self.limit.period:.0f} s)" if held else ""
        record.msg = ("armctl view: ignored a message it could not handle (%s)%s" if loop else
                      "armctl view: dropped a websocket connection (%s)%s")
        record.args = (one_line(why, MAX_LINE - 60), more)
        record.exc_info = None
        record.exc_text = None
        record.stack_info = None
        return True

    def install(self) -> None:
        for name in LOGGERS:
            logging.getLogger(name).addFilter(self)

    def remove(self) -> None:
        for name in LOGGERS:
            logging.getLogger(name).removeFilter(self)
