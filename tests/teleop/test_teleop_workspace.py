"""Teleop at the workspace's edge: a leader that would take the follower into the floor or a
keep-out leaves the follower at its last pose inside, says so, and follows again once the leader
is back. The tip is checked from the follower's wire by FK (config only)."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from armctl.teleop.loop import Teleop
from tests.support.teleop import Hand, follower_goals, pair, so101

CYCLE = 0.004
# m: the table the base stands on (the shipped config's floor). On the URDF the base frame is
# on the table, and a floor above a frame that never moves is refused at load
# (``config.loader._check_workspace``), so the floor cannot be raised to meet the dip
Z_MIN = 0.0


def dip(t: float) -> np.ndarray:
    """The hand lowers the arm (on the SO-101's URDF, shoulder_lift positive lowers the tip:
    from the zero pose's 259 mm, 45 degrees take the jaw tip to the table, 55 degrees to about
    52 mm below it, the tip the lowest checked point all the way) and raises it again."""
    q = np.zeros(6)
    q[1] = math.radians(55.0) * math.sin(math.pi * min(t, 4.0) / 4.0)
    q[5] = math.radians(40)
    return q


def drive(tele: Teleop, clock: object, seconds: float) -> list[object]:
    seen: list[object] = []
    tele.on_status = seen.append
    tele.status_period = 0.0
    end = clock.now() + seconds  # type: ignore[attr-defined]
    while clock.now() < end:  # type: ignore[attr-defined]
        tele.cycle()
        clock.advance(CYCLE)  # type: ignore[attr-defined]
    return seen


def test_follower_stays_inside_a_workspace_floor() -> None:
    la, fa, clock = pair(follower_cfg=so101(f"[workspace]\nz_min_mm = {Z_MIN * 1000:g}\n"))
    with la, fa:
        t0 = [math.inf]  # the dip starts once the follower follows
        tele = Teleop(la, fa, leader_hook=Hand(la, lambda t: dip(max(0.0, t - t0[0]))))
        tele.prepare()
        t0[0] = clock.now()
        fa.bus.sim.clear_trace()
        seen = drive(tele, clock, 5.0)
        goals = follower_goals(fa)
        zs = [float(fa.tip(q)[2]) for _, q in goals]
        assert min(zs) >= Z_MIN - 0.001  # never into the floor (a tick of slack)
        assert min(zs) < Z_MIN + 0.005  # but right down to it: held at the edge
        holds = [s.workspace for s in seen if s.workspace]  # type: ignore[attr-defined]
        assert holds and "below the floor" in holds[0] and "leader's pose" in holds[0]
        assert tele.summary().saturated.get("workspace", 0) > 0
        # once the hand is back up (t > 4 s) the follower follows again, to where it is
        assert math.degrees(abs(goals[-1][1][1] - dip(4.0)[1])) < 0.5


@pytest.mark.skipif(importlib.util.find_spec("armctl.plan.workspace") is None,
                    reason="needs armctl.plan.workspace ([workspace] in configs, issue 11)")
def test_follower_stays_out_of_a_configured_keep_out() -> None:
    block = ('[workspace]\n[[workspace.keep_out]]\nname = "block"\nkind = "box"\n'
             "min_mm = [150, -300, -100]\nmax_mm = [500, 300, 90]\n")
    la, fa, clock = pair(follower_cfg=so101(block))
    with la, fa:
        t0 = [math.inf]
        tele = Teleop(la, fa, leader_hook=Hand(la, lambda t: dip(max(0.0, t - t0[0]))))
        tele.prepare()
        t0[0] = clock.now()
        fa.bus.sim.clear_trace()
        seen = drive(tele, clock, 5.0)
        for _, q in follower_goals(fa):
            fa.check_posture_workspace(q, "on the wire")  # type: ignore[attr-defined]
        assert any(s.workspace for s in seen)  # type: ignore[attr-defined]
