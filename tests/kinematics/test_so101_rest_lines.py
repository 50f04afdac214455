"""Straight-line moves from the SO-101's rest pose, which is on three stops (shoulder_lift,
elbow_flex and wrist_flex each at the end of its usable range): the linear tool-pitch schedule
would ask the wrist a fraction of a degree past its stop in the first millimetres, and the
move was refused with "try --path joint". The planner now holds the pitch next to the limit
there. Checked on the simulated wire: every goal inside the ranges, the tip on the line, and the
official jaw tip (pinocchio on the official numbers) at the target."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.arm.core import Arm
from tests.kinematics.urdf_support import PinFK, write_official
from tests.support.trust import SO101, run
from tests.support.wirecheck import goal_writes_since

pytest.importorskip("pinocchio")
NAMES = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
# each refused from rest before (the line's first samples needed wrist_flex at 94.2 deg)
TARGETS = [(0.15, 0.10, 0.08), (0.10, 0.15, 0.05), (0.05, 0.20, 0.10), (0.15, 0.0, 0.20),
           (0.0, 0.20, 0.05), (0.20, 0.0, 0.10)]


@pytest.fixture(scope="module")
def pin(tmp_path_factory: pytest.TempPathFactory) -> PinFK:
    return PinFK(write_official(tmp_path_factory.mktemp("official")))


def _angles(arm: Arm, ticks: dict[int, int]) -> list[float]:
    out = []
    for n in NAMES:
        j = arm.config.joint(n)
        out.append(j.direction * (ticks[j.servo_id] - j.zero_ticks) * 2 * math.pi / 4096)
    return out


@pytest.mark.parametrize("target", TARGETS, ids=lambda t: "x".join(f"{v * 1000:g}" for v in t))
def test_a_line_from_rest_reaches_the_target(target: tuple[float, float, float],
                                             pin: PinFK) -> None:
    with Arm.from_config(SO101, dry_run=True) as arm:
        wire: Any = arm.bus.sim
        rest = np.array([arm.config.motion.rest_pose[n] for n in arm.names])
        assert np.allclose(arm.read_vector(), rest, atol=0.002)  # the premise: at rest
        plan = arm.plan_move_to(target)
        assert plan.kind == "line"
        # the tip on the straight line all the way (not a joint-space detour)
        p0, p1 = plan.path.tips[0], np.asarray(target)
        d = p1 - p0
        off = [np.linalg.norm(np.cross(t - p0, d)) / np.linalg.norm(d) for t in plan.path.tips]
        assert max(off) < 1e-3
        start = len(wire.trace)
        arm.execute(plan)
        goals = goal_writes_since(wire, start)
        assert goals
        for _, g in goals:  # every goal written inside every joint's range
            for n in NAMES:
                j = arm.config.joint(n)
                a = j.direction * (g[j.servo_id] - j.zero_ticks) * 2 * math.pi / 4096
                assert j.min_rad - 1e-9 <= a <= j.max_rad + 1e-9, (n, math.degrees(a))
        tip = pin.frame(NAMES, _angles(arm, goals[-1][1]), "gripperframe")
        assert np.linalg.norm(tip - p1) < 0.5e-3


def test_the_cli_line_from_rest_is_not_refused() -> None:
    res = run("--config", str(Path(SO101)), "--dry-run", "move-to-xy", "150", "100", "--z", "80")
    assert res.exit_code == 0, res.output
    assert "plan: line path" in res.stdout
