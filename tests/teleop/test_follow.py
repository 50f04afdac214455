"""The streaming API: targets at any rate, followed within the limits, never switching posture."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from armctl.arm.core import Arm
from armctl.arm.follow import _posture
from armctl.clock import RealClock, VirtualClock
from armctl.errors import JointLimitError, KinematicsError, WorkspaceError
from tests.support.teleop import follower_goals, segment_so101, so101


def yaw_arm(clock: object | None = None) -> Arm:
    return Arm.from_config(so101(), clock=clock or VirtualClock())  # type: ignore[arg-type]


def check_steps(arm: Arm) -> None:
    goals = follower_goals(arm)
    cap = arm.config.motion.max_step
    tick = arm.joints.tick_step()
    for (_, q0), (_, q1) in itertools.pairwise(goals):
        assert np.all(np.abs(q1 - q0) <= np.minimum(cap, arm.vmax * arm.dt) + tick)
    half = 0.5 * tick + 1e-9  # a goal is whole ticks: an edge rounds to the nearest one
    for _, q in goals:
        assert np.all(q >= arm.joints.lower - half) and np.all(q <= arm.joints.upper + half)


@pytest.mark.parametrize(
    ("a", "b", "pitch"),
    [((0.20, -0.12, 0.12), (0.20, 0.12, 0.12), None),     # across the front, yaw sweeping
     ((0.20, -0.12, 0.12), (0.20, 0.12, 0.12), math.radians(-45)),  # ... with the tool pitched
     ((0.15, 0.02, 0.20), (0.26, 0.02, 0.08), None),      # out and down
     ((0.13, 0.10, 0.12), (0.12, -0.08, 0.17), None)],    # close to the base
    ids=["across", "across-pitched", "out-down", "near-base"],
)
def test_a_stream_along_a_line_never_switches_branch(
    a: tuple[float, ...], b: tuple[float, ...], pitch: float | None
) -> None:
    with yaw_arm() as arm:
        arm.move_joints({"elbow_flex": math.radians(60), "shoulder_lift": math.radians(-30)})
        arm.bus.sim.clear_trace()
        with arm.follow(thread=False) as f:
            first = None
            for s in np.linspace(0.0, 1.0, 120):
                p = np.array(a) + s * (np.array(b) - np.array(a))
                f.set_tip(p, pitch=pitch)
                q = f.target
                assert np.linalg.norm(arm.tip(q) - p) < 1e-6  # IK checked by FK
                post = _posture(arm, q)
                first = first or post
                assert post == first  # same elbow side, same reach side, all the way
                for _ in range(2):
                    f.step()
                    arm.clock.sleep(arm.dt)
            f.wait()
        check_steps(arm)
        final = follower_goals(arm)[-1][1]
        assert np.linalg.norm(arm.tip(final) - np.array(b)) < 2e-3


def test_a_target_only_the_other_posture_reaches_is_refused_and_the_stream_goes_on() -> None:
    with yaw_arm() as arm, arm.follow(thread=False) as f:
        f.set_tip([0.2, 0.0, 0.15])
        before = f.target.copy()
        with pytest.raises(KinematicsError):
            f.set_tip([-0.25, 0.0, 0.15])  # behind the base: only a turned-round posture
        assert np.array_equal(f.target, before)
        with pytest.raises(JointLimitError, match="elbow_flex"):
            f.set_joints({"elbow_flex": math.radians(120)})
        assert np.array_equal(f.target, before)
        f.set_tip([0.2, 0.05, 0.15])  # still following


def test_a_far_target_is_reached_along_a_ramp_not_a_jump() -> None:
    with yaw_arm() as arm:
        with arm.follow(thread=False) as f:
            f.set_joints({"shoulder_pan": math.radians(80), "gripper": math.radians(70)})
            f.wait()
        goals = follower_goals(arm)
        assert len(goals) > 50
        check_steps(arm)
        assert math.degrees(goals[-1][1][0]) == pytest.approx(80, abs=0.1)


def test_the_background_thread_follows_at_any_rate() -> None:
    with yaw_arm(RealClock()) as arm:
        arm.bus.sim.clear_trace()
        with arm.follow() as f:
            for k in range(5):  # a slow, irregular producer
                f.set_joints({"wrist_flex": math.radians(4.0 * (k + 1))})
                arm.clock.sleep(0.03)
            f.wait(timeout=5.0)
        check_steps(arm)
        assert math.degrees(arm.read_vector()[3]) == pytest.approx(20, abs=1.0)


def test_a_target_outside_the_workspace_is_refused() -> None:
    # the floor at the table (z = 0): on the URDF the base frame is on the table, and a floor
    # above a frame that never moves is refused at load, so the refused target is under the
    # table (reachable: the tip goes there by IK, only the workspace refuses it)
    arm = Arm.from_config(so101("[workspace]\nz_min_mm = 0\n"), clock=VirtualClock())
    with arm, arm.follow(thread=False) as f:
        f.set_tip([0.2, 0.0, 0.10])
        before = f.target.copy()
        with pytest.raises(WorkspaceError, match=r"at the stream's target, .* below the floor"):
            f.set_tip([0.2, 0.0, -0.03])
        assert np.array_equal(f.target, before)


def test_a_joint_resting_a_hair_outside_its_range_is_ramped_back_not_pulled() -> None:
    with yaw_arm() as arm:
        jm = arm.joints
        k = arm.names.index("elbow_flex")
        sid = jm.ids[k]
        over = round(jm.zero[k] + jm.sign[k] * jm.scale[k] * jm.upper[k]) + 1
        arm.bus.sim.servo(sid).set("present_position", over)  # a tick past its max
        arm.bus.sim.clear_trace()
        with arm.follow(thread=False) as f:
            f.set_joints({"elbow_flex": math.radians(60)})
            f.wait()
        goals = [g for _, g in arm.bus.sim.goal_writes()]
        engaged = goals[0][sid]
        assert over - 1 <= engaged <= over  # held where it rests (or at the edge, a tick in)
        assert all(g[sid] <= engaged for g in goals)  # never further out than that
        first = next(g[sid] for g in goals[1:] if g[sid] != engaged)
        assert engaged - first <= 2  # back in along the ramp from rest, not by a jump


@pytest.mark.parametrize("pitch", [None, 0.0], ids=["free-pitch", "level"])
def test_a_stream_from_the_straight_arm_keeps_the_side_it_first_took(
    pitch: float | None,
) -> None:
    # a segment-described SO-101's zero pose is the arm straight out: an elbow of neither side
    # (on its URDF no tick is exactly straight). In and up, back to straight, then in and down:
    # the elbow stays on the side the stream first took (it flipped to the other one on the
    # way down before the posture was fixed there)
    arm = Arm.from_config(segment_so101(), clock=VirtualClock())
    with arm, arm.follow(thread=False) as f:
        tip0 = arm.tip(f.q_cmd)
        assert _posture(arm, f.q_cmd)[0] == 0.0  # straight: the premise
        ks = [*range(40), *range(40, 0, -1)]
        line = [tip0 + np.array([-0.002 * k, 0.0, 0.0005 * k]) for k in ks]
        line += [tip0 + np.array([-0.002 * k, 0.0, -0.0005 * k]) for k in range(40)]
        sides = []
        for p in line:
            try:
                f.set_tip(p, pitch=pitch)
            except KinematicsError:
                continue  # refused: reachable only on the other side; the stream goes on
            q = f.target
            assert np.linalg.norm(arm.tip(q) - p) < 1e-6  # IK checked by FK
            sides.append(_posture(arm, q)[0])
        taken = [s for s in sides if s != 0.0]
        assert taken and len(set(taken)) == 1, sides


def test_a_threaded_stream_on_a_simulated_arm_arrives_paced_in_real_time() -> None:
    # a simulated arm's clock is virtual (it moves when somebody sleeps on it): the README's
    # stream on a dry-run arm must still arrive (wait() timed out in virtual seconds before)
    # and step at the control rate, not as fast as the thread can spin
    import time

    with yaw_arm() as arm:
        arm.bus.sim.clear_trace()
        with arm.follow() as f:
            t0 = time.monotonic()
            f.set_tip([0.30, 0.05, 0.15])
            f.wait(timeout=5.0)
            elapsed = time.monotonic() - t0
            steps = f.steps_written
        assert np.linalg.norm(arm.tip(arm.read_vector()) - [0.30, 0.05, 0.15]) < 2e-3
        check_steps(arm)
        # about control_hz steps a second of real time (generous bounds: a loaded machine)
        assert steps <= arm.config.motion.control_hz * elapsed * 1.5 + 5
