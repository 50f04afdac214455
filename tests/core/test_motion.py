"""Motion planning: limits hold on the sampled path (checked by finite differences), the path ends
exactly at the goal, and a too-short --duration is refused."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.errors import MotionError
from armctl.plan import motion as motion

DT = 0.02


def _fd(path: motion.Path) -> tuple[np.ndarray, np.ndarray]:
    dt = np.diff(path.times)
    vel = np.diff(path.angles, axis=0) / dt[:, None]
    acc = np.diff(vel, axis=0) / dt[1:, None]
    return vel, acc


@given(
    st.lists(st.floats(-2.5, 2.5), min_size=3, max_size=3),
    st.lists(st.floats(-2.5, 2.5), min_size=3, max_size=3),
    st.floats(0.3, 3.0),
    st.floats(1.0, 10.0),
)
@settings(max_examples=150, deadline=None)
def test_joint_move_respects_limits(q0: list[float], q1: list[float], v: float, a: float) -> None:
    vmax = np.full(3, v)
    amax = np.full(3, a)
    p = motion.plan_joint_move(np.array(q0), np.array(q1), vmax, amax, DT)
    assert np.allclose(p.angles[0], q0) and np.allclose(p.angles[-1], q1)
    if p.steps > 2:
        vel, acc = _fd(p)
        assert np.all(np.abs(vel) <= vmax * (1 + 1e-6))
        # sampled acceleration of a trapezoid may exceed a by the sampling of the corner only
        assert np.all(np.abs(acc) <= amax * (1 + 1e-6) + 1e-9)


def test_profile_duration_formula() -> None:
    # 1 rad at 1 rad/s and 1 rad/s^2: triangle, 2 s
    assert motion.Profile(v=1.0, a=1.0).duration == pytest.approx(2.0)
    # trapezoid: 1/v + v/a
    assert motion.Profile(v=0.5, a=2.0).duration == pytest.approx(2.25)
    stretched = motion.Profile(v=0.5, a=2.0).stretched_to(4.0)
    assert stretched.duration == pytest.approx(4.0)


def test_too_short_duration_is_refused() -> None:
    with pytest.raises(MotionError, match="at least"):
        motion.plan_joint_move(np.zeros(2), np.array([1.0, 0.0]), np.ones(2), np.ones(2), DT,
                               duration=0.5)


def test_step_cap_catches_a_jump() -> None:
    path = motion.Path(times=np.array([0, 0.02, 0.04]),
                       angles=np.array([[0.0, 0.0], [0.01, 0.0], [0.5, 0.0]]))
    with pytest.raises(MotionError, match="cap"):
        motion.check_steps(path, max_step=0.1)


def test_line_move_keeps_the_tip_on_the_line() -> None:
    # a Cartesian "arm" that is the identity: tip = q
    def solve(p: np.ndarray, prev: np.ndarray) -> np.ndarray:
        return p.copy()

    p0, p1 = np.array([0.0, 0.0]), np.array([0.1, 0.05])
    path = motion.plan_line_move(p0, p0, p1, solve, np.full(2, 0.2), np.full(2, 1.0), DT,
                                 tip_speed=0.05)
    d = p1 - p0
    for q in path.angles:
        cross = d[0] * q[1] - d[1] * q[0]
        assert abs(cross) < 1e-12
    vel, _ = _fd(path)
    assert np.max(np.linalg.norm(vel, axis=1)) <= 0.05 * (1 + 1e-6)
    assert np.allclose(path.angles[-1], p1)
