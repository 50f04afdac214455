"""The scalar pitch search's speed shortcuts (issue 21) change no answer.

``down_window`` lets the search skip the elbow-down posture with one comparison: it must never
exclude an elbow magnitude whose down angle ``wrap_scalar`` would accept. The search's set-up is
``arcs``, ``shoulder_can`` and ``sub_arc`` written inline: a target they reject must come back
None, and one that the inline version accepts must have been accepted by them.
"""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.kinematics import PlanarChain, free3, free3_setup
from armctl.kinematics._common import wrap_scalar
from tests.support.kin_strategies import chain_case

FAST = settings(max_examples=300, deadline=None)

angles = st.floats(-7.0, 7.0)


@FAST
@given(lo=angles, width=st.floats(0.0, 7.0), a=st.floats(0.0, math.pi), ref=angles)
def test_the_down_window_never_excludes_an_elbow_the_wrap_accepts(lo, width, a, ref):
    hi = lo + width
    w_lo, w_hi = free3_setup.down_window(lo, hi)
    accepted = wrap_scalar(a, ref, lo, hi) is not None
    if accepted:
        assert w_lo <= a <= w_hi


@FAST
@given(lo=angles, width=st.floats(0.0, 7.0), a=st.floats(0.0, math.pi))
def test_the_down_window_excludes_what_no_whole_turn_brings_inside(lo, width, a):
    hi = lo + width
    w_lo, w_hi = free3_setup.down_window(lo, hi)
    if not w_lo <= a <= w_hi:
        # no equivalent of a within the limits: the skip is a real refusal, not a guess
        k = round((0.5 * (lo + hi) - a) / (2 * math.pi))
        assert all(not lo - 1e-9 <= a + 2 * math.pi * j <= hi + 1e-9
                   for j in range(k - 2, k + 3))


@settings(max_examples=200, deadline=None)
@given(case=chain_case(3), elbow=st.sampled_from(["nearest", "up", "down"]),
       scale=st.floats(0.0, 1.3))
def test_the_inline_set_up_refuses_what_the_set_up_functions_refuse(case, elbow, scale):
    lengths, limits, q0, _ = case
    chain = PlanarChain(lengths, limits)
    x, y = (float(v) * scale for v in chain.fk(q0))  # inside, on and beyond the reach
    l1, l2, l3 = (float(v) for v in chain.lens)
    lo, hi = tuple(float(v) for v in chain.lo), tuple(float(v) for v in chain.hi)
    res = free3.solve_free_scalar((l1, l2, l3), lo, hi, x, y, (0.0, 0.0, 0.0), True, elbow)
    arc = free3_setup.arcs(l1, l2, l3, x, y)
    k = free3_setup.consts(chain.lens, lo, hi, elbow)
    refused = arc is None or k is None or (
        k[6] is not None and not free3_setup.shoulder_can(k[6], l1, x, y, arc[0]))
    if refused:
        assert res is None
    inner = max(0.0, 2 * max(l1, l2, l3) - (l1 + l2 + l3))
    if res is not None and math.hypot(x, y) >= inner:
        # (the callers check the reach band first: at the root of a chain that cannot fold
        # onto it the search, as before the speed work, answers without reaching it)
        q = res[1]
        tip = chain.fk(q)
        assert math.hypot(float(tip[0]) - x, float(tip[1]) - y) <= 1e-9
        assert all(a - 1e-9 <= v <= b + 1e-9 for v, a, b in zip(q, lo, hi, strict=True))
