"""The pitch-free 3-segment search's closed-form shortcuts never rule out a real posture.

The scalar search skips a target when no shoulder angle in limits can serve it, and samples only
the part of each pitch arc where the elbow can be in limits. Both are claims about *every*
posture reaching the target, so they are checked against postures that do: the generating
posture of each target (drawn inside the limits) must pass the shoulder test, and its pitch must
lie inside the searched sub-arc.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armctl.kinematics import PlanarChain, YawArm, free3_setup
from tests.support.kin_strategies import chain_case

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def principal(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


@FAST
@given(case=chain_case(3), elbow=st.sampled_from(["nearest", "up", "down"]))
def test_generating_posture_passes_the_shoulder_test_and_lies_in_the_searched_arc(case, elbow):
    lengths, limits, q0, _ = case
    chain = PlanarChain(lengths, limits)
    q2 = principal(float(q0[1]))
    if (elbow == "up" and q2 > 0.0) or (elbow == "down" and q2 < 0.0):
        elbow = "nearest"  # the generating posture must be one the option allows
    x, y = (float(v) for v in chain.fk(q0))
    l1, l2, l3 = chain.lens
    consts = free3_setup.consts(chain.lens, chain.lo, chain.hi, elbow)
    assert consts is not None  # the elbow's limits do allow q0's elbow
    k1, _, _, cw_lo, cw_hi, _, sh = consts
    arc = free3_setup.arcs(l1, l2, l3, x, y)
    assert arc is not None
    thp, al, be = arc
    if sh is not None:
        assert free3_setup.shoulder_can(sh, l1, x, y, thp)
    if cw_lo is not None and cw_hi is not None and be > al:
        sal, sspan = free3_setup.sub_arc(l3, k1, cw_lo, cw_hi, x, y, al, be - al)
        delta = abs(principal(float(q0.sum()) - thp))
        # acos near +-1 amplifies rounding to ~1e-8 rad: that is the tolerance here, not the
        # arc's own padding
        assert sal - 1e-7 <= delta <= sal + sspan + 1e-7


def test_shoulder_test_rules_out_the_back_reaching_yaw_of_an_so101():
    # facing yaw works; the back-reaching one needs the shoulder leant back past its 1.8 rad limit
    lim = [(-2.0, 2.0), (-1.8, 1.8), (-1.7, 1.7), (-1.8, 1.8)]
    arm = YawArm([0.116, 0.135, 0.061], 0.12, lim)
    pl = arm.planar
    consts = free3_setup.consts(pl.lens, pl.lo, pl.hi, "nearest")
    assert consts is not None
    sh = consts[6]
    assert sh is not None
    u, v = 0.24, 0.0  # the target ahead of the shoulder, then the same point behind it
    assert free3_setup.shoulder_can(sh, pl.lens[0], u, v, math.atan2(v, u))
    assert not free3_setup.shoulder_can(sh, pl.lens[0], -u, v, math.atan2(v, -u))
    # and, by brute force, no pitch reaches (-u, v) within the limits
    pitches = np.linspace(-math.pi, math.pi, 20001)[None, :]
    from armctl.kinematics.three_link import eval_pitch

    _, ok, _ = eval_pitch(
        pl.lengths, pl.limits, np.array([[-u]]), np.array([[v]]), pitches, np.zeros((1, 3))
    )
    assert not ok.any()
    # bearing 1.8 rad: the back-reaching yaw (1.8 - pi) is inside the yaw range and is where the
    # current posture points, but the shoulder cannot serve it: the facing yaw is the answer
    target = np.array([u * math.cos(1.8), u * math.sin(1.8), 0.12 + v])
    q = arm.ik(target, np.array([1.8 - math.pi, 0.0, 0.5, 0.5]))
    assert np.linalg.norm(arm.fk(q) - target) <= 1e-9
    assert abs(q[0] - 1.8) < 1e-12


def test_elbow_window_of_limits_that_forbid_every_elbow_is_none():
    # joint 1 only in (0.1, 0.2): no "up" posture (q2 <= 0) exists
    assert free3_setup.elbow_window(0.1, 0.2, "up") is None
    assert free3_setup.elbow_window(0.1, 0.2, "down") is not None
    lo, hi = free3_setup.elbow_window(-1.7, 1.7, "nearest") or (None, None)
    assert lo == 0.0
    assert hi is not None and abs(hi - 1.7) < 1e-8
