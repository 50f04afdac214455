from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.calibration.unwrap import MARGIN, RangeTracker, Unwrapper, WrapError, plan_homing

M = 4096


@settings(max_examples=200, deadline=None)
@given(start=st.integers(0, M - 1), steps=st.lists(st.integers(-2000, 2000), max_size=60))
def test_unwrapper_follows_any_walk_slower_than_half_a_turn(start: int, steps: list[int]) -> None:
    u = Unwrapper(start, M)
    true = start
    for s in steps:
        true += s
        assert u.update(true % M) == true


def test_tracker_range_across_the_wrap() -> None:
    t = RangeTracker(4090)
    for r in (4095, 3, 10, 4000, 3990):
        t.update(r)
    assert (t.lo, t.hi) == (3990, 4106)


@settings(max_examples=300, deadline=None)
@given(old=st.integers(-2047, 2047), raw_lo=st.integers(0, M - 1), span=st.integers(0, 4000))
def test_feetech_plan_puts_any_range_inside_the_encoder(old: int, raw_lo: int, span: int) -> None:
    # the servo's law: present = (raw - offset) mod 4096; the readings, unwrapped
    first = (raw_lo - old) % M
    lo, hi = first, first + span
    plan = plan_homing("feetech", lo, hi, old, offset_limit=2047)
    assert plan.offset is not None and -2047 <= plan.offset <= 2047
    for d in range(0, span + 1, max(1, span // 17)):
        raw = (raw_lo + d) % M
        reported = (raw - plan.offset) % M
        assert reported == lo + d + plan.shift  # the servo reports exactly the mapped ticks
        assert 0 <= reported <= M - 1
    if plan.changed:  # re-centred only when the range did not fit with margin
        assert abs((lo + hi) / 2 + plan.shift - M / 2) <= 1.5
    if span <= M - 1 - 2 * MARGIN and not plan.changed:
        assert lo + plan.shift >= MARGIN and hi + plan.shift <= M - 1 - MARGIN


@settings(max_examples=300, deadline=None)
@given(old=st.integers(-1024, 1024), raw_lo=st.integers(0, M - 1), span=st.integers(0, 4000))
def test_dynamixel_plan_fits_or_refuses(old: int, raw_lo: int, span: int) -> None:
    lo = raw_lo + old  # present = raw + offset
    hi = lo + span
    crosses = raw_lo + span > M - 1
    if crosses:
        with pytest.raises(WrapError, match="re-seat"):
            plan_homing("dynamixel", lo, hi, old)
        return
    plan = plan_homing("dynamixel", lo, hi, old)
    assert plan.offset is not None
    for d in (0, span):
        reported = raw_lo + d + plan.offset
        assert reported == lo + d + plan.shift
        assert 0 <= reported <= M - 1


def test_more_than_a_turn_is_refused() -> None:
    with pytest.raises(WrapError, match="more than one encoder turn"):
        plan_homing("feetech", 0, 4200, 0)


def test_model_without_offset_register_must_be_reseated() -> None:
    with pytest.raises(WrapError, match="no homing offset"):
        plan_homing("feetech", 1000, 1100, None, modulus=1024)
    assert plan_homing("feetech", 100, 900, None, modulus=1024).shift == 0
