"""Range edges: moves keep a margin inside the recorded end stops; a joint resting a hair outside
its usable range does not block moves of the others and may be moved back in, never further out;
a joint far outside its range (or the encoder) is refused before any planning; every message
prints its numbers with the precision that shows the difference."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.errors import JointLimitError
from armctl.plan.joints import Joint, JointMap
from tests.support.trust import PLANAR2, error_lines, run, sim_copy, writes

TICKS_PER_DEG = 4096 / 360


def planar(tmp_path: Path, *edits: tuple[str, str]) -> Path:
    return sim_copy(tmp_path, PLANAR2, *edits)


def test_moves_keep_the_margin_inside_the_recorded_stops(tmp_path: Path) -> None:
    p = planar(tmp_path)
    res = run("--config", str(p), "move-joints", "shoulder=90")
    assert res.exit_code == 4, res.output
    (line,) = error_lines(res)
    assert "90.0 deg" in line and "-89.0..89.0" in line and "1 deg margin" in line
    assert run("--config", str(p), "move-joints", "shoulder=89").exit_code == 0


def test_margin_is_configurable_per_arm_and_per_joint(tmp_path: Path) -> None:
    none = planar(tmp_path, ("range_margin_deg = 1", "range_margin_deg = 0"))
    assert run("--config", str(none), "move-joints", "shoulder=90").exit_code == 0
    wide = sim_copy(tmp_path, PLANAR2, ("min_deg = -90\nmax_deg = 90",
                                        "min_deg = -90\nmax_deg = 90\nrange_margin_deg = 5"))
    cfg = config.load(wide)
    assert math.degrees(cfg.joint("shoulder").hi_rad) == pytest.approx(85.0)
    assert math.degrees(cfg.joint("elbow").hi_rad) == pytest.approx(149.0)
    assert run("--config", str(wide), "move-joints", "shoulder=86").exit_code == 4


def test_a_margin_that_leaves_no_range_is_a_config_error(tmp_path: Path) -> None:
    bad = planar(tmp_path, ("range_margin_deg = 1", "range_margin_deg = 11"))
    res = run("--config", str(bad), "pose")
    assert res.exit_code == 3 and "range_margin_deg" in error_lines(res)[0]


def _arm_with_shoulder_at(tmp_path: Path, deg: float) -> Arm:
    arm = Arm.from_config(config.load(planar(tmp_path)))
    arm.open()
    arm.bus.sim.servos[1].set("present_position", 2048 + round(deg * TICKS_PER_DEG))
    arm.bus.sim.clear_trace()
    return arm


@pytest.mark.parametrize("rest_deg", [89.6, 90.0 + 1 / TICKS_PER_DEG],
                         ids=["inside-the-margin", "a-tick-past-the-stop"])
def test_a_joint_a_hair_outside_does_not_block_the_others(tmp_path: Path,
                                                          rest_deg: float) -> None:
    arm = _arm_with_shoulder_at(tmp_path, rest_deg)
    try:
        present = arm.bus.read_positions([1])[1]
        arm.move_joints({"elbow": math.radians(30)})
        goals = arm.bus.sim.goal_writes()
        assert goals
        assert {g[1] for _, g in goals} == {present}  # the shoulder held exactly where it is
        assert abs(goals[-1][1][2] - (2048 + round(30 * TICKS_PER_DEG))) <= 1
        # a line move of the tip works too
        arm.bus.sim.clear_trace()
        arm.jog("elbow", math.radians(-5))
        # further out is refused; back in is allowed
        with pytest.raises(JointLimitError):
            arm.plan_move_joints({"shoulder": math.radians(rest_deg + 0.5)})
        arm.move_joints({"shoulder": math.radians(80)})
        assert abs(arm.bus.sim.goal_writes()[-1][1][1] - (2048 + round(80 * TICKS_PER_DEG))) <= 1
    finally:
        arm.close()


@pytest.mark.parametrize("cmd", [("move-joints", "elbow=30"), ("jog", "elbow", "5"),
                                 ("move-to-xy", "150", "80"), ("home",)],
                         ids=lambda c: c[0])
def test_far_outside_is_refused_before_planning(tmp_path: Path, cmd: tuple[str, ...],
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """The shoulder turned by hand to 105 deg on a -90..90 range: every move is refused naming
    it (not an IK failure from a posture that cannot exist), nothing written."""
    import armctl.arm.connect as connect

    real = connect.make_bus
    made: list[Any] = []

    def placed(*a: Any, **k: Any) -> Any:
        bus = real(*a, **k)
        bus.sim.servos[1].set("present_position", 2048 + round(105 * TICKS_PER_DEG))
        made.append(bus)
        return bus

    monkeypatch.setattr(connect, "make_bus", placed)
    res = run("--config", str(planar(tmp_path)), *cmd)
    assert res.exit_code == 4, res.output
    (line,) = error_lines(res)
    assert "joint 'shoulder' is at 105.0" in line and "outside its range -90.0..90.0" in line
    assert writes(made[0]) == []


def test_the_planner_refuses_far_outside_before_ik(tmp_path: Path) -> None:
    arm = _arm_with_shoulder_at(tmp_path, 100)
    try:
        q0 = arm.read_vector()
        with pytest.raises(JointLimitError, match="is at 100"):
            arm.plan_move_to([0.15, 0.08], start=q0)
    finally:
        arm.close()


NUM = re.compile(r"-?\d+\.\d+")


def _no_contradiction(message: str) -> None:
    """The first number is the value, the two after 'range' the limits: all different."""
    value = NUM.findall(message)[0]
    rng = re.search(r"range \[?(-?\d+\.\d+)(?:\.\.|, )(-?\d+\.\d+)", message)
    assert rng is not None, message
    assert value not in rng.groups(), message


@given(limit=st.floats(-170.0, 170.0), off_ticks=st.floats(0.001, 0.9),
       side=st.sampled_from([-1, 1]), margin=st.sampled_from([0.0, 1.0]))
def test_messages_show_the_difference(limit: float, off_ticks: float, side: int,
                                      margin: float) -> None:
    lo, hi = (limit, limit + 20.0) if side > 0 else (limit - 20.0, limit)
    m = math.radians(margin)
    j = Joint("shoulder", 1, 2048, 1, 4096.0, math.radians(lo) + m, math.radians(hi) - m, 0, 4095,
              stop_min=math.radians(lo), stop_max=math.radians(hi))
    jm = JointMap([j])
    edge = j.max_rad if side > 0 else j.min_rad
    value = edge + side * math.radians(off_ticks / TICKS_PER_DEG)
    with pytest.raises(JointLimitError) as ei:
        jm.check(np.array([value]))
    _no_contradiction(ei.value.message)
    stop = j.stops[1] if side > 0 else j.stops[0]
    far = stop + side * math.radians((2 + off_ticks) / TICKS_PER_DEG)
    with pytest.raises(JointLimitError) as ei:
        jm.check_present(np.array([far]))
    _no_contradiction(ei.value.message)


def test_kinematics_limit_message_shows_the_difference() -> None:
    from armctl.kinematics._common import limit_error

    e = limit_error(2, math.radians(-97.0004), math.radians(-97), math.radians(97), "x")
    _no_contradiction(e.message)
    assert "-97.0004" in e.message and "-97.0000" in e.message


def test_a_reading_outside_the_encoder_is_refused() -> None:
    """Stops that reach past the encoder cannot load from a config; a reading out there (a
    wrong model, a wrong offset) is refused all the same, before any planning."""
    j = Joint("wide", 1, 2048, 1, 4096.0, math.radians(-200), math.radians(200), 0, 4095)
    jm = JointMap([j])
    jm.check_present(np.array([math.radians(170)]))
    with pytest.raises(JointLimitError, match="wide"):
        jm.check_present(np.array([math.radians(181)]))  # 4107 ticks: past 4095
    with pytest.raises(JointLimitError, match="no number"):
        jm.check_present(np.array([math.nan]))
