"""The arm as numbers (``ArmModel``), the planner on its own (``Planner(model)``), the one
radians <-> ticks formula, and the kinematic models' Protocol."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.arm.connect import make_bus
from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.kinematics import KinematicModel, PlanarChain, YawArm
from armctl.plan.joints import angle_at, degrees_at, ticks_at, ticks_per_rad
from armctl.plan.model import ArmModel, build_kinematics, kinematic_joint_names
from armctl.plan.planner import Planner
from tests.support.arm import ROOT

SO101 = ROOT / "config" / "so101.toml"


def _rest(model: ArmModel) -> np.ndarray:
    return np.array([model.rest_pose[n] for n in model.names])


def test_the_planner_plans_without_an_arm_or_a_bus() -> None:
    """Planner(model) needs nothing but numbers and a start pose, and plans exactly what the
    Arm (which reads that pose from the servos) plans from the same pose."""
    cfg = config.load(SO101)
    model = ArmModel.from_config(cfg)
    q0 = _rest(model)
    target = [0.20, 0.05, 0.10]
    alone = Planner(model).plan_move_to(target, start=q0)
    # independent check: the config's own kinematics put the last sample on the target
    names = kinematic_joint_names(cfg)
    idx = [cfg.joints.index(cfg.joint(n)) for n in names]
    tip = build_kinematics(cfg).fk(alone.goal[idx])
    assert np.abs(np.asarray(tip) - target).max() < 1e-6
    with Arm(cfg, make_bus(cfg, simulate=True)) as arm:
        via_arm = arm.plan_move_to(target, start=q0)
    assert np.array_equal(alone.ticks, via_arm.ticks)
    assert np.array_equal(alone.path.times, via_arm.path.times)


def test_a_jog_adds_to_the_last_goal_only_when_the_servo_sits_near_it() -> None:
    model = ArmModel.from_config(config.load(SO101))
    planner = Planner(model)
    q0 = _rest(model)
    i = model.names.index("elbow_flex")
    # the SO-101 rests with the elbow on its upper stop (URDF convention): jog away from it
    delta = math.radians(-3.0)
    near, far = q0.copy(), q0.copy()
    near[i] -= 0.5 * model.motion.arrival_tolerance  # settled a little short of it
    far[i] -= 3.0 * model.motion.arrival_tolerance  # moved by hand since
    assert planner.plan_jog("elbow_flex", delta, start=q0, last_goal=near).goal[i] == \
        pytest.approx(near[i] + delta, abs=1e-12)
    assert planner.plan_jog("elbow_flex", delta, start=q0, last_goal=far).goal[i] == \
        pytest.approx(q0[i] + delta, abs=1e-12)
    assert planner.plan_jog("elbow_flex", delta, start=q0).goal[i] == \
        pytest.approx(q0[i] + delta, abs=1e-12)


def test_the_model_is_built_once_and_does_not_change() -> None:
    cfg = config.load(SO101)
    model = ArmModel.from_config(cfg)
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.dt = 0.5  # type: ignore[misc]
    # per-joint limits: the joint's own, else the arm's default
    for j, v, a in zip(cfg.joints, model.vmax, model.amax, strict=True):
        assert v == (j.max_speed or cfg.motion.max_speed)
        assert a == (j.max_accel or cfg.motion.max_accel)
    assert model.dt == pytest.approx(1.0 / cfg.motion.control_hz)
    assert [model.names[i] for i in model.chain_idx] == list(model.chain_names)
    assert model.gripper is not None and model.gripper.name == cfg.gripper.name  # type: ignore[union-attr]


@given(st.floats(-math.pi, math.pi), st.integers(0, 4095), st.sampled_from([1, -1]),
       st.sampled_from([4096.0, 1024.0, 4000.0, 4096.5]))
@settings(max_examples=200, deadline=None)
def test_the_formula_round_trips_and_agrees_in_degrees(angle: float, zero: int, d: int,
                                                       tpt: float) -> None:
    k = ticks_per_rad(tpt)
    t = ticks_at(angle, float(zero), float(d), k)
    assert angle_at(t, float(zero), float(d), k) == pytest.approx(angle, abs=1e-12)
    assert degrees_at(t, zero, d, tpt) == pytest.approx(math.degrees(angle), abs=1e-9)
    # one turn is ticks_per_turn ticks
    assert ticks_at(angle + 2 * math.pi, float(zero), float(d), k) - t == \
        pytest.approx(d * tpt, rel=1e-12)


def test_every_kinematic_model_offers_the_protocol() -> None:
    planar = PlanarChain([0.12, 0.10], [(-1.5, 1.5), (-2.5, 2.5)])
    yaw = YawArm([0.116, 0.135, 0.06], 0.12, wrist_roll=True)
    assert isinstance(planar, KinematicModel) and isinstance(yaw, KinematicModel)
    assert isinstance(build_kinematics(config.load(SO101)), KinematicModel)
    # a planar chain's tracking solve is its nearest-posture solve from the seed
    seed = np.array([0.3, 0.8])
    target = planar.fk(seed + 0.01)
    q = planar.ik_track(target, seed)
    assert np.abs(planar.fk(q) - target).max() < 1e-9
    assert np.abs(q - seed).max() < 0.05
