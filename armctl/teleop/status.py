"""What teleop reports: the status line's numbers (``Status``, shown by the CLI about 5 times a
second) and the session's summary (``Summary``). Plain data, apart from the loop that fills it
(``armctl.teleop.loop``) and the terminal code that shows it (``armctl.cli.commands_teleop``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from armctl.arm.follow import Held


@dataclass
class Status:
    """What the status line shows."""

    cycles: int
    rate_hz: float
    latency_p50_ms: float
    latency_p99_ms: float
    held: list[Held] = field(default_factory=list)
    leader_silent_ms: float | None = None  # set while the follower holds for a silent leader
    elapsed: float = 0.0
    workspace: str | None = None  # why the follower stays put at the workspace's edge


@dataclass
class Summary:
    cycles: int
    seconds: float
    rate_hz: float
    latency_p50_ms: float
    latency_p99_ms: float
    holds: int  # times the follower held for a silent leader
    saturated: dict[str, int]  # joint (or "workspace") -> cycles it was held at an edge
