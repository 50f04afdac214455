"""The arm on the simulated bus, through the real backend code: where the goals that reached the
wire put the tip (mapped back through the config and forward kinematics, not the planner's own
numbers), that every goal stayed in range, and that refused commands wrote nothing."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.arm.core import Arm
from armctl.errors import (
    JointLimitError,
    KinematicsError,
    MotionError,
    MoveInterrupted,
    UnreachableError,
)
from tests.support.arm import (
    PLANAR_CONFIGS,
    assert_all_goals_in_range,
    goal_writes,
    tip_from_wire,
    torque_writes,
)


@pytest.mark.parametrize("cfg_path", PLANAR_CONFIGS, ids=lambda p: p.stem)
@pytest.mark.parametrize("target_mm", [(150.0, 80.0), (100.0, -80.0), (60.0, 120.0)])
def test_move_to_puts_the_tip_on_target(cfg_path: Path, target_mm: tuple[float, float]) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        result = arm.move_to(np.array(target_mm) / 1000.0)
        assert result.arrived
        writes = goal_writes(arm)
        assert len(writes) > 5  # a path, not a jump
        last = writes[-1][1]
        tip = tip_from_wire(cfg_path, last)
        assert np.linalg.norm(tip * 1000 - np.array(target_mm)) < 1.0
        # the servos themselves got there too (present position, read back)
        final_tip = arm.tip(arm.read_vector())
        assert np.linalg.norm(final_tip * 1000 - np.array(target_mm)) < 1.5
        assert_all_goals_in_range(arm)


@pytest.mark.parametrize("cfg_path", PLANAR_CONFIGS, ids=lambda p: p.stem)
def test_line_path_is_straight_on_the_wire(cfg_path: Path) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        arm.move_to([0.15, 0.05])
        arm.bus.sim.clear_trace()  # type: ignore[attr-defined]
        start = arm.tip()
        arm.move_to([0.12, -0.06])
        end = np.array([0.12, -0.06])
        d = (end - start) / np.linalg.norm(end - start)
        for _, goals in goal_writes(arm):
            tip = tip_from_wire(cfg_path, goals)
            off_line = abs(d[0] * (tip - start)[1] - d[1] * (tip - start)[0])
            assert off_line < 1.5e-3  # within ~a tick's worth of tip error


@pytest.mark.parametrize("cfg_path", PLANAR_CONFIGS, ids=lambda p: p.stem)
def test_steps_respect_the_cap_and_speed(cfg_path: Path) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        arm.move_to([0.1, 0.12])
        cap = arm.config.motion.max_step
        prev: dict[int, int] | None = None
        for _, goals in goal_writes(arm):
            if prev is not None:
                for sid, t in goals.items():
                    j = next(j for j in arm.config.joints if j.servo_id == sid)
                    step = abs(t - prev[sid]) / (4096 / (2 * math.pi))
                    assert step <= cap + 1e-9, (j.name, step)
            prev = goals


@pytest.mark.parametrize("cfg_path", PLANAR_CONFIGS, ids=lambda p: p.stem)
def test_jog_moves_one_joint_by_the_asked_amount(cfg_path: Path) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        before = arm.read_vector()
        arm.jog("elbow", math.radians(10))
        after = arm.read_vector()
        delta = np.degrees(after - before)
        i = arm.names.index("elbow")
        assert delta[i] == pytest.approx(10, abs=0.2)
        others = np.delete(delta, i)
        assert np.all(np.abs(others) < 0.2)
        last = goal_writes(arm)[-1][1]
        sid = arm.config.joint("elbow").servo_id
        assert last[sid] == 2048 + round(4096 * 10 / 360)


@pytest.mark.parametrize("cfg_path", PLANAR_CONFIGS, ids=lambda p: p.stem)
@pytest.mark.parametrize(
    ("command", "error"),
    [
        (lambda a: a.move_to([5.0, 5.0]), UnreachableError),
        (lambda a: a.move_to([float("nan"), 0.1]), UnreachableError),
        (lambda a: a.move_to([0.0, 0.0]), KinematicsError),  # dead zone (2-link) or limits
        (lambda a: a.jog("shoulder", math.radians(120)), JointLimitError),
        (lambda a: a.move_joints({"elbow": math.radians(-170)}), JointLimitError),
        (lambda a: a.move_to([0.15, 0.05], duration=0.01), MotionError),
    ],
)
def test_refused_commands_write_nothing(cfg_path: Path, command: Any, error: type) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        arm.bus.sim.clear_trace()  # type: ignore[attr-defined]
        with pytest.raises(error):
            command(arm)
        assert goal_writes(arm) == []
        assert torque_writes(arm) == []


def test_target_behind_the_limits_names_the_joint() -> None:
    # shoulder is limited to +-90 deg: a point straight behind the base needs more
    with Arm.from_config(PLANAR_CONFIGS[0], dry_run=True) as arm, \
            pytest.raises(JointLimitError) as info:
        arm.move_to([-0.15, -0.01])
    assert "shoulder" in str(info.value) or "elbow" in str(info.value)


def test_ctrl_c_mid_move_leaves_the_arm_holding() -> None:
    with Arm.from_config(PLANAR_CONFIGS[0], dry_run=True) as arm:
        def interrupt(k: int, q: np.ndarray) -> None:
            if k == 10:
                raise KeyboardInterrupt

        arm.on_step = interrupt
        with pytest.raises(MoveInterrupted):
            arm.move_to([0.05, 0.15])
        writes = goal_writes(arm)
        hold = writes[-1][1]
        present = arm.bus.read_positions(list(arm.joints.ids))
        # the last goal is where the servos are (within a tick of rounding), not the target
        assert all(abs(hold[s] - present[s]) <= 1 for s in hold)
        tip = arm.tip(arm.read_vector())
        assert np.linalg.norm(tip - np.array([0.05, 0.15])) > 0.01
        # torque is still on: holding, not limp
        assert all(arm.bus.read(s, "torque_enable") == 1 for s in arm.joints.ids)
        n = len(goal_writes(arm))
        arm.bus.sim.clock.advance(1.0)  # type: ignore[attr-defined]
        assert len(goal_writes(arm)) == n  # nothing more is commanded


def test_move_starts_from_where_the_servos_are() -> None:
    with Arm.from_config(PLANAR_CONFIGS[0], dry_run=True) as arm:
        wire: Any = arm.bus.sim  # type: ignore[attr-defined]
        wire.servos[1].set_raw_position(2048 + 300)  # someone turned the shoulder by hand
        arm.move_to([0.15, 0.08])
        first = goal_writes(arm)[0][1]
        assert abs(first[1] - (2048 + 300)) <= 1  # first goal = present, no jump


def test_elbow_choice_is_honoured() -> None:
    with Arm.from_config(PLANAR_CONFIGS[0], dry_run=True) as arm:
        arm.move_to([0.15, 0.08], elbow="up")
        up = arm.read_joints()["elbow"]
        arm.move_to([0.15, 0.08], elbow="down")
        down = arm.read_joints()["elbow"]
        assert np.sign(up) != np.sign(down)
        tip = arm.tip()
        assert np.linalg.norm(tip - np.array([0.15, 0.08])) < 1.5e-3


def test_yaw_arm_line_is_straight_on_the_wire() -> None:
    so101 = PLANAR_CONFIGS[0].parent / "so101.toml"
    with Arm.from_config(so101, dry_run=True) as arm:
        # out of the folded rest pose in joint space (a straight line from rest would keep the
        # rest's tool pitch, which the real arm's elbow stop does not allow there)
        arm.move_to([0.22, 0.0, 0.15], path="joint")
        arm.bus.sim.clear_trace()  # type: ignore[attr-defined]
        start = arm.tip()
        # (0.18, 0.08, 0.08) would swing the upper arm down into the base column, which the
        # config's [workspace] refuses; this end keeps the same kind of line clear of it
        end = np.array([0.20, 0.08, 0.10])
        arm.move_to(end)
        d = (end - start) / np.linalg.norm(end - start)
        writes = goal_writes(arm)
        assert len(writes) > 10
        for _, goals in writes:
            tip = tip_from_wire(so101, goals)
            off_line = np.linalg.norm(np.cross(tip - start, d))
            assert off_line < 1.5e-3
        assert np.linalg.norm(tip_from_wire(so101, writes[-1][1]) - end) < 1e-3
