"""Two processes on one arm: the emulated servos served on a pty (to another process a real
port), an armctl command holding it, and the view following that command's telemetry."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.support.view import SO101, START_DEG, place


@dataclass
class Rig:
    sim: Any  # the test's own arm on the emulated servos (the truth of where they are)
    shared: Any  # the same servos on a pty: the "real port" the owner opens
    env: dict[str, str]
    config: str = SO101

    @property
    def pty(self) -> str:
        return str(self.shared.path)

    @property
    def wire(self) -> Any:
        """The owner's wire (its packets, in the trace)."""
        return self.shared.wire

    def owner(self, *args: str) -> subprocess.Popen[str]:
        """An armctl command holding the pty, as it would hold /dev/ttyUSB0."""
        return subprocess.Popen(
            [sys.executable, "-m", "armctl", "--config", self.config, "--port", self.pty,
             "--allow-uncalibrated", *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=self.env)


def patient_config(tmp_path: Path) -> Path:
    """The SO-101 config, patient with a late reply: the emulator answers from a process the
    test (or a page load in software rendering) keeps busy, on two shared cores."""
    text = Path(SO101).read_text()
    out = tmp_path / "so101.toml"
    out.write_text(text.replace("[bus]\n", "[bus]\nretries = 10\nlatency_ms = 200\n", 1))
    return out


def short_dir(tmp_path: Path) -> Path:
    """A runtime directory with a short path (a Unix socket's address holds ~100 bytes; a
    pytest tmp_path is longer than a real $XDG_RUNTIME_DIR), removed with tmp_path's."""
    d = Path(tempfile.mkdtemp(prefix="armctl-t", dir="/tmp"))
    (tmp_path / "runtime").symlink_to(d)  # to find it when debugging
    return d


@pytest.fixture
def rig(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Rig]:
    from armctl.arm.core import Arm
    from armctl.clock import RealClock
    from armctl.view.share import SharedBus

    runtime = short_dir(tmp_path)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
    monkeypatch.setenv("ARMCTL_LOCK_DIR", str(tmp_path))
    sim = Arm.from_config(SO101, dry_run=True, clock=RealClock()).open()
    place(sim, START_DEG)
    shared = SharedBus(sim.bus)
    shared.wire.record_trace = True
    try:
        yield Rig(sim, shared, dict(os.environ), str(patient_config(tmp_path)))
    finally:
        shared.close()
        sim.close()
        shutil.rmtree(runtime, ignore_errors=True)


def wait_for(pred: Callable[[], Any], timeout: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def stop_owner(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=10)  # and its pipes closed


@dataclass
class SimBusProcess:
    """``armctl sim-bus`` in a process of its own: the emulated servos on a pty, answering
    however busy the test process is (a browser page load starves threads in it)."""

    proc: subprocess.Popen[str]
    pty: str
    env: dict[str, str]
    config: str

    def owner(self, *args: str) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [sys.executable, "-m", "armctl", "--config", self.config, "--port", self.pty,
             "--allow-uncalibrated", *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=self.env)


@pytest.fixture
def sim_bus(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[SimBusProcess]:
    runtime = short_dir(tmp_path)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
    monkeypatch.setenv("ARMCTL_LOCK_DIR", str(tmp_path))
    env = dict(os.environ)
    patient = patient_config(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "armctl", "--config", SO101, "sim-bus"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        pty = proc.stdout.readline().strip()
        assert pty.startswith("/dev/"), pty
        yield SimBusProcess(proc, pty, env, str(patient))
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(runtime, ignore_errors=True)
