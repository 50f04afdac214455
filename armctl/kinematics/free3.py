"""Three segments with the pitch free: an exact answer nearest the current posture.

The solutions for a target p form one-parameter families, parametrised by the pitch psi (the
absolute angle of the last segment), one per elbow posture. For a given psi the wrist is
``w = p - l3 * u(psi)`` and the rest is the two-link closed form, so every candidate is exact. The
pitches that put the wrist in the two-link band come in closed form: ``p . u(psi) = |p| cos(psi -
theta_p)`` must lie in an interval, so ``delta = psi - theta_p`` lies in two arcs +-[alpha, beta].

Nearest means least sum of squared joint differences to the current posture (angles wrapped to their
nearest in-limit equivalents). The search: the current pitch projected onto the arcs (so a posture
that already reaches the target comes back unchanged), plus ``SAMPLES`` evenly spaced pitches on
each arc, both postures at each; the best in-limit candidate is then polished by Gauss-Newton steps
in psi (analytic derivatives of the closed form), a step that leaves the limits or does not improve
being halved (``GN_HALVINGS``) rather than abandoned. Two closed forms narrow the search first:
along each arc the elbow's magnitude falls monotonically, so only the sub-arc where joint 1 can be
in limits is sampled (``elbow_window``); and a target no in-limit shoulder angle can serve is
rejected outright (``_shoulder_can``). A coarse global search, then a local polish: it is
deterministic and every answer is exact, but "nearest" is not guaranteed. Measured on random chains
(lengths 0.05..0.4 m), random targets and unrelated current postures, the answer is farther from
the current posture than the posture that generated the target in ~0.7% of cases without limits and
~1.6% with SO-101-like limits (before the sub-arc and the halving: ~1.0% and ~4.5%); what remains is
mostly the polish stopping where the two postures meet (wrist at the band's edge) and local minima
between samples. The scalar version serves single solves (numpy's per-call overhead would cost ~10x
on one row); the vectorised one mirrors it step for step for batches.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray

from armctl.kinematics._common import (
    ANGLE_TOL,
    COS_TOL,
    INV_2PI,
    TWO_PI,
    wrap_scalar,
)
from armctl.kinematics.two_link import inner_snap2

BoolArray = NDArray[np.bool_]

SAMPLES = 5  # per arc
# When the coarse search finds no in-limit candidate, a dense one (this many per arc, vectorised)
# looks again before the target is declared blocked: limits can leave a narrow window open.
DENSE_SAMPLES = 48
GN_STEPS = 3
# a Gauss-Newton step that fails (leaves the limits, or does not improve) is halved this many
# times in all, not abandoned: the nearest posture often has a joint right at its limit
GN_HALVINGS = 2
# Gauss-Newton stops where the wrist is this close (in sin of the elbow angle) to the band's edge:
# the psi parametrisation is singular there (the two postures meet), and the margin keeps the scalar
# and vectorised versions from deciding differently on last-bit differences of their trig functions.
S_MIN = 1e-6
# Added to elbow-down costs when there is no current posture and elbow="nearest": "nearest" then
# means "up if the limits allow it, else down".
NO_REF_DOWN_PENALTY = 1e9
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


def _a_window(lo: float, hi: float) -> tuple[float, float] | None:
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
        wins.append(_a_window(-hi2, -lo2))
    if elbow != "up":
        wins.append(_a_window(lo2, hi2))
    got = [w for w in wins if w is not None]
    if not got:
        return None
    return min(w[0] for w in got), max(w[1] for w in got)


LB_FACTOR = (1.0 - 1e-9) / 3.0


def _consts(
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
    two segments and joints only (``_consts12``, cached): a chain whose last segment and last
    joint's planar limits change with the wrist roll (the SO-101's jaw tip is off the roll axis)
    then still finds them in the cache.
    """
    k = _consts12(lengths[0], lengths[1], lo[0], hi[0], lo[1], hi[1], elbow)
    if k is None:
        return None
    sh = None
    if k[6] is not None:
        l2, l3 = lengths[1], lengths[2]
        sh = (k[6][0], k[6][1], (l2 + l3) ** 2, (l2 - l3) ** 2)
    lt1, lt2, ht1, ht2, rb1, rb2, ra1, ra2 = k[5]
    lt3, ht3, rb3, ra3 = _bounds3(lo[2], hi[2])
    bnd = (lt1, lt2, lt3, ht1, ht2, ht3, rb1, rb2, rb3, ra1, ra2, ra3)
    return k[0], k[1], k[2], k[3], k[4], bnd, sh


# the fast-reject margin (rad): keeps the test strictly inside ``wrap_scalar``'s verdict
REJECT_MARGIN = 1e-9


def _bounds3(lo: float, hi: float) -> tuple[float, float, float, float]:
    """One joint's fast-reject bounds (``_consts``): lo - tol, hi + tol, and the same a turn
    away, with the margin."""
    return (lo - ANGLE_TOL, hi + ANGLE_TOL, hi + ANGLE_TOL - TWO_PI + REJECT_MARGIN,
            lo - ANGLE_TOL + TWO_PI - REJECT_MARGIN)


@functools.lru_cache(maxsize=64)
def _consts12(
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
    """``_consts`` of the first two segments and joints: the fast-reject bounds of joints 1
    and 2 (lt1, lt2, ht1, ht2, rb1, rb2, ra1, ra2), the shoulder test's padded limits in place
    of its constants."""
    win = elbow_window(lo2, hi2, elbow)
    if win is None:
        return None
    cw_lo = cw_hi = None
    if win[0] > 0.0 or win[1] < math.pi:
        cw_lo = 2.0 * l1 * l2 * math.cos(win[0])
        cw_hi = 2.0 * l1 * l2 * math.cos(win[1])
    b1, b2 = _bounds3(lo1, hi1), _bounds3(lo2, hi2)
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


def _shoulder_can(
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


def sample_ts(count: int = SAMPLES) -> list[tuple[float, float]]:
    return [(sg, (k + 0.5) / count) for sg in (1.0, -1.0) for k in range(count)]


TS = sample_ts()
TS_DENSE = sample_ts(DENSE_SAMPLES)


def _grid(samples: int) -> list[tuple[float, float]]:
    if samples == SAMPLES:
        return TS
    if samples == DENSE_SAMPLES:
        return TS_DENSE
    return sample_ts(samples)


def solve_free_scalar(
    lengths: tuple[float, ...],
    lo: tuple[float, ...],
    hi: tuple[float, ...],
    x: float,
    y: float,
    ref: tuple[float, float, float],
    have_ref: bool,
    elbow: str,
    samples: int = SAMPLES,
) -> tuple[float, tuple[float, float, float]] | None:
    """(cost, angles) nearest ``ref`` within limits, or None if the search finds no in-limit one.

    Step for step the same candidates and choices as ``solve_free_vec`` (so batch and single
    agree), but a candidate is dropped as soon as a partial sum of its cost reaches the best so
    far: the elbow (one acos) is wrapped and costed first, the shoulder and wrist (two atan2) only
    if it can still win. That is exact pruning (adding non-negative floats never decreases a sum)
    and is what makes the dense search affordable on floats.
    """
    l1, l2, l3 = lengths
    arc = arcs(l1, l2, l3, x, y)
    if arc is None:
        return None
    thp, al, be = arc
    span = be - al
    lo1, lo2, lo3 = lo[0], lo[1], lo[2]
    hi1, hi2, hi3 = hi[0], hi[1], hi[2]
    k = _consts12(l1, l2, lo1, hi1, lo2, hi2, elbow)
    if k is None:
        return None
    k1, k2, kin, cw_lo, cw_hi, bnd, sh2 = k
    if sh2 is not None and not _shoulder_can(
        (sh2[0], sh2[1], (l2 + l3) ** 2, (l2 - l3) ** 2), l1, x, y, thp
    ):
        return None
    if span > 0.0 and cw_lo is not None and cw_hi is not None:
        al, span = sub_arc(l3, k1, cw_lo, cw_hi, x, y, al, span)
    r1, r2, r3 = ref
    lt1, lt2, ht1, ht2, rb1, rb2, ra1, ra2 = bnd
    # joint 3's bounds (``_bounds3``, inline: its planar limits move with the roll)
    lt3, ht3 = lo3 - ANGLE_TOL, hi3 + ANGLE_TOL
    rb3, ra3 = hi3 + ANGLE_TOL - TWO_PI + REJECT_MARGIN, lo3 - ANGLE_TOL + TWO_PI - REJECT_MARGIN
    use_up = elbow != "down"
    use_dn = elbow != "up"
    pen_dn = NO_REF_DOWN_PENALTY if (not have_ref and elbow == "nearest") else 0.0
    cos, sin, acos, atan2, sqrt = math.cos, math.sin, math.acos, math.atan2, math.sqrt
    wrap = wrap_scalar
    # candidates: (sign, t); the first is the current pitch projected onto the nearer arc
    dc = r1 + r2 + r3 - thp
    dc -= TWO_PI * round(dc / TWO_PI)
    sgc = -1.0 if dc < 0.0 else 1.0
    tc = 0.0 if span <= 0.0 else min(1.0, max(0.0, (abs(dc) - al) / span))
    best_cost = _INF
    best: tuple[float, float, float] = (0.0, 0.0, 0.0)
    best_sg, best_t, best_br = 1.0, 0.0, 0
    # The joint angles sum to the pitch (mod 2 pi), so by Cauchy-Schwarz a candidate costs at
    # least (its pitch's distance from the current one)^2 / 3: a pitch that cannot win is skipped
    # before any trigonometry (the factor keeps rounding from skipping one that ties)
    sref = r1 + r2 + r3
    cands = [(sgc, tc), *_grid(samples)]
    ncand = len(cands)
    lim_dt = 1.0 / samples
    sgb = 1.0
    fc = f1 = f2 = f3 = 0.0
    fbr = 0
    bcp = bsp = bwx = bwy = brw2 = bc = 0.0
    # One loop, two phases, no inner function (a closure would make every variable here a cell):
    # first each sampled pitch, any posture; then up to GN_STEPS Gauss-Newton steps in psi from the
    # best, on its posture, stopping at the first step that does not improve.
    # module constants and builtins as locals: the loop below reads them on every candidate
    tp, itp, rnd, lbf = TWO_PI, INV_2PI, round, LB_FACTOR
    c_hi, c_lo = 1.0 - COS_TOL, -1.0 + COS_TOL
    ci = 0
    halve = False
    nhalf = 0
    dt = 0.0
    while True:
        if ci < ncand:
            sg, t = cands[ci]
            ci += 1
            psi = thp + sg * (al + span * t)
            dp = psi - sref
            m = dp * itp
            if not -0.5 < m < 0.5:
                dp -= tp * rnd(m)
            if dp * dp * lbf >= best_cost:
                continue
            branch = -1
        else:
            if ci == ncand:
                if best_cost == _INF:
                    return None
                if not span > 0.0:
                    break
                sgb = 1.0 if best_br == 0 else -1.0  # sign of q1's beta term
            if halve:
                # the last step left the limits or did not improve: try half of it
                dt *= 0.5
                t = best_t + dt
                t = t if t > 0.0 else 0.0
                t = t if t < 1.0 else 1.0
                if t == best_t:
                    break
                sg = best_sg
                psi = thp + sg * (al + span * t)
                branch = best_br
                halve = False
            else:
                if ci - ncand >= GN_STEPS:
                    break
                ci += 1
                # the wrist at the best pitch, as its evaluation left it
                wx, wy, rw2, c = bwx, bwy, brw2, bc
                s = 1.0 - c * c
                s = sqrt(s) if s > 0.0 else 0.0
                if s < S_MIN or rw2 == 0.0:
                    break
                dwx, dwy = l3 * bsp, -l3 * bcp
                dc_ = 2.0 * (wx * dwx + wy * dwy) * k2
                dq2a = -dc_ / s
                dth = (wx * dwy - wy * dwx) / rw2
                dbe = dq2a * (l2 * l2 + l1 * l2 * c) / rw2
                d1 = dth + sgb * dbe
                d2 = -sgb * dq2a
                d3 = 1.0 - d1 - d2
                e1, e2, e3 = best[0] - r1, best[1] - r2, best[2] - r3
                den = d1 * d1 + d2 * d2 + d3 * d3
                dpsi = -(e1 * d1 + e2 * d2 + e3 * d3) / den
                dt = best_sg * dpsi / span
                dt = dt if dt > -lim_dt else -lim_dt
                dt = dt if dt < lim_dt else lim_dt
                t = best_t + dt
                t = t if t > 0.0 else 0.0
                t = t if t < 1.0 else 1.0
                if t == best_t:
                    break
                sg = best_sg
                psi = thp + sg * (al + span * t)
                branch = best_br
        bound = best_cost
        # the best in-limit posture at this pitch costing less than ``bound`` (``branch`` -1:
        # either elbow)
        cp = cos(psi)
        sp = sin(psi)
        wx = x - l3 * cp
        wy = y - l3 * sp
        rw2 = wx * wx + wy * wy
        c = craw = (rw2 - k1) * k2
        if c >= c_hi:
            c = 1.0
        elif c <= c_lo and (c < -1.0 or rw2 <= kin):
            c = -1.0
        q2a = acos(c)
        have_tb = False
        found = False
        if use_up and branch != 1:
            a2 = -q2a
            m = (r2 - a2) * itp
            w2 = a2 + 0.0 if -0.5 < m < 0.5 else a2 + tp * rnd(m)
            if lo2 <= w2 <= hi2:
                ok = True
            elif rb2 < w2 < lt2 or ht2 < w2 < ra2:
                ok = False  # no whole turn brings it inside (wrap_scalar's verdict)
            else:
                wv = wrap(a2, r2, lo2, hi2)
                ok = wv is not None
                w2 = 0.0 if wv is None else wv
            e2 = w2 - r2
            d2 = e2 * e2
            if ok and d2 < bound:
                th = atan2(wy, wx)
                b = atan2(l2 * sqrt(1.0 - c * c), l1 + l2 * c)
                have_tb = True
                a1 = th + b
                m = (r1 - a1) * itp
                w1 = a1 + 0.0 if -0.5 < m < 0.5 else a1 + tp * rnd(m)
                if not lo1 <= w1 <= hi1:
                    if rb1 < w1 < lt1 or ht1 < w1 < ra1:
                        ok = False  # no whole turn brings it inside (wrap_scalar's verdict)
                    else:
                        wv = wrap(a1, r1, lo1, hi1)
                        ok = wv is not None
                        w1 = 0.0 if wv is None else wv
                e1 = w1 - r1
                d12 = e1 * e1 + d2
                if ok and d12 < bound:
                    a3 = psi - th - b + q2a
                    m = (r3 - a3) * itp
                    w3 = a3 + 0.0 if -0.5 < m < 0.5 else a3 + tp * rnd(m)
                    if not lo3 <= w3 <= hi3:
                        if rb3 < w3 < lt3 or ht3 < w3 < ra3:
                            ok = False  # no whole turn brings it inside (wrap_scalar's verdict)
                        else:
                            wv = wrap(a3, r3, lo3, hi3)
                            ok = wv is not None
                            w3 = 0.0 if wv is None else wv
                    e3 = w3 - r3
                    cost = d12 + e3 * e3
                    if ok and cost < bound:
                        bound = cost
                        found = True
                        fc, f1, f2, f3, fbr = cost, w1, w2, w3, 0
        if use_dn and branch != 0:
            a2 = q2a
            m = (r2 - a2) * itp
            w2 = a2 + 0.0 if -0.5 < m < 0.5 else a2 + tp * rnd(m)
            if lo2 <= w2 <= hi2:
                ok = True
            elif rb2 < w2 < lt2 or ht2 < w2 < ra2:
                ok = False  # no whole turn brings it inside (wrap_scalar's verdict)
            else:
                wv = wrap(a2, r2, lo2, hi2)
                ok = wv is not None
                w2 = 0.0 if wv is None else wv
            e2 = w2 - r2
            d2 = e2 * e2
            if ok and d2 + pen_dn < bound:
                if not have_tb:
                    th = atan2(wy, wx)
                    b = atan2(l2 * sqrt(1.0 - c * c), l1 + l2 * c)
                a1 = th - b
                m = (r1 - a1) * itp
                w1 = a1 + 0.0 if -0.5 < m < 0.5 else a1 + tp * rnd(m)
                if not lo1 <= w1 <= hi1:
                    if rb1 < w1 < lt1 or ht1 < w1 < ra1:
                        ok = False  # no whole turn brings it inside (wrap_scalar's verdict)
                    else:
                        wv = wrap(a1, r1, lo1, hi1)
                        ok = wv is not None
                        w1 = 0.0 if wv is None else wv
                e1 = w1 - r1
                d12 = e1 * e1 + d2
                if ok and d12 + pen_dn < bound:
                    a3 = psi - th + b - q2a
                    m = (r3 - a3) * itp
                    w3 = a3 + 0.0 if -0.5 < m < 0.5 else a3 + tp * rnd(m)
                    if not lo3 <= w3 <= hi3:
                        if rb3 < w3 < lt3 or ht3 < w3 < ra3:
                            ok = False  # no whole turn brings it inside (wrap_scalar's verdict)
                        else:
                            wv = wrap(a3, r3, lo3, hi3)
                            ok = wv is not None
                            w3 = 0.0 if wv is None else wv
                    e3 = w3 - r3
                    cost = d12 + e3 * e3 + pen_dn
                    if ok and cost < bound:
                        found = True
                        fc, f1, f2, f3, fbr = cost, w1, w2, w3, 1
        if found:
            best_cost = fc
            best = (f1, f2, f3)
            best_sg, best_t, best_br = sg, t, fbr
            bcp, bsp, bwx, bwy, brw2, bc = cp, sp, wx, wy, rw2, craw
        elif ci > ncand:
            if nhalf >= GN_HALVINGS:
                break
            nhalf += 1
            halve = True
    if best_br == 1:
        best_cost -= pen_dn
    return best_cost, best


def solve_free_scalar_dense(
    lengths: tuple[float, ...],
    lo: tuple[float, ...],
    hi: tuple[float, ...],
    x: float,
    y: float,
    ref: tuple[float, float, float],
    have_ref: bool,
    elbow: str,
) -> tuple[float, tuple[float, float, float]] | None:
    """The coarse search, then (only if it found nothing in limits) the dense one: the same two
    stages as ``solve_free_rows`` does for a batch."""
    res = solve_free_scalar(lengths, lo, hi, x, y, ref, have_ref, elbow)
    if res is None:
        res = solve_free_scalar(lengths, lo, hi, x, y, ref, have_ref, elbow, DENSE_SAMPLES)
    return res
