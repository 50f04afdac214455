"""Issue 19, unsafe #1: every goal a stream writes is inside the workspace, between poses too.

Teleop's ramped in-between goals, ``arm.follow()`` and ``jog --cartesian`` step the joints one by
one toward a target: between two poses that are both inside the workspace the tip can dip below
the floor (the issue measured 25.6 mm). Here a Hypothesis search over pose pairs, both inside
the SO-101's real workspace (``config/so101.toml``: the floor and the base column), runs each
stream on emulated arms, and judges every goal on the follower's simulated wire: decoded from
the wire's bytes by the config (``joint_map``), put through the kinematic model's FK onto the
planner's checked points (``workspace_points``), and measured against the workspace. Where a
goal would have been outside, the stream holds, counts it and says why.

The pair in ``@example`` is one the code before the fix took 8.6 mm below the floor (on the
SO-101's URDF geometry; measured with the stream's guard switched off).
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, example, given, settings
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.clock import VirtualClock
from armctl.config.loader import ArmConfig
from armctl.errors import WorkspaceError
from armctl.plan.model import build_kinematics, joint_map, kinematic_joint_names, workspace_points
from armctl.teleop.loop import Teleop
from tests.support.teleop import Hand, follower_goals, pair, so101

ROOT = Path(__file__).resolve().parents[2]
CYCLE = 0.004  # s of virtual time per teleop cycle (the real loop runs at ~2-3 ms)
SLACK = 1e-6  # m: the judge's float noise (its FK is not the guard's); a real dip is mm


def real_workspace() -> str:
    """The real SO-101's ``[workspace]`` tables, as written in ``config/so101.toml``."""
    text = (ROOT / "config" / "so101.toml").read_text(encoding="utf-8")
    start = text.index("[workspace]")
    return text[start:text.index("\n[motion]", start)]


CFG = so101(real_workspace())
JM = joint_map(CFG.joints)
KIN = build_kinematics(CFG)
CHAIN = [JM.names.index(n) for n in kinematic_joint_names(CFG)]


def depth(cfg: ArmConfig, qs: np.ndarray) -> float:
    """How far (m) the worst checked point of any of the postures ``qs`` (N, joints) is past the
    floor or into a keep-out (<= 0: all inside)."""
    assert cfg.workspace is not None
    qs = np.atleast_2d(qs)
    if not len(qs):
        return -math.inf
    pts = workspace_points(cfg, KIN, qs[:, CHAIN])
    return float(cfg.workspace.depths(pts.xyz).max())


def wire_depth(arm: Arm) -> tuple[float, int]:
    """(the deepest goal on the arm's wire past a limit, the number of goals)."""
    goals = follower_goals(arm)
    return depth(arm.config, np.array([q for _, q in goals])), len(goals)


def place(arm: Arm, q: np.ndarray) -> None:
    """The emulated servos rest at ``q`` (rad)."""
    for sid, tk in zip(JM.ids, JM.raw_ticks(q), strict=True):
        arm.bus.sim.servo(sid).set("present_position", round(float(tk)))


# a degree inside every joint's usable range (the follower holds a leader beyond it at the edge,
# which is another test's business), and inside the workspace: the poses a person may ask for
_lo = JM.lower + math.radians(1.0)
_hi = JM.upper - math.radians(1.0)
joint_pose = st.tuples(*[st.floats(float(a), float(b)) for a, b in zip(_lo, _hi, strict=True)])


def inside_pose(q: tuple[float, ...]) -> np.ndarray:
    a = np.array(q)
    assume(depth(CFG, a) <= -0.001)  # clearly inside (a mm), as the two poses
    return a


# the code before the fix: 8.6 mm below the floor between these two (degrees), both poses
# clearly inside (27.6 and 17.3 mm); found by FK on the URDF geometry (pose pairs whose
# joint-space ramp dips through the floor and not into the base column) and measured on the
# wire with ``WorkspaceGuard.for_model`` returning None. (The segment model's pair, (65.7, 11.6,
# -39.4, -15.9, 97.4, 58.2) -> (97.4, -25.1, 9.8, 17.1, 106.7, 8.0), does not dip on the URDF.)
UNSAFE_A = tuple(math.radians(v) for v in (51.9, -6.3, 57.1, -6.0, -17.1, 84.6))
UNSAFE_B = tuple(math.radians(v) for v in (76.5, 2.1, 54.5, 65.2, 62.4, 59.7))
# jog --cartesian's start: the jaw tip 18 mm above the table, 387 mm out; 50 mm steps in toward
# the base at that height: the fourth (tip 187 mm out) ramps the joints through a dip below the
# floor (10.9 mm on the wire with the guard off; held 0.2 mm above it with the guard). Found by
# FK on the URDF geometry; the segment model's UNSAFE_A was such a start there
JOG_START = tuple(math.radians(v) for v in (-4.4, 60.4, -25.3, -1.7, 75.5, 28.9))



def search(examples: int) -> settings:
    """Hypothesis settings: no deadline (a busy machine), and no shrinking (a failure prints
    its example; shrinking a teleop example took minutes)."""
    return settings(max_examples=examples, deadline=None,
                    phases=[Phase.explicit, Phase.reuse, Phase.generate],
                    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


def travel_time(arm_cfg: ArmConfig, a: np.ndarray, b: np.ndarray, dt: float) -> float:
    """Generously, how long the ramp takes from ``a`` to ``b`` (s): each joint at its top speed
    (or the per-step cap, whichever is lower), plus the time to speed up and slow down, twice
    over, plus half a second."""
    from armctl.plan.model import ArmModel

    m = ArmModel.from_config(arm_cfg)
    v = np.minimum(m.vmax, arm_cfg.motion.max_step / dt)
    t = np.abs(b - a) / v + 2 * v / m.amax
    return float(2 * t.max() + 0.5)


def teleop_jump(a: np.ndarray, b: np.ndarray) -> tuple[Teleop, Arm, list]:
    """Both arms rest at ``a``; the hand jumps the leader to ``b`` (a fast gesture) and keeps it
    there; teleop runs until the follower can have arrived (``travel_time``, in virtual time).
    The follower's wire holds only the stream."""
    seconds = travel_time(CFG, a, b, CYCLE)
    la, fa, clock = pair(leader_cfg=CFG, follower_cfg=CFG)
    seen: list = []
    la.open()
    fa.open()
    place(la, a)
    place(fa, a)
    t_jump = [math.inf]
    tele = Teleop(la, fa, leader_hook=Hand(la, lambda t: b if t >= t_jump[0] else a),
                  on_status=seen.append, status_hz=1e9)
    tele.prepare()
    t_jump[0] = clock.now()
    fa.bus.sim.clear_trace()
    end = clock.now() + seconds
    while clock.now() < end:
        tele.cycle()
        clock.advance(CYCLE)
    la.close()
    fa.close()
    return tele, fa, seen


@given(joint_pose, joint_pose)
@example(UNSAFE_A, UNSAFE_B)
@search(12)  # each a few thousand emulated bus cycles (1-3 s)
def test_teleop_never_writes_a_goal_outside_the_workspace(
    qa: tuple[float, ...], qb: tuple[float, ...]
) -> None:
    a, b = inside_pose(qa), inside_pose(qb)
    tele, fa, seen = teleop_jump(a, b)
    worst, n = wire_depth(fa)
    assert n > 0
    assert worst <= SLACK, f"a goal {worst * 1000:.2f} mm past the workspace"
    held = tele.stream.workspace_holds
    counted = tele.summary().saturated.get("workspace", 0)
    said = [s.workspace for s in seen if s.workspace]
    if held:  # a goal was not written: the summary counts it and the status said why
        assert counted >= held
        assert any("next goal" in w and "held at the last goal inside" in w for w in said)
    else:  # nothing held: the follower went all the way to the leader
        assert counted == 0
        assert np.max(np.abs(follower_goals(fa)[-1][1] - b)) < math.radians(0.5)


def test_the_unsafe_pair_is_held_counted_and_said() -> None:
    """The regression by itself, in words: held at the floor, not 8 mm under it."""
    tele, fa, seen = teleop_jump(np.array(UNSAFE_A), np.array(UNSAFE_B))
    worst, _ = wire_depth(fa)
    assert worst <= SLACK
    assert worst > -0.002  # it went right down to the floor, held there: not stopped early
    assert tele.stream.workspace_holds > 0
    assert tele.summary().saturated["workspace"] >= tele.stream.workspace_holds
    said = next(s.workspace for s in seen if s.workspace)
    assert "below the floor" in said and "at the stream's next goal" in said


# found by the search below: held on the way there and, from the hold, on the way back (rad)
BACK_HELD_A = (-1.4055058307830115, 0.0, 1.557506629017347, 1.0859670705372564,
               1.187988367205853, -0.14028733390391102)
BACK_HELD_B = (-1.3768266648421297, 0.9465972755572454, -1.6545721308906243, 1.612395978849128,
               1.0434509634917566, 0.0)


@given(joint_pose, joint_pose)
@example(UNSAFE_A, UNSAFE_B)
@example(BACK_HELD_A, BACK_HELD_B)
@search(60)
def test_follow_never_writes_a_goal_outside_the_workspace(
    qa: tuple[float, ...], qb: tuple[float, ...]
) -> None:
    a, b = inside_pose(qa), inside_pose(qb)
    with Arm.from_config(CFG, clock=VirtualClock()) as arm:
        place(arm, a)
        arm.bus.sim.clear_trace()
        with arm.follow(thread=False) as f:
            f.set_vector(b)  # inside: taken
            try:
                f.wait(timeout=30.0)
                refused = None
            except WorkspaceError as exc:
                refused = exc
            worst, _ = wire_depth(arm)
            assert worst <= SLACK, f"a goal {worst * 1000:.2f} mm past the workspace"
            if refused is None:
                assert f.workspace_holds == 0
                assert np.max(np.abs(f.q_cmd - b)) < math.radians(0.1)
            else:  # held where the next goal would have left it, and said so
                assert f.workspace_holds > 0
                assert "at the stream's next goal" in refused.message
                assert "holds at its last goal inside" in refused.message
                assert f.settled and np.array_equal(f.target, f.q_cmd)  # target dropped
                assert f.workspace_hold == refused.message
                held_goals = len(follower_goals(arm))
                f.set_vector(a)  # a new target: the stream goes on, back toward the start
                try:
                    f.wait(timeout=30.0)
                    assert f.workspace_hold is None
                except WorkspaceError as back:
                    # the way back is not the way there: each joint ramps on its own, so the
                    # way back from the hold is another joint path, and on the URDF arm it may
                    # graze the base column too (found by this search: 5 goals back, then held
                    # 0.1 mm outside the column). Then it is held and said again, after moving
                    assert "holds at its last goal inside" in back.message
                    assert f.workspace_hold == back.message
                assert len(follower_goals(arm)) > held_goals  # it went on from the hold
                assert wire_depth(arm)[0] <= SLACK


def test_a_threaded_follow_holds_and_wait_says_why() -> None:
    from armctl.clock import RealClock

    with Arm.from_config(CFG, clock=RealClock()) as arm:
        place(arm, np.array(UNSAFE_A))
        arm.bus.sim.clear_trace()
        with arm.follow() as f:
            f.set_vector(np.array(UNSAFE_B))
            with pytest.raises(WorkspaceError,
                               match=r"at the stream's next goal, .* below the floor"):
                f.wait(timeout=60.0)
        assert wire_depth(arm)[0] <= SLACK


jog_keys = st.text(alphabet="xXyYzZpP[]", max_size=14)


@given(joint_pose, jog_keys)
@example(JOG_START, "[[zzzzpppzzz")
@search(50)
def test_jog_cartesian_never_writes_a_goal_outside_the_workspace(
    qa: tuple[float, ...], keys: str
) -> None:
    from armctl.cli.jog_cartesian import jog_cartesian

    a = inside_pose(qa)
    with Arm.from_config(CFG, clock=VirtualClock()) as arm:
        place(arm, a)
        arm.bus.sim.clear_trace()
        err, out = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                jog_cartesian(arm, 0.02, io.StringIO(keys + "q"))
            except WorkspaceError:
                pytest.fail("a workspace refusal must not end the jog session")
        worst, _ = wire_depth(arm)
        assert worst <= SLACK, f"a goal {worst * 1000:.2f} mm past the workspace"
        said = [ln for ln in err.getvalue().splitlines() if "at the stream's next goal" in ln]
        assert all("holds at its last goal inside" in ln for ln in said)


def test_jog_cartesian_stops_at_the_edge_says_so_and_steps_on_from_there() -> None:
    from armctl.cli.jog_cartesian import jog_cartesian

    with Arm.from_config(CFG, clock=VirtualClock()) as arm:
        place(arm, np.array(JOG_START))
        arm.bus.sim.clear_trace()
        err, out = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            jog_cartesian(arm, 0.02, io.StringIO("]]xxxxq"))  # 50 mm steps toward the base
        assert wire_depth(arm)[0] <= SLACK
        held = [ln for ln in err.getvalue().splitlines() if "at the stream's next goal" in ln]
        assert len(held) == 1 and "below the floor" in held[0]
        # after the hold the status shows where the tip stopped: the last goal's tip, by FK
        last = out.getvalue().strip().splitlines()[-1]
        q = follower_goals(arm)[-1][1]
        tip = np.asarray(KIN.fk(q[CHAIN])) * 1000
        shown = [float(v) for v in last.split("(")[1].split(")")[0].split(",")]
        assert np.allclose(shown, tip, atol=0.3)  # a tick's rounding apart


def test_the_cli_dry_run_never_writes_a_goal_outside_the_workspace(
    tmp_path: Path, captured_buses: list, monkeypatch: pytest.MonkeyPatch
) -> None:
    """End to end: ``armctl teleop --dry-run`` with the real SO-101 workspace on the follower,
    the dry run's scripted hand on the leader (it sweeps every joint), in real time; every goal
    on the follower's wire judged, and the holds in the summary."""
    from typer.testing import CliRunner

    from armctl.bus.sim.wire import SimWire
    from armctl.cli.main import app
    from tests.support.teleop import demo_text

    # the dry run switches its wires' traces off (an endless run must not grow one): kept on
    # here, for 12 s, so that every goal can be judged
    monkeypatch.setattr(SimWire, "record_trace", property(lambda self: True,
                                                          lambda self, value: None),
                        raising=False)

    lead = tmp_path / "leader.toml"
    lead.write_text(demo_text())
    foll = tmp_path / "follower.toml"
    foll.write_text(demo_text() + "\n" + real_workspace() + "\n")
    # the hand's sweep (``teleop.hand.ScriptedHand``) first takes the URDF arm's follower past
    # the floor 9.0-10.2 s after it starts (42.8 mm deep at 9.7 s: its poses by FK); the
    # segment model's follower got there within 8 s. 12 s: the whole dip and some to spare
    res = CliRunner().invoke(app, ["--json", "teleop", "--leader", str(lead), "--follower",
                                   str(foll), "--dry-run", "--seconds", "12"])
    assert res.exit_code == 0, res.output
    goals = max((b.sim.goal_writes() for b in captured_buses), key=len)  # the follower's
    assert len(goals) > 100
    arm_cfg = so101(real_workspace())
    jm = joint_map(arm_cfg.joints)
    qs = np.array([jm.to_angles([g[sid] for sid in jm.ids]) for _, g in goals
                   if set(g) == set(jm.ids)])
    worst = depth(arm_cfg, qs)
    assert worst <= SLACK, f"a goal {worst * 1000:.2f} mm past the workspace"
    import json

    summary = json.loads(res.stdout.strip().splitlines()[-1])
    # the hand's sweep takes the follower to the floor: held there, and counted
    assert summary["saturated_cycles"].get("workspace", 0) > 0


PLANAR_WS = ('[workspace]\ny_min_mm = -50\nlink_step_mm = 7\n'
             '[[workspace.keep_out]]\nname = "camera mount"\nkind = "box"\n'
             'min_mm = [-40, 120]\nmax_mm = [40, 200]\n'
             '[[workspace.keep_out]]\nname = "post"\nkind = "cylinder"\n'
             'center_mm = [-80, 30]\nradius_mm = 25\n')


def guard_configs() -> list[ArmConfig]:
    from armctl.config import loader as config

    planar = (ROOT / "config" / "planar-3link.toml").read_text(encoding="utf-8")
    planar = planar.replace("needs_calibration = true", "needs_calibration = false")
    return [CFG, config.loads(planar + "\n" + PLANAR_WS)]


@pytest.mark.parametrize("cfg", guard_configs(), ids=["so101", "planar-3link"])
def test_the_guard_checks_the_planner_s_points_and_agrees_with_it(cfg: ArmConfig) -> None:
    """The stream's fast check (``WorkspaceGuard``) is the planner's: the same points, in the
    same order, from the model's own FK; and the same verdict as ``Planner.check_workspace``
    on a path from the stream's start, for random postures of a yaw and a planar arm."""
    from armctl.plan.guard import WorkspaceGuard
    from armctl.plan.model import ArmModel
    from armctl.plan.motion import Path as MotionPath
    from armctl.plan.planner import Planner

    model = ArmModel.from_config(cfg)
    guard = WorkspaceGuard.for_model(model)
    assert guard is not None and guard.fast  # the one-matrix-product path, not the fallback
    planner = Planner(model)
    rng = np.random.default_rng(19)
    lo, hi = model.joints.lower, model.joints.upper
    start = np.array([model.rest_pose[n] for n in model.names])
    guard.start(start)
    disagreements = outside = 0
    for _ in range(400):
        q = rng.uniform(lo, hi)
        mine = guard.points(q)
        theirs = model.workspace_points(model.chain_angles_batch(q)).xyz[0]
        assert mine.shape == theirs.shape
        assert np.abs(mine - theirs).max() < 1e-12
        path = MotionPath(times=np.array([0.0, 0.1]), angles=np.vstack([start, q]),
                          tips=np.zeros((2, model.dims)))
        try:
            planner.check_workspace(path)
            planned_ok = True
        except WorkspaceError:
            planned_ok = False
        outside += not planned_ok
        disagreements += planned_ok != guard.step_ok(q)
        if not guard.step_ok(q):
            assert "at the next goal" in guard.reason(q, "at the next goal", from_start=True)
    assert disagreements == 0
    assert 20 < outside < 380  # both verdicts were exercised
