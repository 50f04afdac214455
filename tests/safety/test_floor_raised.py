"""A floor above the base frame: a margin over the table (z = +5 mm) on an arm whose base frame
is on the table top. The planner checks the moving points (the links after the first moving
joint); the loader refuses only a floor that the first moving joint's origin (which never moves)
or the rest pose already violates, naming both numbers. Checked on the simulated wire, the jaw
tip by pinocchio's FK of the official SO-101 numbers (not armctl's own)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.errors import ConfigError, WorkspaceError
from armctl.plan.model import ArmModel
from tests.kinematics.urdf_support import PinFK, write_official
from tests.support.trust import SO101, error_lines, run, variant
from tests.support.wirecheck import goal_writes_since, writes_since

pytest.importorskip("pinocchio")
NAMES = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
FLOOR = ("[workspace]\nz_min_mm = 0", "[workspace]\nz_min_mm = {mm}")


def floor_at(tmp_path: Path, mm: float, name: str = "arm.toml") -> Path:
    return variant(tmp_path, SO101, (FLOOR[0], FLOOR[1].format(mm=mm)), name=name)


@pytest.fixture(scope="module")
def pin(tmp_path_factory: pytest.TempPathFactory) -> PinFK:
    return PinFK(write_official(tmp_path_factory.mktemp("official")))


def jaw_tip(pin: PinFK, arm: Arm, ticks: dict[int, int]) -> np.ndarray:
    """The official jaw tip at a goal written on the wire (ticks -> the URDF's angles)."""
    q = []
    for n in NAMES:
        j = arm.config.joint(n)
        q.append(j.direction * (ticks[j.servo_id] - j.zero_ticks) * 2 * math.pi / 4096)
    return pin.frame(NAMES, q, "gripperframe")


def low_pose(floor_m: float) -> np.ndarray:
    """A posture (chain angles) whose jaw tip is between the table and ``floor_m``, every other
    checked point above ``floor_m``: only the raised floor can refuse it."""
    model = ArmModel.from_config(config.load(SO101))
    kin = model.kinematics
    rng = np.random.default_rng(17)
    lim = kin.limits
    for _ in range(20000):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        q[0] = 0.0
        frames = kin.fk(q, all_joints=True)
        if 0.0005 < frames[-1][2] < floor_m - 0.0005 and min(p[2] for p in frames[2:-1]) > \
                floor_m + 0.01 and frames[-1][0] > 0.12:
            return np.asarray(q)
    raise AssertionError("no such posture found")


def test_a_floor_above_the_base_frame_loads_and_guards_the_real_jaw(
        tmp_path: Path, pin: PinFK) -> None:
    cfg = floor_at(tmp_path, 5)
    q = low_pose(0.005)
    targets = {n: float(v) for n, v in zip(NAMES, q, strict=True)}
    with Arm.from_config(cfg, dry_run=True) as arm:
        wire: Any = arm.bus.sim
        start = len(wire.trace)
        with pytest.raises(WorkspaceError, match=r"below the floor \(z = 5 mm\)"):
            arm.move_joints(targets)
        assert not writes_since(wire, start)  # refused before the first byte
        # above the raised floor: it goes, and the real jaw ends where it was sent
        arm.move_to([0.2, 0.0, 0.008])
        goals = goal_writes_since(wire, start)
        assert goals
        tip = jaw_tip(pin, arm, goals[-1][1])
        assert np.linalg.norm(tip - [0.2, 0.0, 0.008]) < 0.5e-3
        assert tip[2] > 0.005
        start = len(wire.trace)
        with pytest.raises(WorkspaceError, match=r"below the floor \(z = 5 mm\)"):
            arm.move_to([0.2, 0.0, 0.003])  # above the table, below the margin
        assert not writes_since(wire, start)
    # the same pose with the floor on the table is allowed: the raised floor refused it
    with Arm.from_config(floor_at(tmp_path, 0, "table.toml"), dry_run=True) as arm:
        wire = arm.bus.sim
        start = len(wire.trace)
        arm.move_joints(targets)
        goals = goal_writes_since(wire, start)
        tip = jaw_tip(pin, arm, goals[-1][1])
        assert 0.0 < tip[2] < 0.005  # the official jaw tip: above the table, below the margin


def test_a_floor_above_the_pan_joint_is_refused_naming_both(tmp_path: Path) -> None:
    cfg = floor_at(tmp_path, 100)
    res = run("--config", str(cfg), "--dry-run", "move-to-xy", "200", "0", "--z", "150")
    assert res.exit_code == 3
    lines = error_lines(res)
    assert len(lines) == 1, res.stderr
    assert "joint 'shoulder_pan'" in lines[0] and "94.9) mm" in lines[0]
    assert "below the floor (z = 100 mm)" in lines[0] and "never moves" in lines[0]
    assert "Traceback" not in res.output


def test_a_floor_above_the_rest_pose_is_refused_naming_both(tmp_path: Path) -> None:
    cfg = floor_at(tmp_path, 20)
    with pytest.raises(ConfigError, match=r"rest pose is outside the workspace: the tip would go "
                                          r"to \(39\.1, -0\.4, 12\.7\) mm, 7\.3 mm below the "
                                          r"floor \(z = 20 mm\)"):
        ArmModel.from_config(config.load(cfg))
    res = run("--config", str(cfg), "--dry-run", "move-to-xy", "200", "0", "--z", "150")
    assert res.exit_code == 3 and len(error_lines(res)) == 1, res.output
