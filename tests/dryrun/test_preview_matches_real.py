"""The dry run previews the real move: run against an arm that was jogged away from zero, it
reads that pose through the read-only bus (not one write packet reaches the arm) and reports the
very goals, path, posture and duration that a real run, right after, writes.

The "real" arm is an emulated one on a pseudo-terminal, opened with ``--port`` like a USB
adapter; its packet trace is what reached the port.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from armctl.arm.connect import make_bus, read_start
from armctl.arm.core import Arm
from armctl.bus.readonly import READ_INSTRUCTIONS
from armctl.config import loader as config
from tests.support.dryrun import ROOT, calibrated_copy

# (config, joint moved away from zero and by how much in degrees, the move to preview)
CASES = [
    ("planar-2link.toml", "elbow", 30, ["move-to-xy", "150", "80"]),
    # the case: after `jog elbow_flex 10` the old preview took another posture (the
    # SO-101's elbow now rests on its upper stop, the URDF's convention: jogged off it)
    ("so101.toml", "elbow_flex", -10, ["move-to-xy", "200", "50", "--z", "100"]),
]
API_CASES = [("planar-2link.toml", {"shoulder": 12, "elbow": 25}, [0.15, 0.08]),
             ("planar-3link.toml", {"elbow": -40, "wrist": 25}, [0.1, -0.08]),
             ("so101.toml", {"shoulder_pan": -8, "elbow_flex": -10}, [0.2, 0.05, 0.1])]


def turn(wire: Any, cfg: config.ArmConfig, joint: str, degrees: float) -> None:
    """Move one joint of the emulated arm, as a hand or an earlier command would have."""
    j = cfg.joint(joint)
    servo = wire.servos[j.servo_id]
    tpt = j.ticks_per_turn or servo.model.ticks_per_turn
    servo.set("present_position",
              servo.get("present_position") + round(j.direction * degrees * tpt / 360))


def invoke(*args: str) -> subprocess.CompletedProcess[str]:
    """armctl as its own process (the emulated arm's server thread then has this one to itself,
    as a real arm's firmware would)."""
    res = subprocess.run([sys.executable, "-m", "armctl", *args], capture_output=True, text=True,
                         timeout=120, env=os.environ.copy())
    assert res.returncode == 0, res.stderr
    return res


@pytest.mark.parametrize(("name", "joint", "degrees", "move"), CASES,
                         ids=[c[0] for c in CASES])
def test_dry_run_from_the_real_pose_writes_what_the_real_run_writes(
    name: str, joint: str, degrees: float, move: list[str], tmp_path: Path, pty_arm: Any,
) -> None:
    cfg_path = calibrated_copy(ROOT / "config" / name, tmp_path, latency_ms=50)
    cfg = config.load(cfg_path)
    port, wire = pty_arm(cfg)
    base = ["--config", str(cfg_path), "--port", port]
    turn(wire, cfg, joint, degrees)  # the arm is away from zero
    present = {i: s.get("present_position") for i, s in wire.servos.items()}

    wire.clear_trace()
    memory = {i: bytes(s.memory) for i, s in wire.servos.items()}
    dry = invoke(*base, "--dry-run", "--json", *move)
    # nothing but pings and reads reached the port; no servo changed
    sent = {i.instruction for i in wire.instructions()}
    assert sent <= READ_INSTRUCTIONS and "ping" in sent, sent
    assert {i: bytes(s.memory) for i, s in wire.servos.items()} == memory
    report = json.loads(dry.stdout.strip().splitlines()[-1])
    assert report["dry_run_start"]["from"] == "port"
    assert report["dry_run_start"]["ticks"] == {str(k): v for k, v in present.items()}
    assert "read-only" in dry.stderr and port in dry.stderr

    wire.clear_trace()
    real = invoke(*base, "--json", *move)
    real_goals = [g for _, g in wire.goal_writes()]
    real_report = json.loads(real.stdout.strip().splitlines()[-1])
    # the same final goals, path, posture and duration
    assert real_goals[-1] == {v["servo_id"]: v["goal_ticks"] for v in report["joints"].values()}
    assert len(real_goals) == report["steps"] + 1  # the hold as torque goes on, then the path
    for key in ("path", "steps", "duration_s", "posture", "joints"):
        assert real_report[key] == report[key], key


@pytest.mark.parametrize(("name", "moved", "target"), API_CASES,
                         ids=[c[0] for c in API_CASES])
def test_the_preview_streams_the_real_runs_packets(
    name: str, moved: dict[str, float], target: list[float], tmp_path: Path
) -> None:
    """Through the Python API, with a bus on an emulated arm as the real port: the preview's
    goal writes are the real run's, packet for packet, from the hold to the last goal."""
    cfg = config.load(calibrated_copy(ROOT / "config" / name, tmp_path))
    real_bus = make_bus(cfg, simulate=True)
    wire = real_bus.sim
    for joint, degrees in moved.items():  # an arm moved by hand, not at zero
        turn(wire, cfg, joint, degrees)
    start = read_start(cfg, bus=real_bus)
    with Arm.from_config(cfg, dry_run=True, start=start) as preview:
        planned = preview.move_to(target).plan
    preview_goals = [g for _, g in preview.bus.sim.goal_writes()]
    wire.clear_trace()
    with Arm(cfg, real_bus) as arm:
        result = arm.move_to(target)
    assert [g for _, g in wire.goal_writes()] == preview_goals
    assert result.plan.goal_ticks == planned.goal_ticks
    assert result.plan.path.duration == planned.path.duration
