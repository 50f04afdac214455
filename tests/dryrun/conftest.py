"""Fixtures for the dry-run tests: an emulated arm served on a real pseudo-terminal, so the
armctl under test opens it with ``--port`` exactly as it would open an arm's USB adapter, while
the test reads that arm's packet trace."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from armctl.config.loader import ArmConfig


@pytest.fixture
def pty_arm(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
            ) -> Iterator[Callable[[ArmConfig], tuple[str, Any]]]:
    """``start(cfg)`` -> (tty path, the emulated arm's SimWire), servers stopped afterwards."""
    if sys.platform == "win32":  # pragma: no cover
        pytest.skip("pseudo-terminals are POSIX")
    from armctl.arm.connect import make_bus
    from armctl.bus.sim.pty import PtyServer
    from armctl.clock import RealClock

    monkeypatch.setenv("ARMCTL_LOCK_DIR", str(tmp_path))
    servers: list[PtyServer] = []

    def start(cfg: ArmConfig) -> tuple[str, Any]:
        wire = make_bus(cfg, simulate=True, clock=RealClock()).sim
        server = PtyServer(wire)
        servers.append(server)
        return server.start(), wire

    yield start
    for server in servers:
        server.stop()
