"""``armctl sim-bus --hand`` as a real process on a pseudo-terminal: a second armctl records the
arm through the tty (torque off, as by hand) and sees the scripted hand move every joint."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")


def test_record_over_a_pty_sees_the_scripted_hand(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "ARMCTL_LOCK_DIR": str(tmp_path)}
    cfg = ROOT / "config" / "planar-2link.toml"
    server = subprocess.Popen([sys.executable, "-m", "armctl", "--config", str(cfg), "sim-bus",
                               "--hand"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env)
    take = tmp_path / "take.csv"
    try:
        assert server.stdout is not None
        path = server.stdout.readline().strip()
        assert path.startswith("/dev/"), path
        rec = subprocess.run([sys.executable, "-m", "armctl", "--config", str(cfg), "--port",
                              path, "record", str(take), "--seconds", "4", "--hz", "20"],
                             capture_output=True, text=True, env=env, timeout=120)
        assert rec.returncode == 0, rec.stderr
    finally:
        server.send_signal(signal.SIGINT)
        try:
            _, err = server.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            raise
    assert "scripted hand" in err and "stopped" in err
    with take.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 10
    for joint in ("shoulder_deg", "elbow_deg"):
        values = [float(r[joint]) for r in rows]
        # the hand eases in over 3 s and then sweeps: each joint moves by degrees, not noise
        assert max(values) - min(values) > 2.0, (joint, values[:5], values[-5:])


def test_teleop_follows_the_scripted_leader_over_a_pty(tmp_path: Path) -> None:
    """The leader served by ``sim-bus --hand`` on a pty (to teleop, a real port), the follower
    simulated: the recorded take shows the leader moving and the follower going with it."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "ARMCTL_LOCK_DIR": str(tmp_path)}
    leader = ROOT / "config" / "planar-2link.toml"
    follower = tmp_path / "follower.toml"
    follower.write_text(leader.read_text().replace(
        'backend = "dynamixel"', 'backend = "sim"\nfamily = "dynamixel"', 1))
    server = subprocess.Popen([sys.executable, "-m", "armctl", "--config", str(leader),
                               "sim-bus", "--hand"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env)
    take = tmp_path / "take.csv"
    try:
        assert server.stdout is not None
        path = server.stdout.readline().strip()
        rec = subprocess.run([sys.executable, "-m", "armctl", "record", str(take), "--leader",
                              str(leader), "--follower", str(follower), "--leader-port", path,
                              "--seconds", "5"], capture_output=True, text=True, env=env,
                             timeout=120)
        assert rec.returncode == 0, rec.stderr
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            raise
    with take.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 10
    for joint in ("shoulder", "elbow"):
        lead = [float(r[f"leader_{joint}_deg"]) for r in rows]
        follow = [float(r[f"{joint}_deg"]) for r in rows]
        assert max(lead) - min(lead) > 2.0 and max(follow) - min(follow) > 2.0, joint
        # the follower goes with the leader: behind it by the follower's speed limit and the
        # loop's latency (more on a busy machine), so compared as a whole, not sample by sample
        assert float(np.corrcoef(lead, follow)[0, 1]) > 0.5, (joint, lead[::10], follow[::10])
