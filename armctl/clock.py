"""Time sources shared by the arm's control loop and the simulated servos.

A move on a real arm waits in real time. The same move against the simulated bus in a test or a
dry run should not: with a ``VirtualClock`` the control loop's ``sleep`` advances virtual time at
once, and the emulated servos integrate their motion against that same clock, so a 2 s move takes
microseconds yet produces the very packets the real move would.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds, monotonic."""
        ...

    def sleep(self, seconds: float) -> None: ...


class RealClock:
    """Wall time (``time.monotonic``) and a real sleep."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class VirtualClock:
    """Time that only moves when somebody sleeps or calls ``advance``."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)

    def now(self) -> float:
        return self._t

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self._t += seconds

    def advance(self, seconds: float) -> None:
        if seconds < 0:
            raise ValueError("time does not run backwards")
        self._t += seconds
