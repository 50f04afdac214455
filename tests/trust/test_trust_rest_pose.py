"""Rest pose and exit policy: every shipped config has a rest pose safe for its arm (SO-101 and
Koch folded on their own stops), ``home`` goes there, ``rest-then-limp`` without a rest pose is
refused at load, and the interactive jog asks before homing and never moves a joint more than the
configured step cap on one key press."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.plan.model import (
    ArmModel,
    build_kinematics,
    joint_map,
    kinematic_joint_names,
    workspace_points,
)
from armctl.plan.workspace import check
from tests.support.trust import KOCH, PLANAR2, ROOT, SO101, error_lines, run, sim_copy, writes

# the arm templates (config/ links to armctl/data/, which also holds the built-in demo arms)
SHIPPED = sorted(p for p in (ROOT / "config").glob("*.toml") if not p.name.startswith("demo-"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_config_has_a_full_rest_pose_inside_its_ranges(path: Path) -> None:
    cfg = config.load(path)
    rest = cfg.motion.rest_pose
    assert set(rest) == {j.name for j in cfg.joints}
    for j in cfg.joints:
        assert j.lo_rad - 1e-12 <= rest[j.name] <= j.hi_rad + 1e-12, j.name


def test_the_demo_arm_has_a_rest_pose() -> None:
    cfg = config.builtin_demo()
    assert set(cfg.motion.rest_pose) == {j.name for j in cfg.joints}


@pytest.mark.parametrize("path", [SO101, KOCH], ids=lambda p: p.stem)
def test_yaw_arms_rest_folded_on_their_stops(path: Path) -> None:
    cfg = config.load(path)
    rest = cfg.motion.rest_pose
    lift, elbow, wrist = (cfg.joint(n) for n in ("shoulder_lift", "elbow_flex", "wrist_flex"))
    # on the stops (the ends of the usable range): upper arm back, forearm and wrist folded
    # (which end is which is the description's sign convention: the URDF's for the SO-101)
    # (the Koch rests where ManiSkill's Koch rests, its lift and elbow 4 deg and more inside
    # their stops: a pose on two stops can be left along few straight lines)
    for j in (lift, elbow, wrist) if path != KOCH else ():
        assert min(abs(rest[j.name] - j.lo_rad), abs(rest[j.name] - j.hi_rad)) < 1e-9, j.name
    if path == KOCH:
        for j in (lift, elbow):
            assert 0 < j.hi_rad - rest[j.name] < math.radians(6), j.name  # near the folded end
    kin = build_kinematics(cfg)
    names = kinematic_joint_names(cfg)
    q = np.array([rest.get(n, 0.0) for n in names])
    pts = np.atleast_2d(kin.fk(q, all_joints=True))
    frames = ArmModel.from_config(cfg).frames
    shoulder, elbow_pt = pts[frames.index("shoulder_lift")], pts[frames.index("elbow_flex")]
    assert elbow_pt[0] < shoulder[0] - 0.01  # the upper arm leaning back past the vertical
    reach = sum(cfg.segments)
    # folded, not stretched out: every point within half the reach of the yaw axis
    assert np.all(np.hypot(pts[:, 0], pts[:, 1]) < 0.5 * reach)
    assert cfg.workspace is not None
    check(cfg.workspace, workspace_points(cfg, kin, q[None, :]), None, from_start=False)


def test_rest_ends_follow_a_recalibrated_range(tmp_path: Path) -> None:
    p = tmp_path / "so.toml"
    # the elbow rests on its upper stop (the URDF's convention), inside the URDF's limits
    p.write_text(SO101.read_text().replace("min_deg = -96.8\nmax_deg = 96.8",
                                           "min_deg = -90\nmax_deg = 60"))
    cfg = config.load(p)
    assert math.degrees(cfg.motion.rest_pose["elbow_flex"]) == pytest.approx(59.0)


def test_home_goes_to_the_rest_pose(tmp_path: Path) -> None:
    cfg = config.load(sim_copy(tmp_path, SO101))
    with Arm.from_config(cfg) as arm:
        arm.allow_uncalibrated = True
        arm.move_joints({"shoulder_lift": math.radians(60), "elbow_flex": math.radians(-40),
                         "wrist_flex": math.radians(-20), "shoulder_pan": math.radians(30)})
        arm.bus.sim.clear_trace()
        arm.home()
        last = arm.bus.sim.goal_writes()[-1][1]
    jm = joint_map(list(cfg.joints))
    want = jm.ticks_dict(np.array([cfg.motion.rest_pose[n] for n in jm.names]))
    assert last == want


def test_rest_then_limp_without_rest_pose_is_refused_at_load(tmp_path: Path) -> None:
    p = tmp_path / "arm.toml"
    text = PLANAR2.read_text()
    text = text.replace('on_exit = "hold"', 'on_exit = "rest-then-limp"')
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("rest_pose_deg"))
    p.write_text(text)
    with pytest.raises(config.ConfigError) as ei:
        config.load(p)
    assert "rest pose" in str(ei.value) and "motion.on_exit" in str(ei.value)
    res = run("--config", str(p), "--dry-run", "pose")
    assert res.exit_code == 3 and len(error_lines(res)) == 1


def test_rest_then_limp_with_rest_pose_loads(tmp_path: Path) -> None:
    p = tmp_path / "arm.toml"
    p.write_text(PLANAR2.read_text().replace('on_exit = "hold"', 'on_exit = "rest-then-limp"'))
    assert config.load(p).motion.on_exit == "rest-then-limp"


def _shoulder_goals(buses: list[Any]) -> list[int]:
    return [g[1] for _, g in buses[-1].sim.goal_writes()]


def test_interactive_home_asks_first(captured_buses: list[Any]) -> None:
    # jog the shoulder once, then h and "n": nothing more moves
    res = run("--config", str(PLANAR2), "--dry-run", "jog", "shoulder", "--step", "10",
              input="+hnq")
    assert res.exit_code == 0, res.output
    assert "rest pose?" in res.stderr and "home cancelled" in res.stderr
    goals = _shoulder_goals(captured_buses)
    assert goals[-1] == 2048 + round(10 * 4096 / 360)  # still where the jog left it


def test_interactive_home_goes_on_y(captured_buses: list[Any]) -> None:
    res = run("--config", str(PLANAR2), "--dry-run", "jog", "shoulder", "--step", "10",
              input="+hyq")
    assert res.exit_code == 0, res.output
    assert _shoulder_goals(captured_buses)[-1] == 2048  # the rest pose: 0 deg


def test_one_key_press_never_moves_more_than_the_cap(captured_buses: list[Any]) -> None:
    # ] doubles the step: from 5 deg, five presses would be 160 deg; the cap is 10
    res = run("--config", str(PLANAR2), "--dry-run", "jog", "shoulder", "--step", "5",
              input="]]]]]+q")
    assert res.exit_code == 0, res.output
    assert "step 10.0" in res.stdout
    goals = _shoulder_goals(captured_buses)
    assert goals[-1] == 2048 + round(10 * 4096 / 360)
    assert max(abs(g - 2048) for g in goals) <= round(10 * 4096 / 360)


def test_a_step_above_the_cap_is_refused(captured_buses: list[Any]) -> None:
    res = run("--config", str(PLANAR2), "--dry-run", "jog", "shoulder", "--step", "20",
              input="+q")
    assert res.exit_code == 3, res.output
    (line,) = error_lines(res)
    assert "jog_step_max_deg" in line and "up to 10" in line
    for bus in captured_buses:
        assert writes(bus) == []


def test_a_key_press_that_would_move_more_than_the_cap_is_refused(tmp_path: Path) -> None:
    """A jog steps from the previous goal when the servo sits within the arrival tolerance of
    it; a joint pushed 1.5 deg back by hand would then move cap + 1.5 deg: refused, unmoved."""
    from armctl.cli.interactive import _jog_key
    from armctl.errors import JointLimitError

    cfg = config.load(sim_copy(tmp_path, PLANAR2))
    cap = cfg.motion.jog_step_max
    with Arm.from_config(cfg) as arm:
        _jog_key(arm, "shoulder", cap)
        arm.bus.sim.servos[1].turn_by_hand(-round(1.5 * 4096 / 360))
        arm.bus.sim.clear_trace()
        with pytest.raises(JointLimitError, match="more than jog_step_max_deg"):
            _jog_key(arm, "shoulder", cap)
        assert arm.bus.sim.goal_writes() == []
        _jog_key(arm, "shoulder", cap / 2)  # a smaller step is fine
