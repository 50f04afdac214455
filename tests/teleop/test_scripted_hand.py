"""The dry runs' scripted leader (``armctl.teleop.hand.ScriptedHand``) is the simulated bus's
one scripted hand (``armctl.bus.sim.hand``): what it does to the emulated leader is read back
from the servos, in ticks and through the arm's joints."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from armctl.arm.core import Arm
from armctl.bus.sim.hand import Hand, Span, leader_pose
from armctl.teleop.hand import ScriptedHand

ROOT = Path(__file__).resolve().parents[2]


def test_a_joint_of_the_other_sense_mirrors_the_motion_about_its_middle() -> None:
    up = Span(1, 1000, 3000, 2000)
    down = Span(1, 1000, 3000, 2000, sense=-1)
    for t in np.linspace(0.0, 20.0, 81):
        a, b = leader_pose([up], float(t))[1], leader_pose([down], float(t))[1]
        assert a - 2000 == pytest.approx(-(b - 2000), abs=1e-9)
        assert 1000 <= b <= 3000
    assert leader_pose([up], 4.0)[1] != pytest.approx(2000)  # it does move
    with pytest.raises(ValueError, match="sense"):
        Span(1, 1000, 3000, 2000, sense=0)


def test_the_hand_turns_a_held_servo_only_when_it_is_weak() -> None:
    with Arm.from_config(ROOT / "config" / "so101.toml", dry_run=True) as arm:
        wire = arm.bus.sim
        assert wire is not None
        ids = list(arm.joints.ids)
        arm.bus.set_torque(ids, False)
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))  # every servo holding
        before = {sid: wire.servo(sid).get("present_position") for sid in ids}
        hand = Hand(wire, [], weak=[ids[-1]])
        hand.place({sid: before[sid] + 50 for sid in ids})
        after = {sid: wire.servo(sid).get("present_position") for sid in ids}
        assert after[ids[-1]] == before[ids[-1]] + 50  # the weak one (a spring-back gripper)
        assert all(after[sid] == before[sid] for sid in ids[:-1])
        assert hand.skipped == set(ids[:-1])


def _leader_angles(cfg: Path, times: np.ndarray) -> np.ndarray:
    with Arm.from_config(cfg, dry_run=True) as arm:
        wire = arm.bus.sim
        assert wire is not None
        arm.bus.set_torque(list(arm.joints.ids), False)
        rest = arm.read_vector()
        hand = ScriptedHand(arm)
        rows = []
        for t in times:
            hand(float(t))
            rows.append(arm.read_vector())
        q = np.array(rows)
        np.testing.assert_allclose(q[0], rest, atol=1.5 * arm.joints.tick_step().max())
        lo, hi = arm.joints.lower, arm.joints.upper
        step = arm.joints.tick_step()
        assert (q >= lo - step).all() and (q <= hi + step).all()  # inside the usable range
        return q


def test_the_scripted_leader_moves_the_same_in_angle_whichever_way_its_ticks_count(
        tmp_path: Path) -> None:
    text = (ROOT / "config" / "so101.toml").read_text()
    flipped = re.sub(r"direction = 1\b", "direction = -1", text, count=3)
    assert flipped != text
    (tmp_path / "flipped.toml").write_text(flipped)
    times = 100.0 + np.arange(0.0, 12.0, 0.05)
    same = _leader_angles(ROOT / "config" / "so101.toml", times)
    other = _leader_angles(tmp_path / "flipped.toml", times)
    spread = same.max(axis=0) - same.min(axis=0)
    assert (spread > math.radians(10)).all()  # every joint is moved, not just held
    # each joint's motion, from where it started: the same to within about a tick
    np.testing.assert_allclose(other - other[0], same - same[0], atol=math.radians(0.3))
