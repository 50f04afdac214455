"""The shipped SO-101 is the real arm: armctl's description against the official joint numbers
(held in ``urdf_support``, with their source), its IK checked by pinocchio, its floor check
catching the real jaw, and the issue's done-when check through the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.config import loader as config
from armctl.errors import ConfigError, JointLimitError, WorkspaceError
from armctl.kinematics import YawArm
from armctl.plan.model import ArmModel
from armctl.plan.planner import Planner
from tests.kinematics.urdf_support import PinFK, write_official
from tests.support.trust import SO101, run

pytest.importorskip("pinocchio")
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def model() -> ArmModel:
    return ArmModel.from_config(config.load(SO101))


@pytest.fixture(scope="module")
def official(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, PinFK]:
    p = write_official(tmp_path_factory.mktemp("official"))
    return p, PinFK(p)


def test_the_jaw_tip_is_within_0_1_mm_of_the_official_numbers_everywhere(
        model: ArmModel, official: tuple[Path, PinFK]) -> None:
    kin = model.kinematics
    rng = np.random.default_rng(101)
    lim = kin.limits
    qs = rng.uniform(lim[:, 0], lim[:, 1], (1500, kin.n))
    corners = np.array(np.meshgrid(*lim)).reshape(kin.n, -1).T  # every range's ends
    qs = np.concatenate((qs, corners))
    ours = kin.fk_batch(qs)
    worst = 0.0
    for q, tip in zip(qs, ours, strict=True):
        worst = max(worst, float(np.linalg.norm(official[1].frame(model.chain_names, q,
                                                                    "gripperframe") - tip)))
    assert worst < 1e-4, f"{worst * 1e3:.4f} mm"
    # the rounding of the official file's quarter turns is all there is between the two
    assert worst < 2e-5


def test_the_description_is_the_official_one_at_the_joint_origins(model: ArmModel) -> None:
    """The numbers armctl computes the closed form from are the official ones."""
    st_ = model.kinematics.structure  # type: ignore[attr-defined]
    assert st_ is not None and st_.exact
    assert st_.root_uv == pytest.approx((0.0303992, 0.0948817 + 0.0542), abs=1e-9)
    assert st_.links[0] == pytest.approx((0.028, 0.11257), abs=1e-9)  # upper arm
    assert st_.links[1] == pytest.approx((0.1349, 0.0052), abs=1e-9)  # forearm
    # the jaw tip: 159.2 mm along from wrist_flex, 7.9 mm off the roll axis
    assert st_.tip_coef[0, 0] == pytest.approx(0.0611 + 0.0981274, abs=1e-9)
    assert math.hypot(st_.tip_coef[1, 1], st_.tip_coef[1, 2]) == pytest.approx(
        math.hypot(0.0079, 0.000218121), abs=1e-9)


def test_ik_answers_put_the_official_jaw_tip_on_the_target(
        model: ArmModel, official: tuple[Path, PinFK]) -> None:
    kin = model.kinematics
    rng = np.random.default_rng(5)
    lim = kin.limits
    solved = 0
    for _ in range(300):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        target = official[1].frame(model.chain_names, q, "gripperframe")
        cur = rng.uniform(lim[:, 0], lim[:, 1])
        cur[-1] = q[-1]  # the roll is the current one: a position target does not set it
        closed = kin.ik(target, cur)
        numeric = kin.ik(target, cur, method="numeric")
        for sol in (closed, numeric):
            assert np.all(sol >= lim[:, 0]) and np.all(sol <= lim[:, 1])
            got = official[1].frame(model.chain_names, sol, "gripperframe")
            assert np.linalg.norm(got - target) < 2e-5  # the official rounding, nothing more
            assert np.linalg.norm(kin.fk(sol) - target) < 2e-5
        solved += 1
    assert solved == 300  # every reachable target


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5),
       st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5),
       st.sampled_from(["nearest", "up", "down"]))
def test_limits_are_never_crossed(u: list[float], w: list[float], elbow: str) -> None:
    kin = ArmModel.from_config(config.load(SO101)).kinematics
    lim = kin.limits
    q = lim[:, 0] + np.array(u) * (lim[:, 1] - lim[:, 0])
    cur = lim[:, 0] + np.array(w) * (lim[:, 1] - lim[:, 0])
    cur[-1] = q[-1]
    target = kin.fk(q)
    try:
        sol = kin.ik(target, cur, elbow=elbow)
    except (ConfigError, ValueError):
        assert elbow != "nearest"  # the nearest posture always exists: q itself is one
        return
    assert np.all(sol >= lim[:, 0]) and np.all(sol <= lim[:, 1])
    assert np.linalg.norm(kin.fk(sol) - target) < 1e-9


def test_a_tool_pitch_is_the_angle_the_answer_has(model: ArmModel) -> None:
    kin = model.kinematics
    rng = np.random.default_rng(9)
    lim = kin.limits
    done = 0
    for _ in range(200):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        target, pitch = kin.fk(q), kin.tool_pitch(q)  # type: ignore[attr-defined]
        sol = kin.ik(target, q, pitch=pitch)
        assert np.linalg.norm(kin.fk(sol) - target) < 1e-9
        assert math.remainder(kin.tool_pitch(sol) - pitch, math.tau) == pytest.approx(  # type: ignore[attr-defined]
            0.0, abs=1e-9)
        done += 1
    assert done == 200


def test_the_floor_catches_the_real_jaw_where_the_old_model_did_not(model: ArmModel) -> None:
    old = YawArm([0.116, 0.135, 0.100], 0.1166, wrist_roll=True)  # the old so101.toml's numbers
    kin = model.kinematics
    rng = np.random.default_rng(3)
    lim = kin.limits
    found = None
    for _ in range(5000):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        q[0] = 0.0
        if kin.fk(q)[2] < -0.005 and old.fk(q)[2] > 0.005 and \
                min(p[2] for p in kin.fk(q, all_joints=True)[2:-1]) > 0.0:
            found = q
            break
    assert found is not None
    planner = Planner(model)
    rest = np.array([model.rest_pose[n] for n in model.names])
    targets = {n: float(found[i]) for i, n in enumerate(model.chain_names)}
    with pytest.raises(WorkspaceError, match="below the floor"):
        planner.plan_move_joints(targets, start=rest)


def _dry_run_goal(cfg: Path) -> dict[str, float]:
    res = run("--json", "--config", str(cfg), "--dry-run", "move-to-xy", "250", "0", "--z", "50")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    return {n: math.radians(j["goal_deg"]) for n, j in data["joints"].items()}


def test_done_when_move_to_xy_puts_the_real_jaw_tip_on_the_target(
        official: tuple[Path, PinFK], tmp_path: Path) -> None:
    names = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
    goal = _dry_run_goal(SO101)
    tip = official[1].frame(names, [goal[n] for n in names], "gripperframe")
    assert np.linalg.norm(tip - [0.25, 0.0, 0.05]) < 0.5e-3
    # the same with the config pointing at an official-numbers file itself
    text = SO101.read_text().replace('urdf = "armctl:so101.urdf"',
                                     f'urdf = "{official[0].name}"')
    cfg = official[0].parent / "so101-official.toml"
    cfg.write_text(text)
    goal = _dry_run_goal(cfg)
    tip = official[1].frame(names, [goal[n] for n in names], "gripperframe")
    assert np.linalg.norm(tip - [0.25, 0.0, 0.05]) < 0.5e-3


@pytest.mark.parametrize(("edit", "words"), [
    (("min_deg = -96.8", "min_deg = -98"),
     "joint 'elbow_flex': min_deg = -98 is beyond the URDF's limit -96.83 deg"),
    (('name = "wrist_roll"', 'name = "wrist_twist"'), "joint 'wrist_twist' is not in the URDF"),
    (('tip_frame = "gripperframe"', 'tip_frame = "tool0"'),
     "tip_frame 'tool0' is not a link of the URDF"),
    (('urdf = "armctl:so101.urdf"', 'urdf = "mine.urdf"'), "URDF file not found"),
])
def test_a_config_that_disagrees_with_its_urdf_is_one_line_exit_3(tmp_path: Path,
                                                                   edit: tuple[str, str],
                                                                   words: str) -> None:
    cfg = tmp_path / "arm.toml"
    text = SO101.read_text()
    assert edit[0] in text
    cfg.write_text(text.replace(edit[0], edit[1], 1))
    res = run("--config", str(cfg), "--dry-run", "move-to-xy", "250", "0", "--z", "50")
    assert res.exit_code == 3
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error")]
    assert len(lines) == 1 and words in lines[0], res.stderr
    assert "Traceback" not in res.output


def test_ik_previews_the_goal_move_to_xy_takes(tmp_path: Path) -> None:
    res = run("--json", "--config", str(SO101), "ik", "200", "50", "--z", "100")
    assert res.exit_code == 0, res.output
    preview = json.loads(res.stdout)
    res = run("--json", "--config", str(SO101), "--dry-run", "move-to-xy", "200", "50", "--z",
              "100")
    assert res.exit_code == 0, res.output
    move = json.loads(res.stdout)
    for name, j in preview["joints"].items():
        assert j["ticks"] == move["joints"][name]["goal_ticks"], name
    assert preview["from"] == "the rest pose"  # no port: the pose the dry run assumes
    res = run("--json", "--config", str(SO101), "ik", "200", "50", "--z", "100", "--from-rest")
    assert res.exit_code == 0, res.output
    rest = json.loads(res.stdout)  # nearest the rest pose itself (not its ticks): the old meaning
    assert rest["tip_mm"] == pytest.approx([200.0, 50.0, 100.0], abs=1e-3)
    for name, j in rest["joints"].items():
        assert abs(j["ticks"] - preview["joints"][name]["ticks"]) <= 1, name


def test_a_lerobot_import_keeps_each_range_inside_the_urdf_and_says_so(tmp_path: Path) -> None:
    from tests.cli.test_lerobot_import import FOLLOWER

    cfg = tmp_path / "so101.toml"
    cfg.write_text(SO101.read_text().replace('backend = "feetech"',
                                             'backend = "sim"\nfamily = "feetech"', 1))
    src = tmp_path / "follower.json"
    src.write_text(json.dumps(FOLLOWER))
    res = run("--config", str(cfg), "calibrate", "--import-lerobot", str(src), "--yes")
    assert res.exit_code == 0, res.output
    loaded = config.load(cfg)
    lift = loaded.joint("shoulder_lift")
    mid = (FOLLOWER["shoulder_lift"]["range_min"] + FOLLOWER["shoulder_lift"]["range_max"]) / 2
    recorded = (FOLLOWER["shoulder_lift"]["range_min"] - mid) * 360 / 4095
    assert recorded < -100.5  # the premise: LeRobot recorded more than the URDF allows
    assert math.degrees(lift.min_rad) == pytest.approx(-100.0, abs=0.01)
    assert "the URDF's limit is -100" in cfg.read_text()  # written where it was narrowed


def test_the_physics_model_is_the_same_chain(model: ArmModel) -> None:
    """MuJoCo's bodies (``physics.mjcf`` from the URDF chain) are where the kinematics put each
    joint and the jaw tip, for random postures: the physics and the kinematics are one arm."""
    mujoco = pytest.importorskip("mujoco")
    from armctl.physics.mjcf import build_mjcf

    mm = mujoco.MjModel.from_xml_string(build_mjcf(model.config))
    data = mujoco.MjData(mm)
    kin = model.kinematics
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(100):
        q = rng.uniform(kin.limits[:, 0], kin.limits[:, 1])
        for n, v in zip(model.chain_names, q, strict=True):
            data.qpos[mm.joint(n).qposadr] = v
        mujoco.mj_kinematics(mm, data)
        frames = kin.fk(q, all_joints=True)
        for k, n in enumerate(model.chain_names):
            worst = max(worst, float(np.abs(data.xpos[mm.joint(n).bodyid] - frames[k + 1]).max()))
        tool = mm.body("tool").id
        reach = float(np.linalg.norm(frames[-1] - frames[-2]))
        tip = data.xpos[tool] + data.xmat[tool].reshape(3, 3) @ np.array([reach, 0.0, 0.0])
        worst = max(worst, float(np.abs(tip - frames[-1]).max()))
    assert worst < 1e-6  # the MJCF's 6 significant digits


def test_both_elbows_and_both_yaws_are_there_and_nearest_picks_the_near_one(
        model: ArmModel) -> None:
    kin = model.kinematics
    # (the SO-101's shoulder_lift stop leaves elbow-down only for far, low targets)
    target = np.array([0.30, 0.0, 0.05])
    up = kin.ik(target, elbow="up")
    down = kin.ik(target, elbow="down")
    assert kin.posture_signs(up)[0] == -1.0  # type: ignore[attr-defined]
    assert kin.posture_signs(down)[0] >= 0.0  # type: ignore[attr-defined]
    for q in (up, down):
        assert np.linalg.norm(kin.fk(q) - target) < 1e-9
    assert np.abs(up - down).max() > 0.2
    # a posture beyond a stop is refused naming the joint and the angle it would need
    with pytest.raises(JointLimitError, match=r"joint 1 would be at -138\.6 deg"):
        kin.ik([0.22, 0.05, 0.12], elbow="down")
    # nearest: from a posture next to each, that one comes back
    for q in (up, down):
        near = kin.ik(target, q + 0.01)
        assert np.abs(near - q).max() < 0.05
    # reaching back over the top: a target behind the base, from a posture reaching back
    leaning_back = np.array([0.0, -1.6, -0.5, 0.0, 0.0])
    behind = kin.fk(leaning_back)
    assert behind[0] < -0.2  # the premise: behind the base, over the top
    back = kin.ik(behind, leaning_back + 0.05)
    assert np.linalg.norm(kin.fk(back) - behind) < 1e-9
    assert kin.posture_signs(back)[1] == -1.0  # type: ignore[attr-defined]
    assert abs(back[0]) < 0.1  # the base still faces forward: the arm reaches back
