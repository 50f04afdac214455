"""Teleop across three processes' worth of sessions: the leader served, the follower served
(both here, their simulated wires watched), ``armctl teleop --leader-remote --follower-remote``
in a process of its own. The follower tracks the leader moved by hand, and saturates at its
range edge as local teleop does."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from typing import Any

import pytest

from tests.remote.conftest import ROOT, env


def _hand(served: Any, joint: str, deg: float) -> None:
    """Turn the leader's joint by ``deg`` by hand (its torque is off), on its simulated wire."""
    arm = served.arm
    i = arm.names.index(joint)
    ticks = math.radians(deg) * float(arm.joints.scale[i]) * float(arm.joints.sign[i])
    arm.bus.sim.servos[arm.joints.ids[i]].turn_by_hand(ticks)


def _leader_angle(served: Any, joint: str) -> float:
    """Where the leader's horn is, from its emulated servo (not through the served bus, which
    the server's loop owns)."""
    arm = served.arm
    ticks = [int(arm.bus.sim.servos[sid].peek("present_position")) for sid in arm.joints.ids]
    return float(arm.joints.to_angles(ticks)[arm.names.index(joint)])


def test_a_served_follower_tracks_a_served_leader(serve_arm: Any) -> None:
    leader = serve_arm(name="lab/leader")
    follower = serve_arm(name="lab/arm1")
    e = env(f"{leader.endpoint},{follower.endpoint}")
    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "teleop", "--leader-remote", "lab/leader",
         "--follower-remote", "lab/arm1", "--seconds", "25"], env=e, cwd=ROOT, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()
        assert "teleop lab/leader -> lab/arm1" in line, line + proc.stderr.read()
        time.sleep(0.5)
        assert not any(leader.arm.bus.sim.servos[sid].torque_on for sid in leader.arm.joints.ids)
        for _ in range(20):  # 20 deg over a second, by hand
            _hand(leader, "shoulder_pan", 1.0)
            time.sleep(0.05)
        want = _leader_angle(leader, "shoulder_pan")
        deadline = time.monotonic() + 5
        while abs(follower.goal_angles()[0] - want) > math.radians(1.0):
            assert time.monotonic() < deadline, (follower.goal_angles()[0], want)
            time.sleep(0.05)
        # beyond the follower's range: held at its edge, never past it
        hi = float(follower.arm.joints.upper[0])
        _hand(leader, "shoulder_pan", math.degrees(hi - want) + 15)
        deadline = time.monotonic() + 15  # ~90 deg at <= 60 deg/s, on a loaded machine
        while abs(follower.goal_angles()[0] - hi) > math.radians(0.5):
            assert time.monotonic() < deadline, (follower.goal_angles()[0], hi)
            assert follower.goal_angles()[0] <= hi + 1e-9
            time.sleep(0.05)
        time.sleep(0.5)
        assert follower.goal_angles()[0] == pytest.approx(hi, abs=math.radians(0.5))
        proc.send_signal(signal.SIGINT)  # Ctrl-C: teleop stops, the follower holds
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 130 and "interrupted" in err, err
        held = follower.goal_ticks()
        time.sleep(0.5)
        assert follower.goal_ticks() == held
    finally:
        proc.kill()
        proc.wait()


def test_a_leader_that_goes_away_leaves_the_follower_holding(serve_arm: Any) -> None:
    leader = serve_arm(name="lab/leader")
    follower = serve_arm(name="lab/arm1")
    e = env(f"{leader.endpoint},{follower.endpoint}")
    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "teleop", "--leader-remote", "lab/leader",
         "--follower-remote", "lab/arm1", "--seconds", "20"], env=e, cwd=ROOT, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert proc.stderr is not None
        assert "teleop lab/leader -> lab/arm1" in proc.stderr.readline()
        for _ in range(10):
            _hand(leader, "shoulder_pan", 1.0)
            time.sleep(0.05)
        want = _leader_angle(leader, "shoulder_pan")
        deadline = time.monotonic() + 5
        while abs(follower.goal_angles()[0] - want) > math.radians(1.0):
            assert time.monotonic() < deadline
            time.sleep(0.05)
        leader.server.close()  # the leader's server goes away
        _, err = proc.communicate(timeout=20)
        assert proc.returncode == 6 and "lab/leader" in err, err
        held = follower.goal_ticks()
        time.sleep(0.5)
        assert follower.goal_ticks() == held
        assert follower.server.lease.holder() is None  # the teleop released (or lost) it
    finally:
        proc.kill()
        proc.wait()
