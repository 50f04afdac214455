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
in limits is sampled (``free3_setup.elbow_window``); and a target no in-limit shoulder angle
can serve is rejected outright (``free3_setup.shoulder_can``). A coarse global search, then a
local polish: it is deterministic and every answer is exact, but "nearest" is not guaranteed.
Measured on random chains (lengths 0.05..0.4 m), random targets and unrelated current postures,
the answer is farther from the current posture than the posture that generated the target in
~0.7% of cases without limits and ~1.6% with SO-101-like limits (before the sub-arc and the
halving: ~1.0% and ~4.5%); what remains is mostly the polish stopping where the two postures
meet (wrist at the band's edge) and local minima between samples. The scalar version serves single
solves (numpy's per-call overhead would cost ~10x on one row); the vectorised one mirrors it step
for step for batches.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armctl.kinematics._common import (
    ANGLE_TOL,
    COS_TOL,
    INV_2PI,
    TWO_PI,
    wrap_scalar,
)
from armctl.kinematics.free3_setup import (
    R_ZERO,
    REJECT_MARGIN,
    T_PAD,
    consts12,
    down_window,
)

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
LB_FACTOR = (1.0 - 1e-9) / 3.0



@functools.lru_cache(maxsize=64)
def _per_chain(
    l1: float, l2: float, lo1: float, hi1: float, lo2: float, hi2: float, elbow: str
) -> tuple[Any, float, float, float, float]:
    """What the scalar search needs of the first two segments and joints, in one cached call:
    ``consts12``, (l1 + l2)^2 and (l1 - l2)^2 (``arcs``'), and ``down_window``."""
    dn_lo, dn_hi = down_window(lo2, hi2)
    return (consts12(l1, l2, lo1, hi1, lo2, hi2, elbow), (l1 + l2) ** 2, (l1 - l2) ** 2,
            dn_lo, dn_hi)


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
    lo1, lo2, lo3 = lo[0], lo[1], lo[2]
    hi1, hi2, hi3 = hi[0], hi[1], hi[2]
    k, lp2, lm2, dn_lo, dn_hi = _per_chain(l1, l2, lo1, hi1, lo2, hi2, elbow)
    # ``arcs``, ``shoulder_can`` and ``sub_arc`` inline, operation for operation (the same
    # floats; min/max written as the comparisons they make), sharing the target's distance and
    # 1 / (2 l3 r): three calls and their clamps were ~3 us of a ~40 us solve. The SO-101
    # reference answers (test_so101_reference) and test_free3_shortcuts hold them to it.
    acos = math.acos
    r = math.hypot(x, y)
    thp = math.atan2(y, x)
    if r < R_ZERO:
        al, be = 0.0, math.pi
        if k is None:
            return None
        k1, k2, kin, cw_lo, cw_hi, bnd, sh2 = k
        span = be - al
    else:
        inv = 1.0 / (2.0 * l3 * r)
        rr3 = r * r + l3 * l3
        a = (rr3 - lp2) * inv
        b = (rr3 - lm2) * inv
        if a > 1.0 + 1e-9 or b < -1.0 - 1e-9:
            return None
        b = b if b < 1.0 else 1.0
        a = a if a < 1.0 else 1.0
        al = acos(b if b > -1.0 else -1.0)
        be = acos(a if a > -1.0 else -1.0)
        span = be - al
        if k is None:
            return None
        k1, k2, kin, cw_lo, cw_hi, bnd, sh2 = k
        if sh2 is not None:
            # shoulder_can: no in-limit shoulder angle can serve the target -> no posture
            inv1 = 1.0 / (2.0 * l1 * r)
            base = l1 * l1 + r * r
            ca = (base - (l2 + l3) ** 2) * inv1 - 1e-12
            cb = (base - (l2 - l3) ** 2) * inv1 + 1e-12
            if not (ca > 1.0 or cb < -1.0):
                cb = cb if cb < 1.0 else 1.0
                ca = ca if ca < 1.0 else 1.0
                g0 = acos(cb if cb > -1.0 else -1.0)
                g1 = acos(ca if ca > -1.0 else -1.0)
                slo, shi = sh2
                ceil, floor = math.ceil, math.floor
                if (ceil((slo - thp - g1) * INV_2PI) > floor((shi - thp - g0) * INV_2PI)
                        and ceil((slo - thp + g0) * INV_2PI) > floor((shi - thp + g1) * INV_2PI)):
                    return None
        if span > 0.0 and cw_lo is not None and cw_hi is not None:
            # sub_arc: only where the elbow's magnitude can be inside its window
            e0 = rr3 - k1
            d0 = (e0 - cw_hi) * inv
            d1 = (e0 - cw_lo) * inv
            d0 = d0 if d0 < 1.0 else 1.0
            d1 = d1 if d1 < 1.0 else 1.0
            d0 = acos(d0 if d0 > -1.0 else -1.0)
            d1 = acos(d1 if d1 > -1.0 else -1.0)
            t0 = (d0 - al) / span
            t0 = t0 if t0 > 0.0 else 0.0
            t0 = (t0 if t0 < 1.0 else 1.0) - T_PAD
            t0 = t0 if t0 > 0.0 else 0.0
            t1 = (d1 - al) / span
            t1 = t1 if t1 > 0.0 else 0.0
            t1 = (t1 if t1 < 1.0 else 1.0) + T_PAD
            t1 = t1 if t1 < 1.0 else 1.0
            al = al + span * t0
            t1 -= t0
            span = span * (t1 if t1 > 0.0 else 0.0)
    r1, r2, r3 = ref
    lt1, lt2, ht1, ht2, rb1, rb2, ra1, ra2 = bnd
    # joint 3's bounds (``_bounds3``, inline: its planar limits move with the roll)
    lt3, ht3 = lo3 - ANGLE_TOL, hi3 + ANGLE_TOL
    rb3, ra3 = hi3 + ANGLE_TOL - TWO_PI + REJECT_MARGIN, lo3 - ANGLE_TOL + TWO_PI - REJECT_MARGIN
    use_up = elbow != "down"
    use_dn = elbow != "up"
    pen_dn = NO_REF_DOWN_PENALTY if (not have_ref and elbow == "nearest") else 0.0
    cos, sin, atan2, sqrt = math.cos, math.sin, math.atan2, math.sqrt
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
    # the bound costs more than it saves on the coarse search's 11 candidates (it skips ~0.6 of
    # them); on the dense one's 97 it pays. Skipping or not, the answer is the same: a skipped
    # candidate could not have won.
    use_lb = samples > SAMPLES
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
            if use_lb:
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
        if use_dn and branch != 0 and dn_lo <= q2a <= dn_hi:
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
