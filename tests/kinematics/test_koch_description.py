"""The shipped Koch v1.1 is its published description: armctl's koch.urdf against the source's
joint numbers (held below, with their source), its forward kinematics against pinocchio, its IK
checked by pinocchio's FK of the source numbers, its ranges and rest pose, and move-to-xy
through the CLI (the follower and the leader template).

The source numbers are haosulab/ManiSkill,
mani_skill/assets/robots/koch/follower_arm_v1.1_simplified.urdf at commit
1da3eebfa8c0192c2ac659841ec8096c7cdf5eee: each joint's origin (xyz, rpy), axis and limits exactly
as written there (1.5707963 included), under the source's own joint and link names. The test
adds one fixed root frame of its own, "mount" (on the pan axis, x forward: the source's -y),
computed here from the same numbers, not taken from armctl's description.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from armctl.config import loader as config
from armctl.plan.model import ArmModel
from tests.kinematics.urdf_support import PinFK, urdf_text
from tests.support.trust import KOCH, ROOT, run

pytest.importorskip("pinocchio")

# name, type, parent, child, xyz, rpy, axis, (lower, upper): the source, as written
KOCH_SOURCE: list[tuple[Any, ...]] = [
    ("fixed_joint", "fixed", "base_link", "link_1", (0.0005, -0.056, 0.021), (0, 0, 0),
     None, None),
    ("joint_1", "revolute", "link_1", "link_2", (0, -0.011858, 0.020066), (0, 0, 0),
     (0, 0, -1), (-3.14159, 3.14159)),
    ("joint_2", "revolute", "link_2", "link_3", (0.020713, 0, 0.015368), (1.5707963, 0, 0),
     (-1, 0, 0), (0, 2.2)),
    ("joint_3", "revolute", "link_3", "link_4", (-0.038026, -0.014951, 0.108424),
     (-1.5707963, 0, 0), (1, 0, 0), (0, 3.05)),
    ("joint_4", "revolute", "link_4", "link_5", (-0.000251, -0.100502, 0.002641),
     (-1.5707963, 0, 0), (1, 0, 0), (-1.5, 2.14159)),
    ("joint_5", "revolute", "link_5", "link_6", (0.019234, 0.00037, -0.044779),
     (0, 0, -1.5707963), (0, 0, -1), (-3.14159, 3.14159)),
    ("joint_6", "revolute", "link_6", "gripper", (0.007429, -0.017441, -0.013336), (0, 0, 0),
     (0, -1, 0), (0, 1.6)),
    ("gripper_tcp_joint", "fixed", "link_6", "gripper_tcp", (-0.008, 0, -0.065), (0, 0, 0),
     None, None),
]
# the pan axis in base_link: fixed_joint + joint_1's origin; x of "mount" is the source's -y
PAN_XY = (0.0005 + 0.0, -0.056 - 0.011858)
MOUNT = ("mount_base", "fixed", "mount", "base_link", (PAN_XY[1], -PAN_XY[0], 0.0),
         (0.0, 0.0, math.pi / 2), None, None)
# LeRobot's koch_follower names (armctl's) for the source's joints
NAMES = {"shoulder_pan": "joint_1", "shoulder_lift": "joint_2", "elbow_flex": "joint_3",
         "wrist_flex": "joint_4", "wrist_roll": "joint_5", "gripper": "joint_6"}
CHAIN = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
SOURCE_CHAIN = tuple(NAMES[n] for n in CHAIN)


@pytest.fixture(scope="module")
def model() -> ArmModel:
    return ArmModel.from_config(config.load(KOCH))


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> PinFK:
    p = tmp_path_factory.mktemp("koch") / "koch_source_numbers.urdf"
    p.write_text(urdf_text([MOUNT, *KOCH_SOURCE], "koch_source"))
    return PinFK(p)


@pytest.fixture(scope="module")
def shipped() -> PinFK:
    return PinFK(ROOT / "armctl" / "data" / "koch.urdf")


def test_the_config_takes_its_geometry_from_the_shipped_description(model: ArmModel) -> None:
    geo = model.config.geometry
    assert geo is not None and str(geo.urdf) == "armctl:koch.urdf"
    assert geo.base_frame == "mount" and geo.tip_frame == "gripper_tcp"
    assert geo.joint_names == CHAIN


def test_the_jaw_tip_is_the_source_numbers_everywhere_in_the_ranges(
        model: ArmModel, source: PinFK) -> None:
    kin = model.kinematics
    rng = np.random.default_rng(11)
    lim = kin.limits
    qs = np.concatenate((rng.uniform(lim[:, 0], lim[:, 1], (1500, kin.n)),
                         np.array(np.meshgrid(*lim)).reshape(kin.n, -1).T))
    worst = max(float(np.linalg.norm(source.frame(SOURCE_CHAIN, q, "gripper_tcp") - tip))
                for q, tip in zip(qs, kin.fk_batch(qs), strict=True))
    # the source's 7-digit quarter turns (1.5707963) are all there is between the two
    assert worst < 1e-6, f"{worst * 1e3:.6f} mm"


def test_forward_kinematics_of_every_frame_agrees_with_pinocchio(
        model: ArmModel, shipped: PinFK) -> None:
    """armctl's FK of the shipped file against pinocchio's of the same file, to 1e-9 m, for
    every joint frame and the jaw tip."""
    kin = model.kinematics
    rng = np.random.default_rng(12)
    lim = kin.limits
    links = ("link_2", "link_3", "link_4", "link_5", "link_6", "gripper_tcp")
    worst = 0.0
    for q in rng.uniform(lim[:, 0], lim[:, 1], (300, kin.n)):
        ours = kin.fk(q, all_joints=True)  # base, each joint's frame, the tip
        theirs = shipped.frames(CHAIN, q, links)
        worst = max(worst, float(np.abs(np.asarray(ours[1:]) - theirs).max()))
    assert worst < 1e-9


def test_the_closed_form_runs_on_the_source_numbers(model: ArmModel) -> None:
    st = model.kinematics.structure  # type: ignore[attr-defined]
    assert st is not None and st.exact
    assert st.root_uv == pytest.approx((0.0, 0.021 + 0.020066 + 0.015368), abs=1e-12)
    assert st.links[0] == pytest.approx((0.108424, -0.014951), abs=1e-12)  # upper arm
    assert st.links[1] == pytest.approx((0.100502, 0.002641), abs=1e-12)  # forearm
    # the jaw tip: 44.779 + 65 mm along the wrist from wrist_flex, 8 mm off the roll axis
    assert st.tip_coef[0, 0] == pytest.approx(0.044779 + 0.065, abs=1e-12)
    assert math.hypot(st.tip_coef[1, 1], st.tip_coef[2, 2]) == pytest.approx(0.008 * math.sqrt(2),
                                                                             abs=1e-12)


def test_ik_answers_put_the_source_jaw_tip_on_random_reachable_targets(
        model: ArmModel, source: PinFK) -> None:
    kin = model.kinematics
    rng = np.random.default_rng(13)
    lim = kin.limits
    for _ in range(300):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        target = source.frame(SOURCE_CHAIN, q, "gripper_tcp")
        cur = rng.uniform(lim[:, 0], lim[:, 1])
        cur[-1] = q[-1]  # the roll is the present one: a position target does not set it
        for sol in (kin.ik(target, cur), kin.ik(target, cur, method="numeric")):
            assert np.all(sol >= lim[:, 0] - 1e-12) and np.all(sol <= lim[:, 1] + 1e-12)
            got = source.frame(SOURCE_CHAIN, sol, "gripper_tcp")
            assert np.linalg.norm(got - target) < 2e-6  # the source's rounding, nothing more


def test_the_ranges_are_the_descriptions_limits_and_the_rest_is_inside(model: ArmModel) -> None:
    cfg = model.config
    for name, (lo, hi) in {"shoulder_lift": (0, 2.2), "elbow_flex": (0, 3.05),
                           "wrist_flex": (-1.5, 2.14159), "gripper": (0, 1.6)}.items():
        j = cfg.joint(name)
        assert j.min_rad == pytest.approx(lo, abs=math.radians(0.01)), name
        assert j.max_rad == pytest.approx(hi, abs=math.radians(0.01)), name
        assert lo - 1e-12 <= j.min_rad and j.max_rad <= hi + 1e-12, name
    for name in ("shoulder_pan", "wrist_roll"):  # +-180 in the description: no stop
        j = cfg.joint(name)
        assert -math.pi < j.min_rad < j.max_rad < math.pi
    rest = cfg.motion.rest_pose
    for name in ("shoulder_lift", "elbow_flex", "wrist_flex"):  # inside, with a margin
        j = cfg.joint(name)
        assert min(rest[name] - j.min_rad, j.max_rad - rest[name]) >= math.radians(4.0) - 1e-9
    # the rest pose: folded in front of the base, the jaw tip above the table
    tip = model.kinematics.fk([cfg.motion.rest_pose[n] for n in CHAIN])
    assert 0.08 < tip[0] < 0.14 and 0.005 < tip[2] < 0.03
    assert min(p[2] for p in model.kinematics.fk(
        [cfg.motion.rest_pose[n] for n in CHAIN], all_joints=True)[2:]) > 0.005


def test_the_zero_pose_is_the_arm_stretched_out(model: ArmModel) -> None:
    kin = model.kinematics
    frames = kin.fk(np.zeros(5), all_joints=True)
    lift, elbow, wrist, roll = (np.asarray(frames[i]) for i in (2, 3, 4, 5))
    # forward, level: the upper arm 8 deg below the horizontal, forearm and wrist in line
    for a, b, slope in ((lift, elbow, -7.85), (elbow, wrist, 1.5), (wrist, roll, -0.4)):
        d = b - a
        assert d[0] > 0.04
        assert math.degrees(math.atan2(d[2], d[0])) == pytest.approx(slope, abs=0.1)
    assert kin.tool_pitch(np.zeros(5)) == pytest.approx(0.0, abs=math.radians(0.5))  # type: ignore[attr-defined]
    assert frames[-1][2] < roll[2] - 0.0079  # the fixed jaw underneath


def _goal(cfg: Path, *target: str) -> dict[str, float]:
    res = run("--json", "--config", str(cfg), "--dry-run", "move-to-xy", *target)
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    return {n: math.radians(j["goal_deg"]) for n, j in data["joints"].items()}


@pytest.mark.parametrize("target", [(200, 0, 50), (150, 80, 30), (250, -60, 120), (120, 0, 10),
                                    (100, -150, 60), (0, 200, 50)])
def test_move_to_xy_puts_the_source_jaw_tip_on_the_target(
        source: PinFK, target: tuple[int, int, int]) -> None:
    goal = _goal(KOCH, str(target[0]), str(target[1]), "--z", str(target[2]))
    tip = source.frame(SOURCE_CHAIN, [goal[n] for n in CHAIN], "gripper_tcp")
    assert np.linalg.norm(tip - np.asarray(target) / 1000.0) < 0.5e-3


def test_the_leader_template_is_the_same_description(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, source: PinFK) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["init", "koch-leader", "leader"])
    assert res.exit_code == 0, res.output
    path = tmp_path / "xdg" / "armctl" / "leader.toml"
    cfg = config.load(path)
    assert cfg.geometry is not None and cfg.geometry.joint_names == CHAIN
    assert {j.model for j in cfg.joints} == {"xl330-m077"}
    goal = _goal(path, "200", "0", "--z", "50")
    tip = source.frame(SOURCE_CHAIN, [goal[n] for n in CHAIN], "gripper_tcp")
    assert np.linalg.norm(tip - [0.2, 0.0, 0.05]) < 0.5e-3
