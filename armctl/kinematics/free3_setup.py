"""The pitch-free 3-segment search's set-up (``free3``): the arcs of pitches that put the wrist in
reach, the elbow's window and the sub-arc it leaves, the shoulder test, and the per-chain constants.

Closed-form steps done once per solve (or once per chain, cached) before the candidate loop;
split from ``free3`` so that each file holds one responsibility: this one what the search may
skip, and why that never rules out a real posture (``tests/kinematics/test_kin_free3.py``).
"""

from __future__ import annotations

import functools
import math

from armctl.kinematics._common import ANGLE_TOL, INV_2PI, TWO_PI
from armctl.kinematics.two_link import inner_snap2

_INF = math.inf

# A target closer to the root than this is at the root: 1/r of a subnormal distance overflows.
R_ZERO = 1e-15


def arcs(l1: float, l2: float, l3: float, x: float, y: float) -> tuple[float, float, float] | None:
    """(theta_p, alpha, beta) or None if no pitch puts the wrist in the two-link band."""
    r = math.hypot(x, y)
    thp = math.atan2(y, x)
    if r < R_ZERO:
        return thp, 0.0, math.pi
    inv = 1.0 / (2.0 * l3 * r)
    a = (r * r + l3 * l3 - (l1 + l2) ** 2) * inv
    b = (r * r + l3 * l3 - (l1 - l2) ** 2) * inv
    if a > 1.0 + 1e-9 or b < -1.0 - 1e-9:
        return None
    return thp, math.acos(min(1.0, max(-1.0, b))), math.acos(min(1.0, max(-1.0, a)))


def a_window(lo: float, hi: float) -> tuple[float, float] | None:
    """Hull of the A in [0, pi] with some whole-turn equivalent of A in [lo, hi] (padded)."""
    lo -= ANGLE_TOL
    hi += ANGLE_TOL
    if not hi - lo < TWO_PI:
        return 0.0, math.pi
    amin, amax = _INF, -_INF
    for k in range(math.ceil(-hi / TWO_PI), math.floor((math.pi - lo) / TWO_PI) + 1):
        a = max(0.0, lo + TWO_PI * k)
        b = min(math.pi, hi + TWO_PI * k)
        if a <= b:
            amin, amax = min(amin, a), max(amax, b)
    return None if amin > amax else (amin, amax)


@functools.lru_cache(maxsize=64)
def elbow_window(lo2: float, hi2: float, elbow: str) -> tuple[float, float] | None:
    """Hull of the elbow magnitudes A = |q2| that joint 2's limits allow (up: q2 = -A, down:
    q2 = A), or None if none.

    Along each arc the wrist's distance grows with |psi - theta_p|, so A falls monotonically
    from the folded to the straight end: this window is one sub-range of each arc, and the search
    samples only there. Limits such as the SO-101's +-1.7 rad elbow rule out nearly half of the
    arc, where samples would only be wasted (and where a coarse search finds nothing, forcing
    the dense one).
    """
    wins = []
    if elbow != "down":
        wins.append(a_window(-hi2, -lo2))
    if elbow != "up":
        wins.append(a_window(lo2, hi2))
    got = [w for w in wins if w is not None]
    if not got:
        return None
    return min(w[0] for w in got), max(w[1] for w in got)



# Widening (rad) of ``down_window`` beyond ``a_window``'s own padding: far wider than rounding in
# the whole-turn arithmetic on either side, so the window never excludes an accepted elbow.
DOWN_MARGIN = 1e-9


@functools.lru_cache(maxsize=64)
def down_window(lo2: float, hi2: float) -> tuple[float, float]:
    """(lowest, highest) elbow magnitude A for which the elbow-down angle q2 = A can have an
    in-limit whole-turn equivalent (``a_window``, widened by ``DOWN_MARGIN``); an empty window
    (lowest > highest) if none can. Outside it the scalar search skips the down posture with one
    comparison: the SO-101's elbow limits rule it out for most pitches, and the wrap test that
    would say so costs a dozen interpreted steps per candidate."""
    w = a_window(lo2, hi2)
    if w is None:
        return 1.0, 0.0
    return w[0] - DOWN_MARGIN, w[1] + DOWN_MARGIN


def consts(
    lengths: tuple[float, ...], lo: tuple[float, ...], hi: tuple[float, ...], elbow: str
) -> (
    tuple[
        float,
        float,
        float,
        float | None,
        float | None,
        tuple[float, ...],
        tuple[float, float, float, float] | None,
    ]
    | None
):
    """Per-chain constants of the scalar search: (k1, k2, inner snap, 2 l1 l2 cos of the
    elbow window's ends (None if the window is the whole arc), fast-reject bounds, the shoulder
    test's constants (None if the shoulder spans a full turn)), or None if the elbow's limits
    allow no posture at all.

    Fast reject: an angle below lo - tol but above hi + tol - 2 pi (or above hi + tol but below
    lo - tol + 2 pi) has no whole-turn equivalent inside; ``wrap_scalar`` would say so too, at a
    function call's cost, and in limited arms most candidates end there. A margin keeps the test
    strictly inside wrap_scalar's verdict.

    All but the last joint's bounds and the shoulder test's two reach terms depend on the first
    two segments and joints only (``consts12``, cached): a chain whose last segment and last
    joint's planar limits change with the wrist roll (the SO-101's jaw tip is off the roll axis)
    then still finds them in the cache.
    """
    k = consts12(lengths[0], lengths[1], lo[0], hi[0], lo[1], hi[1], elbow)
    if k is None:
        return None
    sh = None
    if k[6] is not None:
        l2, l3 = lengths[1], lengths[2]
        sh = (k[6][0], k[6][1], (l2 + l3) ** 2, (l2 - l3) ** 2)
    lt1, lt2, ht1, ht2, rb1, rb2, ra1, ra2 = k[5]
    lt3, ht3, rb3, ra3 = bounds3(lo[2], hi[2])
    bnd = (lt1, lt2, lt3, ht1, ht2, ht3, rb1, rb2, rb3, ra1, ra2, ra3)
    return k[0], k[1], k[2], k[3], k[4], bnd, sh


# the fast-reject margin (rad): keeps the test strictly inside ``wrap_scalar``'s verdict
REJECT_MARGIN = 1e-9


def bounds3(lo: float, hi: float) -> tuple[float, float, float, float]:
    """One joint's fast-reject bounds (``consts``): lo - tol, hi + tol, and the same a turn
    away, with the margin."""
    return (lo - ANGLE_TOL, hi + ANGLE_TOL, hi + ANGLE_TOL - TWO_PI + REJECT_MARGIN,
            lo - ANGLE_TOL + TWO_PI - REJECT_MARGIN)


@functools.lru_cache(maxsize=64)
def consts12(
    l1: float, l2: float, lo1: float, hi1: float, lo2: float, hi2: float, elbow: str
) -> (
    tuple[
        float,
        float,
        float,
        float | None,
        float | None,
        tuple[float, float, float, float, float, float, float, float],
        tuple[float, float] | None,
    ]
    | None
):
    """``consts`` of the first two segments and joints: the fast-reject bounds of joints 1
    and 2 (lt1, lt2, ht1, ht2, rb1, rb2, ra1, ra2), the shoulder test's padded limits in place
    of its constants."""
    win = elbow_window(lo2, hi2, elbow)
    if win is None:
        return None
    cw_lo = cw_hi = None
    if win[0] > 0.0 or win[1] < math.pi:
        cw_lo = 2.0 * l1 * l2 * math.cos(win[0])
        cw_hi = 2.0 * l1 * l2 * math.cos(win[1])
    b1, b2 = bounds3(lo1, hi1), bounds3(lo2, hi2)
    k1 = l1 * l1 + l2 * l2
    sh = None
    slo, shi = lo1 - SHOULDER_PAD, hi1 + SHOULDER_PAD
    if shi - slo < TWO_PI:
        sh = (slo, shi)
    return (
        k1,
        1.0 / (2.0 * l1 * l2),
        inner_snap2(l1, l2),
        cw_lo,
        cw_hi,
        (b1[0], b2[0], b1[1], b2[1], b1[2], b2[2], b1[3], b2[3]),
        sh,
    )


# Padding (rad) of the shoulder test's limits: far wider than rounding in its acos (~1e-8 rad
# where a cosine is near +-1) and than ``ANGLE_TOL``, so the test never rules out a posture the
# search would accept.
SHOULDER_PAD = 1e-6


def shoulder_can(
    sh: tuple[float, float, float, float], l1: float, x: float, y: float, thp: float
) -> bool:
    """False only if no shoulder angle inside its limits can be part of any posture reaching
    (x, y), whatever the other joints do.

    The elbow joint sits on the circle of radius l1; the target must be within l2 +- l3 of it,
    which confines q1 - theta_p to +-[g0, g1] (law of cosines). With a limited shoulder this
    rules out, in one closed-form step, e.g. the yaw arm's back-reaching candidate when the
    shoulder cannot lean back far enough: without it the search samples the whole arc (coarse,
    then dense) only to find nothing, and that was most of the slow solves.
    """
    slo, shi, far2, near2 = sh
    r = math.hypot(x, y)
    if r < R_ZERO:
        return True
    inv = 1.0 / (2.0 * l1 * r)
    base = l1 * l1 + r * r
    ca = (base - far2) * inv - 1e-12
    cb = (base - near2) * inv + 1e-12
    if ca > 1.0 or cb < -1.0:
        return True  # leave unreachable targets to the search's own verdict
    g0 = math.acos(min(1.0, max(-1.0, cb)))
    g1 = math.acos(min(1.0, max(-1.0, ca)))
    # does a whole-turn shift of [thp + g0, thp + g1] or of [thp - g1, thp - g0] meet the limits?
    ceil, floor = math.ceil, math.floor
    if ceil((slo - thp - g1) * INV_2PI) <= floor((shi - thp - g0) * INV_2PI):
        return True
    return ceil((slo - thp + g0) * INV_2PI) <= floor((shi - thp + g1) * INV_2PI)


def sub_arc(
    l3: float,
    k1: float,
    cw_lo: float,
    cw_hi: float,
    x: float,
    y: float,
    al: float,
    span: float,
) -> tuple[float, float]:
    """(alpha, span) of the part of the arc where the elbow magnitude is inside the window whose
    ends give ``cw_lo = 2 l1 l2 cos(A_min)``, ``cw_hi = 2 l1 l2 cos(A_max)``."""
    r = math.hypot(x, y)
    if r < R_ZERO:
        return al, span
    e0 = r * r + l3 * l3 - k1
    inv = 1.0 / (2.0 * l3 * r)
    d0 = math.acos(min(1.0, max(-1.0, (e0 - cw_hi) * inv)))
    d1 = math.acos(min(1.0, max(-1.0, (e0 - cw_lo) * inv)))
    t0 = max(0.0, min(1.0, max(0.0, (d0 - al) / span)) - T_PAD)
    t1 = min(1.0, min(1.0, max(0.0, (d1 - al) / span)) + T_PAD)
    return al + span * t0, span * max(0.0, t1 - t0)


# padding of the elbow window in the arc parameter, against rounding of its mapping
T_PAD = 1e-9
