"""A move prints its plan before it starts, shows progress on a terminal while it runs, and an
interrupted move still shows what had been planned."""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from armctl.bus.protocol import Framer, decode, parse_instruction
from armctl.bus.readonly import READ_INSTRUCTIONS
from armctl.cli.app import State
from armctl.cli.commands_arm import _run
from armctl.cli.common import make_arm
from armctl.config import loader as config
from tests.support.dryrun import ROOT, calibrated_copy

PLANAR2 = ROOT / "config" / "planar-2link.toml"
pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")


@pytest.mark.parametrize("as_json", [False, True], ids=["text", "json"])
def test_the_plan_is_printed_before_the_first_write(
    as_json: bool, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    st = State(config=PLANAR2, dry_run=True, json=as_json)
    with make_arm(st) as arm:
        plan = arm.plan_move_to([0.15, 0.08])
        wire = arm.bus.sim
        framer = Framer(wire.wire)
        seen: dict[str, str] = {}
        real_write = wire.write

        def write(data: bytes) -> int:
            for frame in framer.feed(bytes(data)):
                name = parse_instruction(decode(wire.wire, frame, status=False)).name
                if name not in READ_INSTRUCTIONS and "out" not in seen:
                    got = capsys.readouterr()
                    seen["out"], seen["err"] = got.out, got.err
            return real_write(data)

        monkeypatch.setattr(wire, "write", write)
        capsys.readouterr()
        _run(st, arm, plan, None)
    before = seen["err"] if as_json else seen["out"]
    assert before.startswith("plan: line path")
    assert "posture: elbow down" in before
    for name in arm.names:
        assert name in before
    assert f"{plan.path.duration:.2f} s" in before
    rest = capsys.readouterr().out
    if as_json:
        data = json.loads(rest)  # stdout stays one JSON object
        assert data["arrived"] is True and seen["out"] == ""
    else:
        assert rest.startswith("arrived:")


def run_with_terminal_stderr(args: list[str]) -> tuple[int, str, str]:
    """Run armctl with stderr on a pseudo-terminal (as in a shell) and stdout on a pipe."""
    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "armctl", *args], stdout=subprocess.PIPE,
                            stderr=slave, text=True)
    os.close(slave)
    err = b""
    try:
        while True:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    chunk = os.read(master, 4096)
                except OSError:  # the child closed its end
                    break
                if not chunk:
                    break
                err += chunk
            elif proc.poll() is not None:
                break
        out = proc.stdout.read() if proc.stdout else ""
        return proc.wait(timeout=60), out, err.decode(errors="replace")
    finally:
        os.close(master)


def test_progress_on_a_terminal(pty_arm: Any, tmp_path: Path) -> None:
    """A real move (an emulated arm on a pty, real time): the bar is redrawn as it goes."""
    cfg_path = calibrated_copy(PLANAR2, tmp_path, latency_ms=50)
    port, _ = pty_arm(config.load(cfg_path))
    code, out, err = run_with_terminal_stderr(
        ["--config", str(cfg_path), "--port", port, "move-joints", "shoulder=20", "elbow=30",
         "--duration", "2"])
    assert code == 0, err
    steps = int(out.split(" steps")[0].split()[-1])
    drawn = [int(m) for m in re.findall(rf"(\d+)/{steps} ", err)]
    assert "\r" in err and "moving" in err
    assert drawn[-1] == steps  # it ran to the end, counting steps
    assert len({k for k in drawn if 0 < k < steps}) >= 5  # and was drawn on the way
    assert drawn == sorted(drawn)
    assert "moving" not in out  # stdout keeps the plan and the result only
    assert out.startswith("plan: ") and "arrived" in out


def test_a_dry_run_on_a_terminal_ends_its_bar_at_the_last_step() -> None:
    code, out, err = run_with_terminal_stderr(
        ["--config", str(PLANAR2), "--dry-run", "move-to-xy", "150", "80"])
    assert code == 0, err
    steps = int(out.split(" steps")[0].split()[-1])
    assert f"{steps}/{steps}" in err and "moving" in err


def test_no_progress_bar_when_stderr_is_not_a_terminal() -> None:
    res = subprocess.run([sys.executable, "-m", "armctl", "--config", str(PLANAR2), "--dry-run",
                          "move-to-xy", "150", "80"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "moving" not in res.stderr and "\r" not in res.stderr
    assert res.stdout.startswith("plan: ")


def test_an_interrupted_move_still_shows_its_plan(pty_arm: Any, tmp_path: Path) -> None:
    """A real (not dry) move on an emulated arm, interrupted with SIGINT while it runs."""
    cfg_path = calibrated_copy(PLANAR2, tmp_path, latency_ms=50)
    cfg = config.load(cfg_path)
    port, wire = pty_arm(cfg)
    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "--config", str(cfg_path), "--port", port,
         "move-joints", "shoulder=60", "elbow=-90", "--duration", "4"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    assert proc.stdout is not None
    first = proc.stdout.readline()  # the plan arrives before the move ends
    assert first.startswith("plan: joint path"), first
    deadline = time.monotonic() + 30
    while not wire.goal_writes() and time.monotonic() < deadline:  # wait until it is moving
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    assert proc.stderr is not None
    out, err = first + proc.stdout.read(), proc.stderr.read()
    assert "interrupted after" in err and "holding" in err
    assert "arrived" not in out
    assert "  shoulder           0.00 ->    60.00 deg" in out
    assert "  elbow              0.00 ->   -90.00 deg" in out
    assert "4.00 s" in first
