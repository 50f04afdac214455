"""A grasp in progress stops at its step hook, as a move does (issue 24, follow-up).

``Arm.on_step`` is called once a control step of a grasp, after the jaw's read-back; a
``KeyboardInterrupt`` from it (Ctrl-C, a view's Stop, a served arm's Stop) ends the close there:
the jaw's goal becomes where it was just read, and no later goal is written. On the simulated
bus in virtual time, with the gripper closing at 10 deg/s (8 s for its 80 deg travel), the goals
on the wire say what happened."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.clock import VirtualClock
from armctl.errors import MoveInterrupted
from tests.support.teleop import so101

SLOW = "[gripper]\nspeed_deg_s = 10\n"


def gripper_goals(arm: Any) -> list[int]:
    sid = arm.config.gripper.servo_id
    return [g[sid] for _, g in arm.bus.sim.goal_writes() if sid in g]


@given(stop_at=st.integers(1, 200))
@settings(max_examples=10, deadline=None)
def test_a_stop_mid_close_holds_where_the_jaw_is(stop_at: int) -> None:
    with Arm.from_config(so101(SLOW), clock=VirtualClock()) as arm:
        g = arm.config.gripper
        gi = arm.names.index(g.name)
        sid = g.servo_id
        arm.gripper(1.0)
        standing = arm.read_vector()
        wire = arm.bus.sim
        wire.record_trace = True
        wire.clear_trace()
        seen: list[tuple[int, np.ndarray]] = []

        def hook(k: int, q: np.ndarray) -> None:
            seen.append((k, q.copy()))
            if k == stop_at:
                raise KeyboardInterrupt

        arm.on_step = hook
        try:
            with pytest.raises(MoveInterrupted, match="grasp interrupted; the gripper is "
                                                      "holding at"):
                arm.grasp()
        finally:
            arm.on_step = None
        goals = gripper_goals(arm)
        # torque on holding where it is, one goal per step up to the stop, then the hold:
        # nothing after it
        assert [k for k, _ in seen] == list(range(1, stop_at + 1))
        assert len(goals) == 1 + stop_at + 1
        closing = int(np.sign(g.closed_rad - g.open_rad))
        held = goals[-1]
        # the hold is where the jaw was read at the stop: never past the last goal toward
        # closed (no continuing), never back toward open beyond where it was (no lunge)
        last_read = wire.servos[sid].peek("present_position")
        assert closing * (held - goals[-2]) <= 0
        assert abs(held - last_read) <= 2
        # the hook got the grasp's goals: the jaw's goal, the other joints where they stood
        _, q = seen[-1]
        others = [i for i in range(len(q)) if i != gi]
        assert np.allclose(q[others], standing[others], atol=1e-9)
        assert int(arm.joints.to_ticks(q)[gi]) == goals[-2]
        # it holds: time passes, no goal is written, the jaw stays
        arm.hold(0.5)
        assert gripper_goals(arm) == goals
        assert abs(int(wire.servos[sid].peek("present_position")) - held) <= 2
        # short of closed: 10 deg/s for stop_at steps of 20 ms
        left = abs(math.degrees(g.closed_rad - arm.joints.to_angles(
            [held if i == gi else 2048 for i in range(len(q))])[gi]))
        assert left >= 80 - 10 * stop_at * arm.dt - 1
