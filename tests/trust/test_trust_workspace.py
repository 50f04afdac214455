"""The workspace (floor and keep-outs): every sample of every path, for the tip and for the joints
and links between, checked before the first byte is written; refusals name the point, the time
and the limit (exit 4); ``ik`` says when its answer leaves the workspace."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.errors import ConfigError, KinematicsError, WorkspaceError
from armctl.plan import motion as motion
from armctl.plan.model import build_kinematics, frame_labels, kinematic_joint_names
from armctl.plan.workspace import check, violations
from tests.support.trust import PLANAR2, error_lines, run, segment_so101, sim_copy, variant, writes

# the postures and keep-outs below were laid out on the segment model of the SO-101; the real
# arm's (URDF) floor check: tests/kinematics/test_so101_description.py
SO101 = segment_so101()
SO = config.load(SO101)
SO_KIN = build_kinematics(SO)

PLANAR_WS = """
[workspace]
y_min_mm = -60

[[workspace.keep_out]]
name = "camera"
kind = "box"
min_mm = [-40, 120]
max_mm = [40, 200]

[[workspace.keep_out]]
name = "post"
kind = "cylinder"
center_mm = [-80, 30]
radius_mm = 25
"""


def planar_cfg(tmp_path: Path) -> config.ArmConfig:
    return config.load(variant(tmp_path, PLANAR2, append=PLANAR_WS))


# ------------------------------------------------------------------ an independent oracle


def oracle_points(cfg: config.ArmConfig, kin: Any, q: np.ndarray) -> list[tuple[float, ...]]:
    """The checked points of one posture, the slow way: scalar FK of every frame, then points
    along each moving link at most link_step apart (frames that never move are left out)."""
    frames = [tuple(float(v) for v in p) for p in np.atleast_2d(kin.fk(q, all_joints=True))]
    _, first = frame_labels(cfg)
    assert cfg.workspace is not None
    step = cfg.workspace.link_step
    pts = frames[first:]
    for i in range(first - 1, len(frames) - 1):
        a, b = frames[i], frames[i + 1]
        length = math.dist(a, b)
        count = max(1, math.ceil(length / step))
        for k in range(1, count):
            s = k / count
            pts.append(tuple(x + (y - x) * s for x, y in zip(a, b, strict=True)))
    return pts


def oracle_violates(cfg: config.ArmConfig, point: tuple[float, ...]) -> bool:
    ws = cfg.workspace
    assert ws is not None
    eps = 1e-9
    if ws.floor is not None and point[-1] < ws.floor - eps:
        return True
    for k in ws.keep_out:
        if k.kind == "box":
            if all(lo + eps < v < hi - eps for v, lo, hi in zip(point, k.lo, k.hi, strict=True)):
                return True
        else:
            r = math.hypot(point[0] - k.center[0], point[1] - k.center[1])
            inside = r < k.radius - eps
            if len(point) == 3:
                inside = inside and k.lo[0] + eps < point[2] < k.hi[0] - eps
            if inside:
                return True
    return False


def refused(cfg: config.ArmConfig, kin: Any, q: np.ndarray) -> bool:
    from armctl.plan.model import workspace_points

    assert cfg.workspace is not None
    try:
        check(cfg.workspace, workspace_points(cfg, kin, q[None, :]), None, from_start=False)
    except WorkspaceError:
        return True
    return False


def in_limits(kin: Any) -> st.SearchStrategy[np.ndarray]:
    lim = kin.limits
    return st.tuples(*[st.floats(float(lo), float(hi)) for lo, hi in lim]).map(np.array)


@settings(max_examples=300)
@given(q=in_limits(SO_KIN))
def test_so101_posture_refused_iff_some_point_violates(q: np.ndarray) -> None:
    pts = oracle_points(SO, SO_KIN, q)
    expected = any(oracle_violates(SO, p) for p in pts)
    assert refused(SO, SO_KIN, q) == expected


@settings(max_examples=300)
@given(data=st.data())
def test_planar_posture_refused_iff_some_point_violates(tmp_path_factory: Any,
                                                        data: Any) -> None:
    cfg = planar_cfg(tmp_path_factory.mktemp("p"))
    kin = build_kinematics(cfg)
    q = data.draw(in_limits(kin))
    pts = oracle_points(cfg, kin, q)
    assert refused(cfg, kin, q) == any(oracle_violates(cfg, p) for p in pts)


@settings(max_examples=200)
@given(q=st.lists(in_limits(SO_KIN), min_size=1, max_size=6))
def test_frames_batch_matches_scalar_fk_and_mask(q: list[np.ndarray]) -> None:
    from armctl.plan.model import workspace_points

    qa = np.array(q)
    frames = SO_KIN.fk_frames_batch(qa)
    for row, qi in zip(frames, qa, strict=True):
        assert np.allclose(row, SO_KIN.fk(qi, all_joints=True), atol=1e-12)
    pts = workspace_points(SO, SO_KIN, qa)
    assert SO.workspace is not None
    mask = violations(SO.workspace, pts.xyz)
    for i, qi in enumerate(qa):
        assert mask[i].any() == any(oracle_violates(SO, p) for p in oracle_points(SO, SO_KIN, qi))


def so_arm(tmp_path: Path, *edits: tuple[str, str]) -> Arm:
    return Arm.from_config(config.load(sim_copy(tmp_path, SO101, *edits)))


# the base column as far out as the real base goes (the shipped one is kept tighter, see its
# comment): a folded arm lowered in front of it then reaches it with the gripper
WIDE_COLUMN = ("radius_mm = 30\nz_min_mm = 0\nz_max_mm = 75",
               "radius_mm = 45\nz_min_mm = 0\nz_max_mm = 95")


START = {"shoulder_lift": math.radians(60), "elbow_flex": math.radians(-60),
         "wrist_flex": math.radians(-30)}


@settings(max_examples=60)
@given(target=st.fixed_dictionaries({
    "shoulder_lift": st.floats(math.radians(-60), math.radians(99)),
    "elbow_flex": st.floats(math.radians(-96), math.radians(96)),
    "wrist_flex": st.floats(math.radians(-94), math.radians(94)),
}))
def test_move_joints_refused_iff_some_sample_violates(tmp_path_factory: Any,
                                                      target: dict[str, float]) -> None:
    """Planning a joint move: refused by the workspace exactly when some sample of the path
    (the planner's own joint-space profile) puts some checked point past a limit."""
    arm = Arm(SO, _sim_bus(SO))
    q0 = np.zeros(len(arm.names))
    for n, v in START.items():
        q0[arm.names.index(n)] = v
    q1 = q0.copy()
    for n, v in target.items():
        q1[arm.names.index(n)] = v
    mp = motion.plan_joint_move(q0, q1, arm.vmax, arm.amax, arm.dt)
    idx = [arm.names.index(n) for n in kinematic_joint_names(SO)]
    expected = any(
        oracle_violates(SO, p) for row in mp.angles[1:] for p in oracle_points(SO, SO_KIN, row[idx])
    )
    try:
        arm.plan_move_joints(target, start=q0)
        got = False
    except WorkspaceError:
        got = True
    assert got == expected


def _sim_bus(cfg: config.ArmConfig) -> Any:
    from armctl.arm.connect import make_bus

    return make_bus(cfg, simulate=True)


# ------------------------------------------------------------------ through the CLI


def test_dry_run_move_below_the_table_is_refused(captured_buses: list[Any]) -> None:
    res = run("--config", str(SO101), "--dry-run", "move-to-xy", "200", "0", "--z", "-80")
    assert res.exit_code == 4, res.output
    (line,) = error_lines(res)
    assert "the tip" in line and "below the floor (z = 0 mm)" in line and "at the target" in line
    assert "Traceback" not in res.output
    for bus in captured_buses:
        assert not [g for g in bus.sim.goal_writes()], "a goal reached the wire"


def test_move_joints_into_the_table_is_refused(tmp_path: Path,
                                               captured_buses: list[Any]) -> None:
    res = run("--config", str(SO101), "--dry-run", "move-joints", "shoulder_lift=-40",
              "elbow_flex=-30")
    assert res.exit_code == 4, res.output
    assert "below the floor" in error_lines(res)[0]
    for bus in captured_buses:
        assert writes(bus) == []


def test_move_joints_into_the_base_is_refused_naming_the_point(tmp_path: Path) -> None:
    """Folded, then lowered in front of the base: the gripper tip swings into the base column."""
    arm = so_arm(tmp_path, WIDE_COLUMN)
    q0 = np.zeros(len(arm.names))
    for n, v in {"shoulder_lift": 60, "elbow_flex": -95, "wrist_flex": -93}.items():
        q0[arm.names.index(n)] = math.radians(v)
    with arm:
        with pytest.raises(WorkspaceError) as ei:
            arm.plan_move_joints({"shoulder_lift": math.radians(5)}, start=q0)
        assert writes(arm.bus) == []
    e = ei.value
    assert e.limit == "base column" and "keep-out 'base column'" in e.message
    assert e.point == "the tip" and e.message.startswith("the tip would go to (")
    assert e.exit_code == 4 and isinstance(e, KinematicsError)
    assert e.position is not None and math.hypot(e.position[0], e.position[1]) < 0.045
    assert 0 < e.position[2] < 0.095
    assert e.time is not None and e.time > 0


def test_elbow_into_the_base_names_the_link_or_joint(tmp_path: Path) -> None:
    arm = so_arm(tmp_path)
    with arm:
        start = np.zeros(len(arm.names))
        for n, v in {"shoulder_lift": 10, "elbow_flex": 96, "wrist_flex": 94}.items():
            start[arm.names.index(n)] = math.radians(v)
        with pytest.raises(WorkspaceError) as ei:
            arm.plan_move_joints({"shoulder_lift": math.radians(-60),
                                  "elbow_flex": math.radians(96),
                                  "wrist_flex": math.radians(94)}, start=start)
    assert ei.value.limit == "base column"
    assert "shoulder_lift -> elbow_flex" in ei.value.message


LAMP = """
[[workspace.keep_out]]
name = "lamp"
kind = "box"
min_mm = [40, -50, 170]
max_mm = [100, 50, 225]
"""


def test_jog_and_home_are_checked(tmp_path: Path) -> None:
    cfg = config.load(sim_copy(tmp_path, SO101, append=LAMP))
    arm = Arm.from_config(cfg)
    with arm:
        q = np.zeros(len(arm.names))  # stretched out horizontally
        with pytest.raises(WorkspaceError) as ei:
            arm.plan_jog("shoulder_lift", math.radians(-60), start=q)
        assert "below the floor" in ei.value.message
        # on its way up to the folded rest pose the elbow sweeps through the lamp
        with pytest.raises(WorkspaceError) as ei:
            arm.home_plan_from(q)
        assert ei.value.limit == "lamp" and "elbow_flex" in ei.value.message
        assert writes(arm.bus) == []


def test_interactive_jog_refuses_into_the_table(tmp_path: Path,
                                                captured_buses: list[Any]) -> None:
    res = run("--config", str(SO101), "--dry-run", "jog", "shoulder_lift", "--step", "10",
              input="2" + "-" * 12 + "q")
    assert res.exit_code == 0, res.output
    assert "refused:" in res.stderr and "keep the arm inside its workspace" in res.stderr
    (bus,) = captured_buses
    from armctl.plan.model import joint_map

    jm = joint_map(list(SO.joints))
    idx = [jm.names.index(n) for n in kinematic_joint_names(SO)]
    goals = bus.sim.goal_writes()
    assert goals, "the first steps were allowed"
    for _, g in goals:  # every goal that reached the wire keeps the arm in its workspace
        q = jm.angles_from_dict(g)
        assert not refused(SO, SO_KIN, q[idx])


def test_ik_says_when_its_answer_leaves_the_workspace() -> None:
    res = run("--config", str(SO101), "ik", "200", "0", "--z", "-80")
    assert res.exit_code == 0, res.output
    assert "OUTSIDE THE WORKSPACE" in res.stdout and "below the floor" in res.stdout
    ok = run("--config", str(SO101), "--json", "ik", "200", "0", "--z", "80")
    data = json.loads(ok.stdout)
    assert data["in_workspace"] is True and data["workspace_problem"] is None
    bad = json.loads(run("--config", str(SO101), "--json", "ik", "200", "0", "--z", "-80").stdout)
    assert bad["in_workspace"] is False and "floor" in bad["workspace_problem"]


def test_planar_floor_and_keep_outs(tmp_path: Path) -> None:
    cfg = sim_copy(tmp_path, PLANAR2, append=PLANAR_WS)
    # straight down to (0, -150): the tip crosses the floor y = -60
    res = run("--config", str(cfg), "move-to-xy", "100", "-150")
    assert res.exit_code == 4 and "below the floor (y = -60 mm)" in res.stderr, res.output
    res = run("--config", str(cfg), "move-to-xy", "0", "150")
    assert res.exit_code == 4 and "keep-out 'camera'" in res.stderr, res.output
    res = run("--config", str(cfg), "move-to-xy", "150", "-40")
    assert res.exit_code == 0, res.output


def test_a_joint_starting_in_the_table_may_move_out_never_deeper(tmp_path: Path) -> None:
    arm = so_arm(tmp_path)
    with arm:
        q0 = np.zeros(len(arm.names))
        q0[arm.names.index("shoulder_lift")] = math.radians(-29)  # tip ~ 2 mm into the table
        pts = arm.kinematics.fk(arm.chain_angles(q0))
        assert pts[2] < 0
        out = arm.plan_move_joints({"shoulder_lift": math.radians(-20)}, start=q0)
        assert out.path.steps > 1
        with pytest.raises(WorkspaceError):
            arm.plan_move_joints({"shoulder_lift": math.radians(-35)}, start=q0)


@pytest.mark.parametrize("text, message", [
    ('[workspace]\nz_min_mm = 200\n', "the shoulder"),
    ('[workspace]\ny_min_mm = 0\n', "floor is z_min_mm"),
    ('[workspace]\n[[workspace.keep_out]]\nkind = "sphere"\nradius_mm = 3\n', "unknown keep-out"),
    ('[workspace]\n[[workspace.keep_out]]\nkind = "box"\nmin_mm = [0, 0]\nmax_mm = [1, 1]\n',
     "expected 3 numbers"),
    ('[workspace]\n[[workspace.keep_out]]\nkind = "cylinder"\nradius_mm = 30\nz_min_mm = 0\n'
     'z_max_mm = 10\nheight = 3\n', "unknown key"),
    ('[workspace]\n[[workspace.keep_out]]\nkind = "cylinder"\nradius_mm = 40\nz_min_mm = 100\n'
     'z_max_mm = 130\n', "the shoulder"),
])
def test_bad_workspace_configs_are_refused(tmp_path: Path, text: str, message: str) -> None:
    src = SO101.read_text(encoding="utf-8")
    start = src.index("[workspace]")
    end = src.index("[motion]")
    p = tmp_path / "bad.toml"
    p.write_text(src[:start] + text + "\n" + src[end:], encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        config.load(p)
    assert message in str(ei.value)
    res = run("--config", str(p), "pose")
    assert res.exit_code == 3 and len(error_lines(res)) == 1


def test_rest_pose_outside_the_workspace_is_a_config_error(tmp_path: Path) -> None:
    p = variant(tmp_path, SO101, ('shoulder_lift = "max"', "shoulder_lift = -60"))
    res = run("--config", str(p), "--dry-run", "pose")
    assert res.exit_code == 3, res.output
    assert "rest pose is outside the workspace" in error_lines(res)[0]


def test_fk_says_when_a_posture_is_outside_the_workspace(tmp_path: Path) -> None:
    cfg = str(sim_copy(tmp_path, PLANAR2, append=PLANAR_WS))
    ok = json.loads(run("--config", cfg, "--json", "fk", "0", "0").stdout)
    assert ok["in_workspace"] is True and ok["workspace_problem"] is None
    res = run("--config", cfg, "fk", "-80", "0")  # hanging down: the tip at y = -217 mm
    assert res.exit_code == 0, res.output
    assert "OUTSIDE THE WORKSPACE" in res.stdout and "below the floor" in res.stdout
    bad = json.loads(run("--config", cfg, "--json", "fk", "-80", "0").stdout)
    assert bad["in_workspace"] is False and "floor" in bad["workspace_problem"]


def test_pose_says_when_the_arm_rests_outside_the_workspace(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the simulated arm starts hanging down (tip at (75, -207) mm, under the floor y = -60):
    # put there by hand, or before the floor was configured
    from armctl.arm import connect as connect

    rest = ("rest_pose_deg = { shoulder = 0, elbow = 0 }",
            "rest_pose_deg = { shoulder = -70, elbow = 0 }")
    (tmp_path / "hanging").mkdir()
    hanging = config.load(sim_copy(tmp_path / "hanging", PLANAR2, rest))
    start = connect.assumed_start(hanging)
    monkeypatch.setattr(connect, "assumed_start", lambda cfg: start)
    cfg = str(sim_copy(tmp_path, PLANAR2, append=PLANAR_WS))
    res = run("--config", cfg, "--json", "pose")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["joints_deg"]["shoulder"] == pytest.approx(-70, abs=0.2)
    assert data["in_workspace"] is False and "floor" in data["workspace_problem"]
    res = run("--config", cfg, "pose")
    assert res.exit_code == 0 and "OUTSIDE THE WORKSPACE" in res.stdout, res.output
    monkeypatch.undo()
    clear = json.loads(run("--config", cfg, "--json", "pose").stdout)
    assert clear["in_workspace"] is True and clear["workspace_problem"] is None

