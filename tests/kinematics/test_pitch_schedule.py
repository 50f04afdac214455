"""``plan.pitch.smooth_deviation``: the held pitch schedule is smoothed without ever becoming
shallower than the pitches found to hold, and keeps its ends (the present pose, the goal)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.plan.pitch import smooth_deviation


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 0.5), min_size=3, max_size=80), st.integers(1, 8),
       st.sampled_from([-1.0, 1.0]))
def test_never_shallower_and_the_ends_kept(depth: list[float], radius: int, side: float) -> None:
    n = len(depth)
    linear = np.linspace(-1.0, 0.5, n)
    dev = side * np.array(depth)
    dev[0] = 0.0  # the present pose is on the schedule
    held = linear + dev
    out = smooth_deviation(held, linear, radius) - linear
    assert np.all(side * out >= side * dev - 1e-12)  # at least as deep, on the same side
    assert abs(out[0]) < 1e-12 and abs(out[-1] - dev[-1]) < 1e-12
    assert np.all(side * out <= max(depth) + 1e-12)  # never deeper than the deepest found


def test_jitter_is_smoothed() -> None:
    rng = np.random.default_rng(1)
    n = 200
    linear = np.zeros(n)
    dev = -np.minimum(np.arange(n), n - 1 - np.arange(n)) * 0.002 - rng.uniform(0, 0.01, n)
    dev[0] = dev[-1] = 0.0
    out = smooth_deviation(linear + dev, linear, 5)
    inner = slice(20, n - 20)
    assert np.abs(np.diff(out[inner], 2)).max() < 0.5 * np.abs(np.diff(dev[inner], 2)).max()
