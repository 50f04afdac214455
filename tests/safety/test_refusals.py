"""Focused safety properties on the Python API, read from the simulated wire's trace.

* no jump on the first command: wherever the servos were left (by hand, at power-up), the first
  goal of a move is where they are;
* a servo resting outside its range, or moved since the plan was made, is refused with nothing
  written;
* bad numbers (non-finite durations, subnormal targets) are refused with an ``ArmError``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.errors import ArmError, JointLimitError, MotionError
from tests.support.wirecheck import audit_goals, goal_writes_since, joint_limits, writes_since

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = [ROOT / "config" / "planar-2link.toml", ROOT / "config" / "planar-3link.toml"]


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
@settings(max_examples=15, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_first_goal_is_where_the_servos_are(cfg_path: Path, data: st.DataObject) -> None:
    """Power-up or hand-moved positions anywhere in range: the first goal equals present."""
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        wire: Any = arm.bus.sim
        limits = joint_limits(arm.config)
        placed = {}
        for sid, lim in limits.items():
            ticks = data.draw(st.integers(lim.lo_ticks + 3, lim.hi_ticks - 3), label=lim.name)
            wire.servos[sid].set_raw_position(ticks)
            placed[sid] = ticks
        start = len(wire.trace)
        name = data.draw(st.sampled_from(arm.names), label="joint")
        try:
            delta = data.draw(st.floats(0.02, 0.5), label="delta")
            arm.jog(name, delta * data.draw(st.sampled_from([1, -1]), label="sign"))
        except JointLimitError:
            assert not writes_since(wire, start)
            return
        goals = goal_writes_since(wire, start)
        assert goals, "a jog that was not refused wrote no goal"
        assert goals[0][1] == placed  # the hold write: exactly where the servos were
        audit = audit_goals(wire, arm.config, [start])
        assert not audit.violations, audit.violations[:5]


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_servo_resting_outside_its_range_is_refused(cfg_path: Path) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        wire: Any = arm.bus.sim
        lim = joint_limits(arm.config)[1]
        wire.servos[1].set_raw_position(lim.hi_ticks + 40)  # turned by hand past its range
        start = len(wire.trace)
        with pytest.raises(JointLimitError, match="shoulder"):
            arm.jog("elbow", 0.1)
        with pytest.raises(JointLimitError, match="shoulder"):
            arm.home()
        assert not writes_since(wire, start)


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_plan_refused_when_the_arm_moved_since(cfg_path: Path) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        wire: Any = arm.bus.sim
        plan = arm.plan_jog("elbow", 0.3)
        wire.servos[2].turn_by_hand(300)  # ~26 deg, far more than one control step
        start = len(wire.trace)
        with pytest.raises(MotionError, match="elbow"):
            arm.execute(plan)
        assert not writes_since(wire, start)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=str)
@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_move_joints_non_finite_duration_is_refused(cfg_path: Path, bad: float) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        wire: Any = arm.bus.sim
        start = len(wire.trace)
        with pytest.raises(ArmError):
            arm.move_joints({"shoulder": 0.3}, duration=bad)
        assert not writes_since(wire, start)


@pytest.mark.parametrize("target", [(5e-324, 0.0), (0.0, 5e-324), (-5e-324, 1e-320)], ids=str)
@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_subnormal_target_is_refused_not_crashed(
    cfg_path: Path, target: tuple[float, float]
) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        wire: Any = arm.bus.sim
        start = len(wire.trace)
        with pytest.raises(ArmError):
            arm.move_to(list(target))
        assert not writes_since(wire, start)
