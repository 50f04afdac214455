"""Radians <-> ticks: exact round trips, direction, and refusal (never clamping) at the limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.errors import JointLimitError
from armctl.plan.joints import Joint, JointMap


def _map(direction: int = 1, zero: int = 2048, lo: float = -90, hi: float = 90) -> JointMap:
    return JointMap([
        Joint("a", 1, zero, direction, 4096.0, math.radians(lo), math.radians(hi), 0, 4095),
        Joint("b", 2, 1000, -direction, 4096.0, math.radians(-45), math.radians(45), 0, 4095),
    ])


def test_known_values() -> None:
    jm = _map()
    ticks = jm.to_ticks(np.radians([90.0, 45.0]))
    assert ticks.tolist() == [2048 + 1024, 1000 - 512]
    assert jm.ticks_dict(np.radians([0.0, 0.0])) == {1: 2048, 2: 1000}


@given(st.floats(-90, 90), st.floats(-45, 45), st.sampled_from([1, -1]),
       st.integers(1100, 3000))
@settings(max_examples=200, deadline=None)
def test_round_trip_within_half_a_tick(a: float, b: float, d: int, zero: int) -> None:
    jm = _map(direction=d, zero=zero)
    q = np.radians([a, b])
    back = jm.to_angles(jm.to_ticks(q))
    assert np.all(np.abs(back - q) <= 0.5 * jm.tick_step() + 1e-12)


def test_direction_flips_the_sign_of_the_tick_change() -> None:
    up = _map(direction=1).to_ticks(np.radians([10.0, 0.0]))[0]
    down = _map(direction=-1).to_ticks(np.radians([10.0, 0.0]))[0]
    assert up > 2048 > down


@pytest.mark.parametrize("bad", [[91.0, 0.0], [0.0, -46.0], [float("nan"), 0.0]])
def test_out_of_range_is_refused_and_names_the_joint(bad: list[float]) -> None:
    jm = _map()
    with pytest.raises(JointLimitError) as info:
        jm.to_ticks(np.radians(bad))
    assert info.value.joint in ("a", "b")
    assert repr(info.value.joint) in str(info.value)


def test_a_path_is_checked_row_by_row() -> None:
    jm = _map()
    path = np.radians([[0, 0], [45, 10], [95, 10]])
    with pytest.raises(JointLimitError, match="step 2"):
        jm.to_ticks(path)


def test_hold_allows_a_tick_of_slack_but_not_more() -> None:
    jm = _map()
    one_tick = float(jm.tick_step()[0])
    hold = jm.hold_ticks(np.array([math.radians(90) + one_tick, 0.0]))
    assert hold[1] == 2048 + 1024 + 1  # held where it is (holding moves nothing)
    with pytest.raises(JointLimitError):
        jm.hold_ticks(np.array([math.radians(95), 0.0]))
