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


def test_calibration_over_a_pty_with_the_sim_bus_hand(tmp_path: Path) -> None:
    """The whole calibration as on a real arm: the SDK on a pty, the servos behind it
    emulated by ``sim-bus --hand``, whose hand is told over its socket what a person would do
    at each prompt. What is saved (to --output only) is what the hand did."""
    from armctl.config import loader as config

    env = {**os.environ, "PYTHONPATH": str(ROOT), "ARMCTL_LOCK_DIR": str(tmp_path)}
    cfg = tmp_path / "so101.toml"
    cfg.write_text((ROOT / "config" / "so101.toml").read_text())
    before = cfg.read_bytes()
    out = tmp_path / "calibrated.toml"
    server = subprocess.Popen([sys.executable, "-m", "armctl", "--config", str(cfg), "sim-bus",
                               "--hand"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env)
    try:
        assert server.stdout is not None and server.stderr is not None
        path = server.stdout.readline().strip()
        while not (line := server.stderr.readline()).startswith("hand: "):
            assert line, "sim-bus --hand ended before naming its hand socket"
        sock = line.split()[1]
        res = subprocess.run([sys.executable, "-m", "armctl", "--config", str(cfg), "--port",
                              path, "calibrate", "--hand-at", sock, "--output", str(out)],
                             capture_output=True, text=True, env=env, timeout=180)
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            raise
    assert cfg.read_bytes() == before  # the arm's own config: untouched
    nominal, done = config.load(cfg), config.load(out)
    assert not done.needs_calibration
    for a, b in zip(nominal.joints, done.joints, strict=True):
        assert b.direction == a.direction, a.name
        assert abs(b.min_rad - a.min_rad) < 0.01 and abs(b.max_rad - a.max_rad) < 0.01, a.name


def test_the_hand_socket_refuses_what_a_hand_cannot_do(tmp_path: Path) -> None:
    from armctl.bus import create_bus
    from armctl.bus.sim.hand import Hand, Span
    from armctl.bus.sim.hand_remote import HandServer, RemoteHand
    from armctl.errors import BusError

    bus = create_bus("sim", family="feetech", servos={1: "sts3215"})
    spans = [Span(1, 1000, 3000, 2048)]
    server = HandServer(Hand(bus.sim, spans), str(tmp_path / "hand.sock"))
    server.start()
    remote = RemoteHand(server.path, spans)
    try:
        remote.place({1: 2100})
        assert bus.sim.servo(1).get("present_position") == 2100
        with pytest.raises(BusError, match="no servo"):
            remote.nudge(9, 10)
        bus.sim.servo(1).set("torque_enable", 1)
        with pytest.raises(BusError, match="torque is on"):
            remote.nudge(1, 100)
        assert server.pause.is_set()  # the leader motion holds while a client talks
    finally:
        remote.close()
        server.stop()
    with pytest.raises(BusError, match="cannot reach the scripted hand"):
        RemoteHand(str(tmp_path / "hand.sock"), spans)
