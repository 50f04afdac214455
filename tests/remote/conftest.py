"""Served arms on loopback: a free TCP port per test, multicast scouting off, peer sessions with
explicit endpoints (armctl.remote.net). Skipped, with the install hint, without the remote
extra."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("zenoh", reason="needs the remote extra: pip install 'armctl[remote]'")
pytest.importorskip("msgspec", reason="needs the remote extra: pip install 'armctl[remote]'")

ROOT = Path(__file__).resolve().parents[2]
SO101 = ROOT / "config" / "so101.toml"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def sim_config(tmp: Path, *, needs_calibration: bool = True) -> Path:
    """The SO-101 config on the simulated bus (backend = "sim": not a dry run, so the
    calibration gate applies as on the real arm)."""
    text = SO101.read_text().replace('backend = "feetech"', 'backend = "sim"\nfamily = "feetech"',
                                     1)
    if not needs_calibration:
        text = text.replace("needs_calibration = true", "needs_calibration = false", 1)
    p = tmp / "so101-sim.toml"
    p.write_text(text)
    return p


@dataclass
class Served:
    """An arm served by this process (its simulated wire is watched here)."""

    arm: Any
    server: Any
    endpoint: str
    name: str
    goals: list[tuple[float, tuple[int, ...]]] = field(default_factory=list)  # (t, goals)

    def goal_ticks(self) -> tuple[int, ...]:
        wire = self.arm.bus.sim
        return tuple(int(wire.servos[sid].peek("goal_position")) for sid in self.arm.joints.ids)

    def present_angles(self) -> Any:
        """Where the emulated horns are (read off the emulator, not through the served bus)."""
        wire = self.arm.bus.sim
        return self.arm.joints.to_angles([int(wire.servos[sid].peek("present_position"))
                                          for sid in self.arm.joints.ids])

    def goal_angles(self) -> Any:
        return self.arm.joints.to_angles(list(self.goal_ticks()))


@pytest.fixture
def serve_arm(tmp_path: Path) -> Iterator[Any]:
    """``serve_arm(config=None, hold_after=0.1, ...)``: serve an arm in a thread of this
    process; a sampler records every change of the goals on the simulated wire (t, ticks)."""
    from armctl.arm.core import Arm
    from armctl.clock import RealClock
    from armctl.remote.net import open_session
    from armctl.remote.server import ArmServer

    started: list[tuple[Served, threading.Event, list[threading.Thread], Any]] = []

    def start(config: Path | None = None, *, dry_run: bool = True, name: str = "lab/arm1",
              allow_uncalibrated: bool = False, **kw: Any) -> Served:
        ep = f"tcp/127.0.0.1:{free_port()}"
        arm = Arm.from_config(config or SO101, dry_run=dry_run, clock=RealClock())
        arm.allow_uncalibrated = allow_uncalibrated
        session = open_session(listen=[ep], serving=True)
        arm.open()
        # hold_after: these tests are not about the bound (test_faults.py is), and a loaded
        # 2-core machine can pause a thread for well over 100 ms
        kw.setdefault("hold_after", 2.0)
        kw.setdefault("lease_ttl", 5.0)
        server = ArmServer(arm, session, name, say=lambda m: None, **kw)
        served = Served(arm, server, ep, name)
        stop = threading.Event()
        loop = threading.Thread(target=server.serve, kwargs={"until": stop.is_set}, daemon=True)

        first = threading.Event()

        def sample() -> None:
            last = None
            while not stop.is_set():
                g = served.goal_ticks()
                if g != last:
                    served.goals.append((time.monotonic(), g))
                    last = g
                first.set()
                time.sleep(0.002)

        sampler = threading.Thread(target=sample, daemon=True)
        loop.start()
        sampler.start()
        # the goals as they start are the sampler's first entry: a test counting the goals from
        # here on must not see it arrive late (a loaded machine ran the sampler after the count)
        assert first.wait(30), "the goal sampler did not start"
        started.append((served, stop, [loop, sampler], session))
        return served

    yield start
    for served, stop, threads, session in started:
        stop.set()
        for t in threads:
            t.join(timeout=5)
        served.server.close()
        served.arm.close()
        session.close()


def env(endpoint: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), "ARMCTL_ZENOH_CONNECT": endpoint}


def python(code: str, endpoint: str, **kw: Any) -> subprocess.Popen[str]:
    """A client process (its own Zenoh session) running ``code``."""
    return subprocess.Popen([sys.executable, "-c", code], env=env(endpoint), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def armctl(*args: str, endpoint: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "armctl", *args], env=env(endpoint),
                          text=True, capture_output=True, timeout=timeout, cwd=ROOT)
